"""Writes the anatomical arm sample, samples/arm/ (run once; the outputs are committed, and running
it again rewrites them byte for byte).

The right arm of the newton BODY skeleton (samples/newton.tpl), everything made here from numbers:

- bone meshes (clavicle, scapula, humerus, ulna, radius): lofted shafts with elliptical sections,
  ellipsoids and a lens-shaped blade, placed on the skeleton's landmarks (the joint centres and
  the elbow's flexion axis at the zero pose), each written as OBJ in its DOF node's frame (mm), as
  a `.M` bone is;
- muscles after the thesis (sections 4.3 and 4.8): the biceps brachii with two heads, the long one
  guided over the humeral head by a control point (Figure 4.4); the triceps brachii with three
  heads whose lines pass a control point behind the lower humerus, so that the elbow's flexion
  stretches them instead of cutting through the bone (Figure 4.5); the brachialis on one action
  line. Each head is a fusiform shape (OBJ, BODY frame at the zero pose, mm) between its belly's
  ends, with its `.mms` parameter file;
- `arm.M`, the model file: the skeleton instance, the bones, the muscles (one action line per
  head: origin, control points, insertion, tendons, the head's mms) and the mms instances.

Run: `.venv/bin/python tools/make_arm_sample.py` (needs the native module for the skeleton's
frames and the file writers).
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "python"))
OUT = os.path.join(ROOT, "samples", "arm")
TEMPLATE = os.path.join(ROOT, "samples", "newton.tpl")
MODEL = "arm.M"

# The joint each bone and attachment rides on: its last DOF node (the frame a `.M` file names).
SCAPULA, CLAVICLE, HUMERUS, FOREARM = "r_scap_rotate", "r_clav_rotate", "r_shoulder_twisting", "r_elbow_twisting"

# ---- the muscles --------------------------------------------------------------------------------
# Places are given in the frame of the bone they are on, in mm: on the humerus (d, l, a) = down the
# shaft from the humeral head's centre, lateral, anterior; on the forearm (d, l, a) = down the
# forearm from the elbow's centre, lateral, anterior; on the scapula, BODY coordinates at the zero
# pose (x lateral, y anterior, z up). `shape` (see belly_mesh): how far the belly reaches from its
# line toward lateral, medial, anterior and posterior (mm, before the taper to the tips; a number,
# a pair origin end -> insertion end, or stations (t, mm) along the belly), how square its sections
# are (`square`, 2 = ellipses) and where along the belly it is thickest (`peak`, 0..1). The heads lie
# side by side around their lines, apart at rest (test_arm_sample checks no vertex of a belly is
# inside another belly or a bone): the biceps' long head lateral, its short head medial, both in
# front of the brachialis, which is thin under them and thick below their ends, on the front of the
# lower humerus; the triceps' long head posteromedial, its lateral head posterolateral, its medial
# head deep under both on the back of the humerus, reaching lowest.

MUSCLES = [
    {"name": "r_biceps_brachii", "id": 200, "groups": ["right_upper_arm", "right_shoulder"], "heads": [
        {"head": "long head", "file": "r_biceps_long_head",
         "origin": ("scapula", (133.0, -4.0, 1413.0)),                  # supraglenoid tubercle
         "controls": [("humerus", (-14.0, 3.0, 28.0))],                 # over the humeral head, Figure 4.4
         "insertion": ("forearm", (30.0, 3.0, 13.0)),                    # radial tuberosity
         "tendon_origin": 85.0, "tendon_insertion": 105.0,
         "shape": {"peak": 0.56, "square": 3.0, "lateral": (30.0, 18.0), "medial": (9.0, 3.5),  # beside the short head
                   "anterior": (44.0, 26.0), "posterior": ((0, 10.0), (0.45, 8.0), (0.65, 4.0), (1, 2.5))},  # over the brachialis
         "mms": {"points": 24, "slices": 14, "total_mass": 20.0}},
        {"head": "short head", "file": "r_biceps_short_head",
         "origin": ("scapula", (130.0, 33.0, 1404.0)),                  # coracoid process
         "insertion": ("forearm", (30.0, 3.0, 13.0)),
         "tendon_origin": 45.0, "tendon_insertion": 105.0,
         "shape": {"peak": 0.56, "square": 3.0, "lateral": (9.0, 3.5), "medial": (30.0, 18.0),  # beside the long head
                   "anterior": (42.0, 24.0), "posterior": ((0, 10.0), (0.45, 8.0), (0.65, 4.0), (1, 2.5))},
         "mms": {"points": 24, "slices": 14, "total_mass": 18.0}},
    ]},
    {"name": "r_triceps_brachii", "id": 201, "groups": ["right_upper_arm", "right_shoulder"], "heads": [
        {"head": "long head", "file": "r_triceps_long_head",
         "origin": ("scapula", (136.0, -14.0, 1362.0)),                 # infraglenoid tubercle
         "controls": [("humerus", (232.0, -4.0, -34.0))],               # behind the lower humerus, Figure 4.5
         "insertion": ("forearm", (-20.0, -3.0, -20.0)),                 # olecranon
         "tendon_origin": 25.0, "tendon_insertion": 72.0,                # ends above the medial head's end
         "shape": {"peak": 0.45, "square": 2.5, "lateral": (16.0, 7.0), "medial": 26.0,  # beside the lateral head
                   "anterior": ((0, 12.0), (0.5, 6.0), (1, 2.0)), "posterior": ((0, 30.0), (0.5, 36.0), (1, 24.0))},
         "mms": {"points": 20, "slices": 14, "total_mass": 22.0}},
        {"head": "lateral head", "file": "r_triceps_lateral_head",
         "origin": ("humerus", (48.0, 13.0, -11.0)),
         "controls": [("humerus", (232.0, 3.0, -34.0))],
         "insertion": ("forearm", (-20.0, 1.0, -20.0)),
         "tendon_origin": 12.0, "tendon_insertion": 72.0,
         "shape": {"peak": 0.5, "square": 2.5, "lateral": 27.0, "medial": (16.0, 7.0),  # beside the long head
                   "anterior": (4.0, 2.0), "posterior": ((0, 28.0), (0.5, 33.0), (1, 22.0))},  # over the medial head
         "mms": {"points": 20, "slices": 12, "total_mass": 16.0}},
        {"head": "medial head", "file": "r_triceps_medial_head",
         "origin": ("humerus", (95.0, -7.0, -10.0)),
         "controls": [("humerus", (232.0, -7.0, -33.0))],
         "insertion": ("forearm", (-20.0, -6.0, -20.0)),
         "tendon_origin": 8.0, "tendon_insertion": 42.0,
         "shape": {"peak": 0.6, "square": 2.5, "lateral": 25.0, "medial": 21.0,  # deep, on the humerus
                   "anterior": ((0, 2.5), (0.4, 9.5), (1, 20.0)), "posterior": (4.0, 1.5)},  # under the long and lateral heads
         "mms": {"points": 24, "slices": 10, "total_mass": 12.0}},
    ]},
    {"name": "r_brachialis", "id": 202, "groups": ["right_upper_arm"], "heads": [
        {"head": "", "file": "r_brachialis",
         "origin": ("humerus", (150.0, 0.0, 11.5)),                      # front of the lower half of the humerus
         "insertion": ("forearm", (22.0, -5.0, 15.0)),                   # coronoid process of the ulna
         "tendon_origin": 8.0, "tendon_insertion": 32.0,
         "shape": {"peak": 0.68, "square": 2.5, "lateral": (14.0, 24.0), "medial": (16.0, 27.0),
                   "anterior": ((0, 3.0), (0.45, 5.0), (0.7, 24.0), (1, 24.0)),  # thin under the biceps, thick below it
                   "posterior": (1.5, 4.0)},  # on the humerus
         "mms": {"points": 16, "slices": 10, "total_mass": 15.0}},
    ]},
]

# Parameters every head shares (MuscleRig's quasi-static muscle with exact volume: each frame is
# the equilibrium on that frame's line; the bulge keeps the belly's volume).
MMS_COMMON = {"time_step": 0.01, "elasticity_h": 2.0, "elasticity_v": 5.0, "curvature_h": 2.0, "curvature_v": 5.0,
              "damping": 3.0, "length_stepsize": 5.0, "fiber_stiffness": 2.0, "shape_stiffness": 50.0,
              "contact_thickness": 0.5}  # mm kept between a belly and the bones and the other bellies

BONE_FILES = [  # name, DOF node, skin groups
    ("r_clavicle", CLAVICLE, ["right_shoulder"]),
    ("r_scapula", SCAPULA, ["right_shoulder"]),
    ("r_humerus", HUMERUS, ["right_upper_arm"]),
    ("r_ulna", FOREARM, ["right_lower_arm"]),
    ("r_radius", FOREARM, ["right_lower_arm"]),
]


def head_names() -> list:
    """(muscle, head, shape file stem, names a `.M` import may give its object) per head, in the
    file's order: the part is named after its shape file, or MUSCLE.N (N its action line's number),
    or the muscle's own name when it has one head."""
    out = []
    for m in MUSCLES:
        for k, h in enumerate(m["heads"]):
            names = [m["name"]] if len(m["heads"]) == 1 else [h["file"], f"{m['name']}.{k + 1}"]
            out.append((m["name"], h["head"], h["file"], names))
    return out


# ---- geometry -----------------------------------------------------------------------------------

def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def across(v, axis) -> np.ndarray:
    """v made perpendicular to `axis` (a unit vector) and normalized."""
    v = np.asarray(v, dtype=np.float64)
    return unit(v - (v @ axis) * axis)


def signed_volume(V, F) -> float:
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def loft(rings) -> tuple[np.ndarray, np.ndarray]:
    """A closed surface through rings of points: rings[0] and rings[-1] are single points (the
    poles), the others arrays [m, 3] of the same m. Faces come out facing outward."""
    m = len(rings[1])
    V = [np.asarray(rings[0], dtype=np.float64).reshape(1, 3)]
    V += [np.asarray(r, dtype=np.float64).reshape(m, 3) for r in rings[1:-1]]
    V.append(np.asarray(rings[-1], dtype=np.float64).reshape(1, 3))
    V = np.concatenate(V)
    last, inner = len(V) - 1, len(rings) - 2

    def ring(r, s):
        return 1 + (r - 1) * m + s % m

    F = [(0, ring(1, s + 1), ring(1, s)) for s in range(m)]
    for r in range(1, inner):
        for s in range(m):
            F.append((ring(r, s), ring(r, s + 1), ring(r + 1, s + 1)))
            F.append((ring(r, s), ring(r + 1, s + 1), ring(r + 1, s)))
    F += [(last, ring(inner, s), ring(inner, s + 1)) for s in range(m)]
    F = np.array(F, dtype=np.int64)
    if signed_volume(V, F) < 0:
        F = F[:, ::-1].copy()
    return V, F


def ellipse(c, e1, e2, a, b, segments):
    phi = 2 * math.pi * np.arange(segments) / segments
    return np.asarray(c) + np.outer(a * np.cos(phi), e1) + np.outer(b * np.sin(phi), e2)


def ellipsoid(c, axes, radii, rings=14, segments=24):
    """An ellipsoid: centre, three orthogonal unit axes, semi-axes along them (the third is the poles')."""
    e1, e2, e3 = (unit(a) for a in axes)
    r1, r2, r3 = radii
    c = np.asarray(c, dtype=np.float64)
    out = [c - r3 * e3]
    for k in range(1, rings):
        t = math.pi * k / rings
        out.append(ellipse(c - r3 * math.cos(t) * e3, e1, e2, r1 * math.sin(t), r2 * math.sin(t), segments))
    out.append(c + r3 * e3)
    return loft(out)


def smooth_curve(xs, ys, x):
    """Catmull-Rom (non-uniform) through the stations (xs, ys[k, n]) evaluated at x (a number)."""
    xs = np.asarray(xs, dtype=np.float64)
    ys = np.asarray(ys, dtype=np.float64)
    k = int(np.clip(np.searchsorted(xs, x) - 1, 0, len(xs) - 2))
    x0, x1 = xs[k], xs[k + 1]
    y0, y1 = ys[k], ys[k + 1]

    def slope(i):
        lo, hi = max(i - 1, 0), min(i + 1, len(xs) - 1)
        return (ys[hi] - ys[lo]) / (xs[hi] - xs[lo])

    h = x1 - x0
    t = (x - x0) / h
    h00, h10, h01, h11 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t, -2 * t**3 + 3 * t**2, t**3 - t**2
    return h00 * y0 + h10 * h * slope(k) + h01 * y1 + h11 * h * slope(k + 1)


def shaft(frame, stations, cap0, cap1, rings=40, segments=28, cap_rings=6):
    """A bone shaft lofted through stations (d, l, a, half-width, half-depth) of a bone frame
    (origin, down, lateral, anterior), closed by half-ellipsoidal caps cap0 and cap1 mm long."""
    origin, down, lat, ant = frame
    st = np.asarray(stations, dtype=np.float64)
    ds = st[:, 0]

    def section(d, scale=1.0, extra=0.0):
        l, a, w, t = smooth_curve(ds, st[:, 1:], float(np.clip(d, ds[0], ds[-1])))
        c = origin + (d + extra) * down + l * lat + a * ant
        return c, w * scale, t * scale

    out = []
    c, w, t = section(ds[0])
    out.append(c - cap0 * down)
    for k in range(1, cap_rings):
        s = k / cap_rings  # from the pole to the first station
        ck, wk, tk = section(ds[0], math.sin(0.5 * math.pi * s), -cap0 * math.cos(0.5 * math.pi * s))
        out.append(ellipse(ck, lat, ant, wk, tk, segments))
    for k in range(rings + 1):
        ck, wk, tk = section(ds[0] + (ds[-1] - ds[0]) * k / rings)
        out.append(ellipse(ck, lat, ant, wk, tk, segments))
    for k in range(cap_rings - 1, 0, -1):
        s = k / cap_rings
        ck, wk, tk = section(ds[-1], math.sin(0.5 * math.pi * s), cap1 * math.cos(0.5 * math.pi * s))
        out.append(ellipse(ck, lat, ant, wk, tk, segments))
    c, w, t = section(ds[-1])
    out.append(c + cap1 * down)
    return loft(out)


def curved_rod(points, radii, rings=30, segments=20, up=(0.0, 0.0, 1.0)):
    """A rod along a Bezier curve (control points [4, 3]) with (half-width, half-height) per end,
    interpolated, closed by round caps."""
    P = np.asarray(points, dtype=np.float64)

    def at(t):
        b = np.array([(1 - t) ** 3, 3 * t * (1 - t) ** 2, 3 * t**2 * (1 - t), t**3])
        db = np.array([-3 * (1 - t) ** 2, 3 * (1 - t) ** 2 - 6 * t * (1 - t), 6 * t * (1 - t) - 3 * t**2, 3 * t**2])
        return b @ P, unit(db @ P)

    out = []
    (w0, h0), (w1, h1) = radii
    c0, t0 = at(0.0)
    c1, t1 = at(1.0)
    out.append(c0 - t0 * min(w0, h0))
    for k in range(1, 4):
        s = math.sin(0.5 * math.pi * k / 4)
        e2 = across(up, t0)
        out.append(ellipse(c0 - t0 * min(w0, h0) * math.cos(0.5 * math.pi * k / 4), np.cross(e2, t0), e2, w0 * s,
                           h0 * s, segments))
    for k in range(rings + 1):
        t = k / rings
        c, tan = at(t)
        e2 = across(up, tan)
        bulge = 1.0 + 0.15 * math.sin(math.pi * t)
        out.append(ellipse(c, np.cross(e2, tan), e2, ((1 - t) * w0 + t * w1) * bulge, ((1 - t) * h0 + t * h1),
                           segments))
    for k in range(3, 0, -1):
        s = math.sin(0.5 * math.pi * k / 4)
        e2 = across(up, t1)
        out.append(ellipse(c1 + t1 * min(w1, h1) * math.cos(0.5 * math.pi * k / 4), np.cross(e2, t1), e2, w1 * s,
                           h1 * s, segments))
    out.append(c1 + t1 * min(w1, h1))
    return loft(out)


def plate(centre, outline, normal, thickness, rings=10):
    """A lens-shaped plate over a closed outline (points [m, 3] round a centre, in a plane with the
    given normal): half-thickness `thickness` at the centre, tapering to a rounded rim."""
    c = np.asarray(centre, dtype=np.float64)
    Q = np.asarray(outline, dtype=np.float64)
    n = unit(normal)
    half = [thickness * math.sqrt(1 - (k / rings) ** 2) for k in range(rings + 1)]
    out = [c + half[0] * n]
    out += [c + (k / rings) * (Q - c) + half[k] * n for k in range(1, rings)]
    out.append(Q)
    out += [c + (k / rings) * (Q - c) - half[k] * n for k in range(rings - 1, 0, -1)]
    out.append(c - half[0] * n)
    return loft(out)


def smooth_outline(points, per_edge=8):
    """A closed outline through the points (Catmull-Rom, uniform), per_edge points per edge."""
    P = np.asarray(points, dtype=np.float64)
    n = len(P)
    out = []
    for i in range(n):
        p0, p1, p2, p3 = P[(i - 1) % n], P[i], P[(i + 1) % n], P[(i + 2) % n]
        for k in range(per_edge):
            t = k / per_edge
            out.append(0.5 * (2 * p1 + (-p0 + p2) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t**2
                              + (-p0 + 3 * p1 - 3 * p2 + p3) * t**3))
    return np.array(out)


def merge(*meshes):
    V, F, off = [], [], 0
    for v, f in meshes:
        V.append(v)
        F.append(f + off)
        off += len(v)
    return np.concatenate(V), np.concatenate(F)


# ---- the skeleton's landmarks -------------------------------------------------------------------

class Landmarks:
    """The right arm's frames on the newton skeleton at its zero pose (BODY frame, mm)."""

    def __init__(self, template: str = TEMPLATE):
        from musclerig.skeleton import load_skeleton
        self.loaded = load_skeleton(template)
        sk = self.loaded.skeleton
        st = sk.state()
        sk.forward(st)
        self.sk, self.state = sk, st
        j = sk.joint_index
        self.S = np.array(st.joint_origin[j("r_shoulder")], dtype=np.float64)
        self.E = np.array(st.joint_origin[j("r_elbow")], dtype=np.float64)
        self.W = np.array(st.joint_origin[j("r_wrist")], dtype=np.float64)
        self.clav = np.array(st.joint_origin[j("r_clav")], dtype=np.float64)
        self.acromioclavicular = np.array(st.joint_origin[j("r_scap")], dtype=np.float64)
        flex = np.array(st.dof_frame[sk.dof_index("r_elbow_flexion")], dtype=np.float64)
        self.flexion_axis = unit(flex[:, 2])  # the DOF turns about its node's z (lateral)
        down = unit(self.E - self.S)
        lat = across(self.flexion_axis, down)
        self.upper = (self.S, down, lat, np.cross(lat, down))
        down = unit(self.W - self.E)
        lat = across(self.flexion_axis, down)
        self.fore = (self.E, down, lat, np.cross(lat, down))

    def humerus(self, d, l, a):
        o, down, lat, ant = self.upper
        return o + d * down + l * lat + a * ant

    def forearm(self, d, l, a):
        o, down, lat, ant = self.fore
        return o + d * down + l * lat + a * ant

    def place(self, where):
        bone, p = where
        if bone == "scapula":
            return np.asarray(p, dtype=np.float64)
        return self.humerus(*p) if bone == "humerus" else self.forearm(*p)

    def dof_of(self, bone: str) -> str:
        return {"scapula": SCAPULA, "humerus": HUMERUS, "forearm": FOREARM, "clavicle": CLAVICLE}[bone]

    def node_frame(self, dof: str):
        """A DOF node's frame at the zero pose: its axes (columns) and origin, BODY mm."""
        d = self.sk.dof_index(dof)
        D = np.array(self.state.dof_frame[d], dtype=np.float64)
        return D, np.array(self.state.joint_origin[self.sk.dof_joint[d]], dtype=np.float64)

    def to_node(self, dof: str, points) -> np.ndarray:
        """BODY points (mm, zero pose) in a DOF node's frame."""
        D, o = self.node_frame(dof)
        return (np.asarray(points, dtype=np.float64) - o) @ D

    def from_node(self, dof: str, points) -> np.ndarray:
        """A DOF node's points (mm) in the BODY frame at the zero pose."""
        D, o = self.node_frame(dof)
        return np.asarray(points, dtype=np.float64) @ D.T + o


# ---- the bones ----------------------------------------------------------------------------------

def humerus_mesh(L: Landmarks):
    _, down, lat, ant = L.upper
    stations = [  # d, l, a, half-width (lateral), half-depth (anterior)
        (8, 2, 0, 17, 16), (30, 1, 1, 13.5, 13), (55, 0, 1, 11.5, 11.5), (110, 0, 0, 10.5, 10.5),
        (170, 0, 0, 10.5, 10.0), (215, -1, -1, 13.5, 9.0), (245, -2, -2, 22, 8.5), (266, -3, -1, 30, 9.0),
        (280, -3, 1, 28, 10.0)]
    shaft_mesh = shaft(L.upper, stations, 6.0, 5.0)
    axis = L.flexion_axis
    head = ellipsoid(L.S + 1.5 * ant - 1.0 * down - 2.0 * lat, (lat, ant, down), (22.0, 22.0, 22.5), 18, 32)
    greater = ellipsoid(L.humerus(8, 17, 3), (lat, ant, down), (9.0, 12.0, 16.0))
    lesser = ellipsoid(L.humerus(12, -3, 15), (lat, ant, down), (7.0, 6.0, 10.0))
    # Trochlea and capitulum: one spool about the flexion axis, so the ulna turns round it.
    e2 = across(ant, axis)
    spool = ellipsoid(L.E - 2.0 * axis, (e2, np.cross(axis, e2), axis), (12.5, 12.5, 25.0), 16, 28)
    medial_epi = ellipsoid(L.humerus(270, -30, -2), (lat, ant, down), (9.0, 8.0, 9.0))
    lateral_epi = ellipsoid(L.humerus(270, 25, -1), (lat, ant, down), (6.0, 7.0, 8.0))
    return merge(shaft_mesh, head, greater, lesser, spool, medial_epi, lateral_epi)


def ulna_mesh(L: Landmarks):
    _, down, lat, ant = L.fore
    stations = [  # d, l, a, half-width, half-depth
        (-16, -4, -15, 10.0, 9.0), (5, -5, -11, 9.5, 8.5), (30, -6, -6, 8.0, 8.0), (70, -8, -4, 6.5, 6.5),
        (150, -11, -3, 5.5, 5.5), (215, -14, -2, 5.0, 5.0), (236, -15, -2, 7.5, 7.5)]
    shaft_mesh = shaft(L.fore, stations, 9.0, 5.0)
    olecranon = ellipsoid(L.forearm(-10, -3, -17), (lat, ant, down), (10.0, 8.5, 13.0))
    coronoid = ellipsoid(L.forearm(15, -5, 9), (lat, ant, down), (8.0, 6.5, 8.0))
    styloid = ellipsoid(L.forearm(242, -18, -3), (lat, ant, down), (3.5, 3.5, 6.0))
    return merge(shaft_mesh, olecranon, coronoid, styloid)


def radius_mesh(L: Landmarks):
    _, down, lat, ant = L.fore
    stations = [  # d, l, a, half-width, half-depth
        (14, 15, 1, 7.0, 7.0), (40, 15, 2, 7.5, 7.0), (100, 17, 1, 7.5, 6.5), (170, 14, 0, 9.0, 6.5),
        (215, 12, -1, 13.0, 8.0), (236, 11, -1, 17.0, 9.5)]
    shaft_mesh = shaft(L.fore, stations, 3.0, 5.0)
    head = ellipsoid(L.forearm(16, 15, 0), (lat, ant, down), (11.0, 11.0, 5.0), 10, 28)
    tuberosity = ellipsoid(L.forearm(34, 10, 3), (lat, ant, down), (5.0, 5.5, 8.0))
    styloid = ellipsoid(L.forearm(240, 24, -1), (lat, ant, down), (4.0, 5.0, 8.0))
    return merge(shaft_mesh, head, tuberosity, styloid)


def clavicle_mesh(L: Landmarks):
    a, b = L.clav + np.array([4.0, 0.0, 0.0]), L.acromioclavicular + np.array([-2.0, -2.0, 0.0])
    ctrl = [a, a + np.array([48.0, 20.0, 4.0]), b + np.array([-40.0, 8.0, 2.0]), b]
    return curved_rod(ctrl, [(8.5, 9.0), (10.0, 5.0)])


def scapula_mesh(L: Landmarks):
    glenoid = L.S + np.array([-27.0, -6.0, 0.0])
    medial = np.array([62.0, -80.0, glenoid[2]])
    s = unit(glenoid - medial)  # across the blade, medial border -> glenoid
    z = np.array([0.0, 0.0, 1.0])
    n = unit(np.cross(s, z))  # the dorsal side (lateral and back)

    def at(along, height, out=0.0):
        return medial + along * s + (height - medial[2]) * z + out * n

    outline = smooth_outline([at(4, 1445), at(42, 1436), at(74, 1424), at(88, 1410), at(90, 1372), at(62, 1322),
                              at(24, 1282), at(6, 1262), at(-1, 1300), at(0, 1380)], per_edge=6)
    blade = plate(at(40, 1370), outline, n, 4.0)
    cup = ellipsoid(glenoid - 2.0 * s, (n, z, s), (12.0, 18.0, 5.0), 10, 24)
    neck = ellipsoid(glenoid - 12.0 * s, (n, z, s), (10.0, 16.0, 10.0))
    # The spine of the scapula, rising from the blade's back to the acromion over the humeral head.
    spine = curved_rod([at(4, 1408, 2), at(40, 1418, 14), at(76, 1428, 18), L.S + np.array([5.0, -24.0, 34.0])],
                       [(4.0, 6.0), (6.0, 7.0)], up=n)
    acromion = ellipsoid(L.S + np.array([6.0, -14.0, 37.0]), (unit([0.4, 1.0, 0.0]), unit([1.0, -0.4, 0.0]), z),
                         (21.0, 13.0, 4.5))
    coracoid = curved_rod([at(80, 1420), at(86, 1428, -14), np.array([128.0, 18.0, 1414.0]),
                           np.array([130.0, 33.0, 1404.0])], [(6.0, 6.0), (5.0, 4.0)], up=z)
    return merge(blade, cup, neck, spine, acromion, coracoid)


BONE_BUILDERS = {"r_clavicle": clavicle_mesh, "r_scapula": scapula_mesh, "r_humerus": humerus_mesh,
                 "r_ulna": ulna_mesh, "r_radius": radius_mesh}


# ---- the muscles' shapes ------------------------------------------------------------------------

def polyline_point(points, distance):
    """The point `distance` mm along a polyline from its first point."""
    for a, b in zip(points, points[1:]):
        seg = float(np.linalg.norm(b - a))
        if distance <= seg:
            return a + (b - a) * (distance / seg), unit(b - a)
        distance -= seg
    raise ValueError("beyond the line's end")


def head_path(L: Landmarks, h) -> list:
    return [L.place(h["origin"])] + [L.place(c) for c in h.get("controls", [])] + [L.place(h["insertion"])]


def belly_ends(L: Landmarks, h):
    """The belly's ends on the rest line (BODY mm): tendon_origin from the origin, tendon_insertion
    from the insertion, along the path."""
    pts = head_path(L, h)
    length = sum(float(np.linalg.norm(b - a)) for a, b in zip(pts, pts[1:]))
    start, _ = polyline_point(pts, h["tendon_origin"])
    end, _ = polyline_point(pts, length - h["tendon_insertion"])
    return start, end, length


def shape_extents(sh, t) -> tuple:
    """The belly's section before its taper, `t` (0..1) along it: how far it reaches from the line
    (mm) toward lateral, medial, anterior, posterior. Each is a number, a pair (at the origin end,
    at the insertion end) between which it runs linearly, or stations ((t, mm), ...) joined by
    straight pieces."""
    def at(v):
        if np.isscalar(v):
            return float(v)
        if np.isscalar(v[0]):
            return (1 - t) * float(v[0]) + t * float(v[1])
        return float(np.interp(t, [x for x, _ in v], [y for _, y in v]))
    return tuple(at(sh[k]) for k in ("lateral", "medial", "anterior", "posterior"))


def section_frame(L: Landmarks, axis, tilt_deg: float = 0.0):
    """Directions across a belly (unit, perpendicular to its axis): lateral and anterior of the
    upper arm made perpendicular to the axis, turned by `tilt` degrees (lateral toward anterior)."""
    _, _, _, ant = L.upper
    e_a = across(ant, axis)
    e_l = np.cross(axis, e_a)
    c, s = math.cos(math.radians(tilt_deg)), math.sin(math.radians(tilt_deg))
    return c * e_l + s * e_a, -s * e_l + c * e_a


def section_inside(sh, t) -> float:
    """Where the line falls in the belly's section at `t`: 0 at the section's centre, 1 on its
    outline (the superellipse's own measure)."""
    lat, med, ant, post = shape_extents(sh, t)
    p = sh.get("square", 2.0)
    cx, cy = 0.5 * (lat - med), 0.5 * (ant - post)
    return abs(cx / (0.5 * (lat + med))) ** p + abs(cy / (0.5 * (ant + post))) ** p


def belly_mesh(L: Landmarks, h, rings=44, segments=32):
    """A fusiform belly between the rest belly's ends: superelliptic sections (exponent `square`,
    2 = an ellipse) reaching `lateral`, `medial`, `anterior`, `posterior` mm from the line at the
    thickest, which is at `peak` (0..1) along the belly; each section is that one scaled about the
    line, down to the tips (on the line), so a belly never reaches past its extents: heads packed
    side by side around their lines stay apart."""
    p0, p1, _ = belly_ends(L, h)
    sh = h["shape"]
    axis = unit(p1 - p0)
    e_l, e_a = section_frame(L, axis, sh.get("tilt", 0.0))
    gamma = math.log(0.5) / math.log(sh["peak"])
    power = 2.0 / sh.get("square", 2.0)
    phi = 2 * math.pi * np.arange(segments) / segments
    cos, sin = np.cos(phi), np.sin(phi)
    u = np.sign(cos) * np.abs(cos) ** power
    v = np.sign(sin) * np.abs(sin) ** power
    out = [p0]
    length = float(np.linalg.norm(p1 - p0))
    for k in range(1, rings):
        t = k / rings
        s = math.sin(math.pi * t ** gamma) ** 0.7
        lat, med, ant, post = shape_extents(sh, t)
        c = p0 + t * length * axis + s * (0.5 * (lat - med) * e_l + 0.5 * (ant - post) * e_a)
        out.append(c + s * (np.outer(0.5 * (lat + med) * u, e_l) + np.outer(0.5 * (ant + post) * v, e_a)))
    out.append(p1)
    return loft(out)


# ---- writing ------------------------------------------------------------------------------------

def obj_text(V, F) -> str:
    lines = [f"v {x:.3f} {y:.3f} {z:.3f}" for x, y, z in V]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in F]
    return "\n".join(lines) + "\n"


def mms_params(h):
    import musclerig_native as N
    p = N.MuscleParams()
    for key, value in {**MMS_COMMON, **h["mms"]}.items():
        setattr(p, key, value)
    p.mode = N.SolveMode.QUASI_STATIC
    p.volume = N.VolumeMode.EXACT
    p.mesh_file = h["file"] + ".obj"
    p.validate(h["file"])
    return p


def mms_instance(ident: int, h):
    """The `inst mms` of a head: its shape file and one key per row of the parameter table (Figure
    4.19's always, MuscleRig's where they differ from the thesis's values)."""
    import musclerig_native as N
    from musclerig.model import Quoted, make_field, make_instance
    p = mms_params(h)
    fields = [make_field("file", Quoted(p.mesh_file))]
    for row in N.muscle_parameters():
        value = getattr(p, row["name"])
        if row["kind"] == "enum":
            value = int(value)
        if not row["flags"] & N.PARAM_FIGURE and float(value) == row["thesis"]:
            continue
        fields.append(make_field(row["model_key"], row["choices"][value] if row["kind"] == "enum" else value))
    return make_instance("mms", ident, fields)


def _r(x) -> float:
    return round(float(x), 3) + 0.0  # no "-0"


def model_text(L: Landmarks) -> str:
    from musclerig.model import Quoted, make_field, make_instance, model_file_text
    norm = L.loaded.normalization
    inst = [make_instance("skeleton", 1, [
        make_field("high", _r(norm["total_height"])), make_field("spine_ratio", _r(norm["spine_ratio"])),
        make_field("high_lateral_scale", _r(norm["high_lateral_scale"])),
        make_field("low_lateral_scale", _r(norm["low_lateral_scale"])),
        make_field("frontal_ratio", _r(norm["frontal_ratio"])), make_field("gender", "male"),
        make_field("template", Quoted("newton.tpl"))])]
    for k, (name, dof, groups) in enumerate(BONE_FILES):
        inst.append(make_instance("bone", 100 + k, [make_field("name", Quoted(name)), make_field("parent", "joint", dof),
                                                   make_field("file", Quoted(name + ".obj")),
                                                   make_field("group", *groups)]))
    mms_id = 1
    mms = []
    for m in MUSCLES:
        fields = [make_field("name", Quoted(m["name"])), make_field("type", "muscle"), make_field("group", *m["groups"])]
        for h in m["heads"]:
            def attach(where):
                dof = L.dof_of(where[0])
                return ("joint", dof, "position", *map(_r, L.to_node(dof, L.place(where))))
            fields.append(make_field("origin", *attach(h["origin"])))
            for c in h.get("controls", []):
                fields.append(make_field("control", *attach(c)))
            fields.append(make_field("insertion", *attach(h["insertion"])))
            fields += [make_field("tendon_origin", _r(h["tendon_origin"])),
                       make_field("tendon_insertion", _r(h["tendon_insertion"])), make_field("mms", mms_id),
                       make_field("rotation", 0)]
            mms.append(mms_instance(mms_id, h))
            mms_id += 1
        inst.append(make_instance("model", m["id"], fields))
    header = ("# The right arm on the newton BODY skeleton: bones, the biceps brachii (two heads), the triceps\n"
              "# brachii (three heads) and the brachialis. Written by tools/make_arm_sample.py.\n")
    return header + model_file_text(MODEL, inst + mms)


def check(L: Landmarks, files: dict) -> None:
    """The sample's own checks: each rest belly on one straight segment of its line (the shape is
    resampled along the belly's chord) and its line well inside it, closed and manifold muscle
    shapes, bones facing outward."""
    import musclerig_native as N
    for m in MUSCLES:
        for h in m["heads"]:
            pts = head_path(L, h)
            length = belly_ends(L, h)[2]
            arc = 0.0
            for a, b in zip(pts, pts[1:]):  # the rest belly lies on one segment (resampling is along its chord)
                seg = float(np.linalg.norm(b - a))
                if arc < h["tendon_origin"] + 1e-6 and length - h["tendon_insertion"] <= arc + seg + 1e-6:
                    break
                arc += seg
            else:
                raise ValueError(f"{h['file']}: the rest belly spans a control point; change its tendons")
            inside = max(section_inside(h["shape"], t) for t in np.linspace(0.0, 1.0, 41))
            if inside > 0.95:  # the grid's rays start on the line: it must run inside every section
                raise ValueError(f"{h['file']}: the line runs at the edge of the belly ({inside:.2f}); widen it there")
            V, F = files[h["file"] + ".obj"]
            N.validate_closed_mesh(V, F.astype(np.int32), h["file"])
    for name in BONE_BUILDERS:
        V, F = files[name + ".obj"]
        if signed_volume(V, F) <= 0:
            raise ValueError(f"{name}: the bone mesh is inside out")


def sample_texts(template: str = TEMPLATE) -> dict:
    """Every file of the sample: name -> its text."""
    L = Landmarks(template)
    files = {}
    for name, dof, _ in BONE_FILES:
        V, F = BONE_BUILDERS[name](L)
        files[name + ".obj"] = (L.to_node(dof, V), F)
    for m in MUSCLES:
        for h in m["heads"]:
            files[h["file"] + ".obj"] = belly_mesh(L, h)
    check(L, files)
    texts = {name: obj_text(*vf) for name, vf in files.items()}
    for m in MUSCLES:
        for h in m["heads"]:
            what = f"{m['name'].replace('r_', 'right ').replace('_', ' ')}" + (f", {h['head']}" if h["head"] else "")
            texts[h["file"] + ".mms"] = (f"# {what} (samples/arm/arm.M). Written by tools/make_arm_sample.py.\n"
                                         + mms_params(h).to_text())
    texts[MODEL] = model_text(L)
    # the skeleton beside the model: a model reads its files only from its own folder
    for name in ("newton.tpl", "newton.jts"):
        texts[name] = open(os.path.join(os.path.dirname(template), name), encoding="ascii").read()
    return texts


def main(out: str = OUT) -> None:
    texts = sample_texts()
    os.makedirs(out, exist_ok=True)
    for name, text in sorted(texts.items()):
        with open(os.path.join(out, name), "w", encoding="ascii", newline="\n") as fh:
            fh.write(text)
    print(f"wrote {len(texts)} files into {out}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else OUT)
