"""Builds, with the `opensim` API, small OpenSim models exercising what gait2392 lacks, and OpenSim's figures for them.

Runs with a Python that has the `opensim` package (4.6 from PyPI); `opensim` is NOT a dependency of
MuscleRig, of the add-on or of `make test` -- only of this script (see docs/opensim.md):

    /tmp/osimvenv/bin/python tools/opensim_small_models.py [OUT_DIR]     (default tests/data/opensim/small)

For each case it writes NAME.osim (printed by OpenSim, XML comments stripped) and NAME.json. The figures
are computed from the .osim as written (reloaded), so they describe exactly the committed file:

- wrap_cylinder, wrap_sphere, wrap_ellipsoid, wrap_torus, wrap_cylinder_range: a pin joint (coordinate
  `theta` about z) between ground and `link`; one muscle from ground to link whose path wraps over a
  wrap object fixed in ground over part of the sweep and is straight over the rest. Each sample holds
  the muscle length (mm), OpenSim's moment arm about theta (mm per rad, r = -dL/dq) and whether the path
  wrapped (OpenSim's current path has more points than the active path points).
- joints: FreeJoint -> PinJoint -> UniversalJoint -> BallJoint -> WeldJoint chain, offset frames with
  non-zero orientations, a CoordinateCouplerConstraint (universal_y = SimmSpline(pin_angle)); a muscle
  spanning the chain.
- custom_functions: a CustomJoint whose six transform axes use LinearFunction, a non-orthogonal axis,
  MultiplierFunction, Constant, PiecewiseLinearFunction, and a spline written as <NaturalCubicSpline>
  (OpenSim reads that tag as a SimmSpline); a muscle with a MovingPathPoint and a ConditionalPathPoint.

Samples hold every coordinate's value in model units (rad, m), each body's frame in ground (origin mm,
rotation row-major) and the muscle lengths (mm). Values are set with Coordinate.setValue(state, v, False)
and the state realized to position; coupled coordinates are set to the coupler function's value first.
These models are MuscleRig's own test fixtures (no third-party data).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from reference_json import compact_json, r6, r9  # noqa: E402

try:
    import opensim as osim
except ImportError:  # pragma: no cover
    sys.exit("tools/opensim_small_models.py needs the `opensim` package (pip install opensim); "
             "see docs/opensim.md. It is not a MuscleRig dependency.")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_OUT = os.path.join(ROOT, "tests", "data", "opensim", "small")
V = osim.Vec3
N_SAMPLES = 25
EVENT_STEP = 1e-3          # rad: fine sweep that locates wrap engage/release and side switches
EVENT_MARGIN = 0.015       # rad: samples are kept at least this far from such events
EVENT_JUMP_M = 0.5e-3      # m: a length change per fine step above this is reported as a jump
EVENT_ARM_JUMP_M = 5e-3    # m per rad: a moment-arm change per fine step above this is reported


def simm(xs, ys):
    f = osim.SimmSpline()
    for x, y in zip(xs, ys):
        f.addPoint(float(x), float(y))
    return f


def piecewise_linear(xs, ys):
    f = osim.PiecewiseLinearFunction()
    for x, y in zip(xs, ys):
        f.addPoint(float(x), float(y))
    return f


def muscle(name):
    # Thelen2003Muscle: a real muscle class with a small XML footprint; only its path matters here.
    return osim.Thelen2003Muscle(name, 200.0, 0.08, 0.12, 0.1)


def body(name, com=(0, -0.1, 0)):
    return osim.Body(name, 1.0, V(*com), osim.Inertia(0.01, 0.01, 0.01))


# --------------------------------------------------------------------------------------- wrap cases
def wrap_model(name, kind, quadrant, geom, points, wrap_range=None, theta_range=(-1.2, 1.2)):
    m = osim.Model()
    m.setName(name)
    link = body("link")
    m.addBody(link)
    j = osim.PinJoint("pin", m.getGround(), V(0, 0, 0), V(0, 0, 0), link, V(0, 0, 0), V(0, 0, 0))
    c = j.updCoordinate()
    c.setName("theta")
    c.setRangeMin(theta_range[0])
    c.setRangeMax(theta_range[1])
    m.addJoint(j)
    w = {"cylinder": osim.WrapCylinder, "sphere": osim.WrapSphere, "ellipsoid": osim.WrapEllipsoid,
         "torus": osim.WrapTorus}[kind]()
    w.setName(kind)
    for k, v in geom.items():
        getattr(w, "set_" + k)(V(*v) if isinstance(v, tuple) else v)
    w.set_quadrant(quadrant)
    m.updGround().addWrapObject(w)
    mu = muscle("muscle")
    frames = {"ground": m.updGround(), "link": link}
    for pname, frame, loc in points:
        mu.addNewPathPoint(pname, frames[frame], V(*loc))
    m.addForce(mu)
    mu.updGeometryPath().addPathWrap(w)
    if wrap_range is not None:
        pw = mu.updGeometryPath().updWrapSet().get(0)
        pw.set_range(0, wrap_range[0])
        pw.set_range(1, wrap_range[1])
    return m


WRAP_CASES = [
    # name, kind, quadrant, geometry, path points, path-wrap range
    ("wrap_cylinder", "cylinder", "+x", {"radius": 0.03, "length": 0.2},
     [("origin", "ground", (0.04, 0.2, 0.01)), ("insertion", "link", (0.04, -0.2, -0.01))], None),
    ("wrap_sphere", "sphere", "all", {"radius": 0.03},
     [("origin", "ground", (0.04, 0.2, 0.01)), ("insertion", "link", (0.04, -0.2, -0.01))], None),
    ("wrap_ellipsoid", "ellipsoid", "all",
     {"dimensions": (0.04, 0.025, 0.03), "xyz_body_rotation": (0.2, 0.1, 0.3), "translation": (0.005, 0.0, 0.0)},
     [("origin", "ground", (0.04, 0.2, 0.01)), ("insertion", "link", (0.04, -0.2, -0.01))], None),
    ("wrap_torus", "torus", "all",
     {"inner_radius": 0.01, "outer_radius": 0.06, "xyz_body_rotation": (math.pi / 2, 0.0, 0.0)},
     [("origin", "ground", (0.04, 0.2, 0.01)), ("insertion", "link", (0.04, -0.2, -0.01))], None),
    # three points; the wrap applies to the segment between path points 1 and 2 only (1-based range),
    # the link-fixed segment 2-3 would cross the cylinder if it were not excluded
    ("wrap_cylinder_range", "cylinder", "-x", {"radius": 0.03, "length": 0.2, "translation": (0.0, 0.0, 0.0)},
     [("origin", "ground", (0.04, 0.2, 0.01)), ("via", "link", (0.04, -0.2, -0.01)),
      ("insertion", "link", (-0.03, 0.05, 0.0))], (1, 2)),
]


# ---------------------------------------------------------------------------- several wraps on one path
# A pin joint as in the single-wrap cases, a muscle from ground to link over two or three wrap objects
# (on ground and on the link), listed in its PathWrapSet in the order given. OpenSim treats a path with
# more than one wrap differently (GeometryPath::applyWrapObjects: up to 8 rounds, each wrap seeing the
# tangent points the others left; a cylinder's tangent points slid until the spiral is tangent within
# 0.1 degree), and its computeMomentArm is not -dL/dq there, so each sample also holds -dL/dq by central
# differences of getLength (MULTI_DIFF_STEP) under `minus_dl_dq_mm`, and the wrap objects the current
# path passes over, in path order, under `over`.
MULTI_DIFF_STEP = 1e-5     # rad
MULTI_N_SAMPLES = 41
CYL_LINK = ("cyl_link", "cylinder", "link", "+x", {"radius": 0.02, "length": 0.2, "translation": (0.045, -0.12, 0.0)})
MULTI_POINTS = [("origin", "ground", (0.04, 0.2, 0.01)), ("insertion", "link", (0.03, -0.3, -0.01))]
MULTI_WRAP_CASES = [
    # name, [(wrap name, kind, body, quadrant, geometry)] in PathWrapSet order, path points
    ("wrap_two_cylinders", [("cyl_pin", "cylinder", "ground", "+x", {"radius": 0.03, "length": 0.2}), CYL_LINK],
     MULTI_POINTS),
    ("wrap_sphere_cylinder", [("sphere", "sphere", "ground", "+x", {"radius": 0.03}), CYL_LINK], MULTI_POINTS),
    ("wrap_cylinder_sphere", [CYL_LINK, ("sphere", "sphere", "ground", "+x", {"radius": 0.03})], MULTI_POINTS),
    ("wrap_ellipsoid_cylinder",
     [("ellipsoid", "ellipsoid", "ground", "+x",
       {"dimensions": (0.035, 0.025, 0.03), "xyz_body_rotation": (0.2, 0.1, 0.3), "translation": (0.005, 0.0, 0.0)}),
      CYL_LINK], MULTI_POINTS),
    ("wrap_three", [("sphere", "sphere", "ground", "+x", {"radius": 0.012, "translation": (0.035, 0.11, 0.0)}),
                    ("cyl_pin", "cylinder", "ground", "+x", {"radius": 0.03, "length": 0.2}), CYL_LINK],
     MULTI_POINTS),
]


def multi_wrap_model(name, wraps, points, theta_range=(-1.2, 1.2)):
    m = osim.Model()
    m.setName(name)
    link = body("link")
    m.addBody(link)
    j = osim.PinJoint("pin", m.getGround(), V(0, 0, 0), V(0, 0, 0), link, V(0, 0, 0), V(0, 0, 0))
    c = j.updCoordinate()
    c.setName("theta")
    c.setRangeMin(theta_range[0])
    c.setRangeMax(theta_range[1])
    m.addJoint(j)
    frames = {"ground": m.updGround(), "link": link}
    objects = []
    for wname, kind, frame, quadrant, geom in wraps:
        w = {"cylinder": osim.WrapCylinder, "sphere": osim.WrapSphere, "ellipsoid": osim.WrapEllipsoid,
             "torus": osim.WrapTorus}[kind]()
        w.setName(wname)
        for k, v in geom.items():
            getattr(w, "set_" + k)(V(*v) if isinstance(v, tuple) else v)
        w.set_quadrant(quadrant)
        frames[frame].addWrapObject(w)
        objects.append(w)
    mu = muscle("muscle")
    for pname, frame, loc in points:
        mu.addNewPathPoint(pname, frames[frame], V(*loc))
    m.addForce(mu)
    gp = mu.updGeometryPath()
    for w in objects:
        gp.addPathWrap(w)
    for i in range(gp.getWrapSet().getSize()):  # unique names (OpenSim would rename the duplicates itself)
        gp.updWrapSet().get(i).setName("pathwrap_" + objects[i].getName())
    return m


def _over(gp, s):
    """The wrap objects the current path passes over, in path order (each wrap's two tangent points
    are next to each other in the current path)."""
    cp = gp.getCurrentPath(s)
    out, prev = [], None
    for k in range(cp.getSize()):
        wp = osim.PathWrapPoint.safeDownCast(cp.get(k))
        name = wp.getWrapObject().getName() if wp is not None else None
        if name is not None and prev != name:
            out.append(name)
        prev = None if (name is not None and prev == name) else name
    return out


# --------------------------------------------------------------------------------------- joints case
COUPLER_X = [-1.0, -0.3, 0.4, 1.0]
COUPLER_Y = [-0.4, 0.05, 0.2, 0.6]


def joints_model():
    m = osim.Model()
    m.setName("joints")
    g = m.getGround()
    b = {n: body(n) for n in ("base", "link1", "link2", "link3", "link4")}
    for x in b.values():
        m.addBody(x)
    free = osim.FreeJoint("free", g, V(0.1, 0.9, -0.05), V(0.1, -0.2, 0.3), b["base"], V(0, 0.05, 0), V(0, 0, 0))
    pin = osim.PinJoint("pin", b["base"], V(0.02, -0.1, 0.01), V(0.3, 0.2, -0.1),
                        b["link1"], V(0.0, 0.08, 0.0), V(-0.2, 0.0, 0.4))
    uni = osim.UniversalJoint("universal", b["link1"], V(0.0, -0.2, 0.02), V(0.0, 0.0, 0.5),
                              b["link2"], V(0.01, 0.05, 0.0), V(0.1, 0.0, 0.0))
    ball = osim.BallJoint("ball", b["link2"], V(0.0, -0.15, 0.0), V(0.2, 0.0, 0.0),
                          b["link3"], V(0.0, 0.03, 0.01), V(0.0, -0.3, 0.0))
    weld = osim.WeldJoint("weld", b["link3"], V(0.03, -0.1, 0.0), V(0.1, 0.2, 0.3),
                          b["link4"], V(0.0, 0.02, 0.0), V(0.0, 0.0, -0.2))
    names = {"free": ["free_rx", "free_ry", "free_rz", "free_tx", "free_ty", "free_tz"],
             "pin": ["pin_angle"], "universal": ["universal_x", "universal_y"],
             "ball": ["ball_x", "ball_y", "ball_z"]}
    ranges = {"free_tx": (-0.5, 0.5), "free_ty": (0.0, 1.5), "free_tz": (-0.5, 0.5), "pin_angle": (-1.0, 1.0)}
    for j in (free, pin, uni, ball):
        for i, n in enumerate(names[j.getName()]):
            c = j.upd_coordinates(i)
            c.setName(n)
            lo, hi = ranges.get(n, (-1.2, 1.2))
            c.setRangeMin(lo)
            c.setRangeMax(hi)
        m.addJoint(j)
    m.addJoint(weld)
    cc = osim.CoordinateCouplerConstraint()
    cc.setName("coupler")
    indep = osim.ArrayStr()
    indep.append("pin_angle")
    cc.setIndependentCoordinateNames(indep)
    cc.setDependentCoordinateName("universal_y")
    cc.setFunction(_given(simm(COUPLER_X, COUPLER_Y)))
    m.addConstraint(cc)
    mu = muscle("chain_muscle")
    mu.addNewPathPoint("origin", g, V(0.15, 1.0, 0.0))
    mu.addNewPathPoint("p_base", b["base"], V(0.05, -0.05, 0.02))
    mu.addNewPathPoint("p_link2", b["link2"], V(0.03, -0.05, 0.0))
    mu.addNewPathPoint("insertion", b["link4"], V(0.02, -0.06, -0.01))
    m.addForce(mu)
    return m


# ----------------------------------------------------------------------------------- custom functions
def custom_model():
    m = osim.Model()
    m.setName("custom_functions")
    link = body("link")
    m.addBody(link)
    st = osim.SpatialTransform()
    st.updTransformAxis(0).setCoordinateNames(_arr(["q1"]))
    st.updTransformAxis(0).setAxis(V(1, 1, 0))
    st.updTransformAxis(0).setFunction(_given(osim.LinearFunction(1.0, 0.0)))
    st.updTransformAxis(1).setCoordinateNames(_arr(["q2"]))
    st.updTransformAxis(1).setAxis(V(0.0, 0.3, 1.0))
    inner = _given(simm([-1.0, 0.0, 0.5, 1.0], [-0.8, 0.1, 0.3, 0.9]))
    st.updTransformAxis(1).setFunction(_given(osim.MultiplierFunction(inner, 0.5)))
    st.updTransformAxis(2).setAxis(V(1, 0, 0))
    st.updTransformAxis(2).setFunction(_given(osim.Constant(0.15)))
    st.updTransformAxis(3).setCoordinateNames(_arr(["q1"]))
    st.updTransformAxis(3).setAxis(V(1, 0, 0))
    st.updTransformAxis(3).setFunction(_given(piecewise_linear([-1.0, 0.0, 0.6, 1.0], [-0.02, 0.0, 0.03, 0.02])))
    st.updTransformAxis(4).setCoordinateNames(_arr(["q1"]))
    st.updTransformAxis(4).setAxis(V(0, 1, 0))
    st.updTransformAxis(4).setFunction(_given(simm([-1.0, -0.4, 0.1, 0.5, 1.0], [-0.30, -0.32, -0.31, -0.29, -0.30])))
    st.updTransformAxis(5).setCoordinateNames(_arr(["q2"]))
    st.updTransformAxis(5).setAxis(V(0, 0, 1))
    st.updTransformAxis(5).setFunction(_given(osim.LinearFunction(0.02, 0.01)))
    j = osim.CustomJoint("custom", m.getGround(), V(0.0, 1.0, 0.0), V(0.1, 0.0, -0.2),
                         link, V(0.0, 0.05, 0.0), V(0.0, 0.2, 0.0), st)
    j.finalizeFromProperties()  # creates the coordinates named by the transform axes
    for i, n in enumerate(["q1", "q2"]):
        c = j.upd_coordinates(i)
        c.setName(n)
        c.setRangeMin(-1.0)
        c.setRangeMax(1.0)
    m.addJoint(j)
    mu = muscle("muscle")
    mu.addNewPathPoint("origin", m.updGround(), V(0.05, 1.2, 0.02))
    mp = osim.MovingPathPoint()
    mp.setName("moving")
    mp.setParentFrame(link)
    q1 = j.get_coordinates(0)
    mp.setXCoordinate(q1)
    mp.setYCoordinate(q1)
    mp.setZCoordinate(q1)
    mp.set_x_location(piecewise_linear([-1.0, 0.0, 1.0], [0.02, 0.04, 0.03]))
    mp.set_y_location(simm([-1.0, 0.0, 1.0], [-0.05, -0.08, -0.06]))
    mp.set_z_location(osim.Constant(0.01))
    mu.updGeometryPath().updPathPointSet().adoptAndAppend(mp)
    cp = osim.ConditionalPathPoint()
    cp.setName("conditional")
    cp.setParentFrame(link)
    cp.set_location(V(0.04, -0.15, 0.0))
    cp.setCoordinate(j.get_coordinates(1))
    cp.setRangeMin(-0.2)
    cp.setRangeMax(1.0)
    mu.updGeometryPath().updPathPointSet().adoptAndAppend(cp)
    mu.addNewPathPoint("insertion", link, V(0.0, -0.3, 0.01))
    m.addForce(mu)
    return m


def more_functions_model():
    """Sine, PolynomialFunction and StepFunction on a CustomJoint; beside the muscle a Ligament and a
    PathActuator (path forces that are not muscles) and three markers (on ground and on the link)."""
    m = osim.Model()
    m.setName("more_functions")
    link = body("link")
    m.addBody(link)
    st = osim.SpatialTransform()
    st.updTransformAxis(0).setCoordinateNames(_arr(["q1"]))
    st.updTransformAxis(0).setAxis(V(0, 0, 1))
    st.updTransformAxis(0).setFunction(_given(osim.Sine(0.8, 1.7, 0.3, 0.1)))
    st.updTransformAxis(1).setCoordinateNames(_arr(["q2"]))
    st.updTransformAxis(1).setAxis(V(1, 0, 0))
    coeffs = osim.Vector(4, 0.0)
    for i, c in enumerate((0.3, -0.2, 0.9, 0.05)):  # 0.3 q^3 - 0.2 q^2 + 0.9 q + 0.05 if highest first
        coeffs.set(i, c)
    st.updTransformAxis(1).setFunction(_given(osim.PolynomialFunction(coeffs)))
    st.updTransformAxis(2).setAxis(V(0, 1, 0))
    st.updTransformAxis(2).setFunction(_given(osim.Constant(0.0)))
    st.updTransformAxis(3).setCoordinateNames(_arr(["q1"]))
    st.updTransformAxis(3).setAxis(V(1, 0, 0))
    st.updTransformAxis(3).setFunction(_given(osim.StepFunction(-0.3, 0.5, -0.02, 0.04)))
    st.updTransformAxis(4).setCoordinateNames(_arr(["q2"]))
    st.updTransformAxis(4).setAxis(V(0, 1, 0))
    st.updTransformAxis(4).setFunction(_given(osim.Sine(0.03, 2.0, 0.0, -0.25)))
    st.updTransformAxis(5).setAxis(V(0, 0, 1))
    st.updTransformAxis(5).setFunction(_given(osim.Constant(0.0)))
    j = osim.CustomJoint("custom", m.getGround(), V(0.0, 1.0, 0.0), V(0.0, 0.0, 0.0),
                         link, V(0.0, 0.05, 0.0), V(0.0, 0.0, 0.0), st)
    j.finalizeFromProperties()
    for i, n in enumerate(["q1", "q2"]):
        c = j.upd_coordinates(i)
        c.setName(n)
        c.setRangeMin(-1.0)
        c.setRangeMax(1.0)
    m.addJoint(j)
    mu = muscle("muscle")
    mu.addNewPathPoint("origin", m.updGround(), V(0.05, 1.2, 0.02))
    mu.addNewPathPoint("insertion", link, V(0.0, -0.3, 0.01))
    m.addForce(mu)
    lig = osim.Ligament()
    lig.setName("ligament")
    lig.updGeometryPath().appendNewPathPoint("lig_origin", m.updGround(), V(-0.04, 1.1, 0.0))
    lig.updGeometryPath().appendNewPathPoint("lig_insertion", link, V(-0.03, -0.1, 0.0))
    lig.set_resting_length(0.2)
    lig.set_pcsa_force(100.0)
    lig.setForceLengthCurve(_given(simm([0.0, 1.0, 1.1, 2.0], [0.0, 0.0, 0.5, 10.0])))
    m.addForce(lig)
    pa = osim.PathActuator()
    pa.setName("actuator")
    pa.addNewPathPoint("pa_origin", m.updGround(), V(0.06, 1.0, -0.03))
    pa.addNewPathPoint("pa_insertion", link, V(0.05, -0.2, -0.02))
    pa.setOptimalForce(50.0)
    m.addForce(pa)
    for name, frame, loc in (("m_ground", m.getGround(), (0.1, 0.2, 0.3)), ("m_link_a", link, (0.02, -0.1, 0.0)),
                             ("m_link_b", link, (-0.05, -0.25, 0.04))):
        m.addMarker(osim.Marker(name, frame, V(*loc)))
    return m


def markers_in_ground(path, sweep_values):
    """Each sample's marker locations in ground (mm), for the markers' test."""
    m = osim.Model(path)
    s = m.initSystem()
    cs = m.getCoordinateSet()
    out = []
    for vals in sweep_values:
        for i in range(cs.getSize()):
            c = cs.get(i)
            if c.getName() in vals:
                c.setValue(s, r9(vals[c.getName()]), False)
        m.realizePosition(s)
        ms = m.getMarkerSet()
        out.append({ms.get(i).getName(): [r6(1000.0 * x) for x in
                                          (ms.get(i).getLocationInGround(s).get(k) for k in range(3))]
                    for i in range(ms.getSize())})
    return out


def _given(obj):
    """Hand `obj` over to the OpenSim object it is passed to (adopting setters), so Python never frees it."""
    obj.thisown = False
    return obj


def _arr(names):
    a = osim.ArrayStr()
    for n in names:
        a.append(n)
    return a


# ------------------------------------------------------------------------------------------ figures
def write_model(m, path, natural_spline_axis=None):
    m.finalizeConnections()
    m.printToXML(path)
    with open(path, encoding="utf-8") as f:
        text = f.read()
    text = re.sub(r"[ \t]*<!--.*?-->\n?", "", text, flags=re.S)
    if natural_spline_axis:
        # write the given TransformAxis's SimmSpline as <NaturalCubicSpline> (OpenSim reads it as SimmSpline)
        start = text.index(f'<TransformAxis name="{natural_spline_axis}">')
        end = text.index("</TransformAxis>", start)
        block = text[start:end].replace("<SimmSpline", "<NaturalCubicSpline").replace("</SimmSpline>",
                                                                                    "</NaturalCubicSpline>")
        text = text[:start] + block + text[end:]
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)


def frames(m, s):
    out = {}
    for i in range(m.getBodySet().getSize()):
        b = m.getBodySet().get(i)
        t = b.getTransformInGround(s)
        out[b.getName()] = {"origin_mm": [r6(1000.0 * t.p().get(k)) for k in range(3)],
                            "rotation": [[r9(t.R().get(a, c)) for c in range(3)] for a in range(3)]}
    return out


def coupler_map(m):
    """dependent coordinate -> (function, independent coordinate names)."""
    out = {}
    cs = m.getConstraintSet()
    for i in range(cs.getSize()):
        cc = osim.CoordinateCouplerConstraint.safeDownCast(cs.get(i))
        if cc is None:
            raise SystemExit(f"unsupported constraint {cs.get(i).getConcreteClassName()}")
        names = cc.getIndependentCoordinateNames()
        out[cc.getDependentCoordinateName()] = (cc.getFunction(), [names.get(k) for k in range(names.getSize())])
    return out


def _set(m, s, coords, couplers, vals):
    vals = dict(vals)
    for dep, (f, ind) in couplers.items():
        vals[dep] = r9(f.calcValue(osim.Vector([vals[n] for n in ind])))
    for c in coords:
        c.setValue(s, vals[c.getName()], False)
    m.realizePosition(s)
    return vals


def _wrapped(gp, s):
    pps = gp.getPathPointSet()
    n_active = sum(1 for k in range(pps.getSize()) if pps.get(k).isActive(s))
    return gp.getCurrentPath(s).getSize() > n_active


def scan_events(path, coord, lo, hi, step=EVENT_STEP, over=False):
    """Where, over a fine sweep of one coordinate, a path wraps/unwraps, switches sides (moment arm jump)
    or its length jumps: [{coordinate value (mid-step), kind, muscle}]."""
    m = osim.Model(path)
    s = m.initSystem()
    c = m.getCoordinateSet().get(coord)
    muscles = [m.getMuscles().get(i) for i in range(m.getMuscles().getSize())]
    prev = None
    events = []
    for q in np.arange(lo, hi + step / 2, step):
        c.setValue(s, float(q), False)
        m.realizePosition(s)
        cur = [(mu.getLength(s), mu.computeMomentArm(s, c), _wrapped(mu.getGeometryPath(), s),
                _over(mu.getGeometryPath(), s) if over else None) for mu in muscles]
        if prev is not None:
            for mu, (l0, r0, w0, o0), (l1, r1, w1, o1) in zip(muscles, prev, cur):
                mid = r9(q - step / 2)
                if over and o0 != o1:  # a wrap engages or releases while another holds the path
                    events.append({coord: mid, "kind": "over " + " ".join(o1 or ["nothing"]), "muscle": mu.getName()})
                elif w0 != w1:
                    events.append({coord: mid, "kind": "wraps" if w1 else "unwraps", "muscle": mu.getName()})
                elif abs(l1 - l0) > EVENT_JUMP_M:
                    events.append({coord: mid, "kind": "length_jump", "muscle": mu.getName()})
                elif abs(r1 - r0) > EVENT_ARM_JUMP_M:
                    events.append({coord: mid, "kind": "moment_arm_jump", "muscle": mu.getName()})
        prev = cur
    return events


def avoid(values, events, coord, margin=EVENT_MARGIN):
    """Moves sweep values that lie within `margin` of an event away from it."""
    out = []
    for v in values:
        for e in events:
            if abs(v - e[coord]) < margin:
                v = e[coord] + (margin if v >= e[coord] else -margin)
        out.append(v)
    return out


def figures(path, sweep_values, moment_arm_coord=None, diff_step=None):
    m = osim.Model(path)
    s = m.initSystem()
    cs = m.getCoordinateSet()
    coords = [cs.get(i) for i in range(cs.getSize())]
    couplers = coupler_map(m)
    muscles = [m.getMuscles().get(i) for i in range(m.getMuscles().getSize())]
    samples = []
    for vals in sweep_values:
        vals = _set(m, s, coords, couplers, {k: r9(v) for k, v in vals.items()})
        qerr = max((abs(s.getQErr().get(i)) for i in range(s.getNQErr())), default=0.0)
        if qerr > 1e-9:
            raise SystemExit(f"{path}: constraint error {qerr} at {vals}")
        sample = {"values": {c.getName(): c.getValue(s) for c in coords}, "bodies": frames(m, s), "muscles": {}}
        for mu in muscles:
            gp = mu.getGeometryPath()
            length = mu.getLength(s)
            if not math.isfinite(length):
                raise SystemExit(f"{path}: OpenSim gives a non-finite length for {mu.getName()} at {vals}")
            entry = {"length_mm": r6(1000.0 * length), "wrapped": _wrapped(gp, s)}
            if moment_arm_coord:
                r = mu.computeMomentArm(s, cs.get(moment_arm_coord))
                entry["moment_arms_mm"] = {moment_arm_coord: r6(1000.0 * r)}
            if diff_step:
                entry["over"] = _over(gp, s)
            sample["muscles"][mu.getName()] = entry
        if diff_step:  # -dL/dq by central differences of OpenSim's own lengths
            ends = []
            for sgn in (1, -1):
                _set(m, s, coords, couplers, {**vals, moment_arm_coord: vals[moment_arm_coord] + sgn * diff_step})
                ends.append([mu.getLength(s) for mu in muscles])
            for mu, up, down in zip(muscles, *ends):
                d = -(up - down) / (2 * diff_step)
                sample["muscles"][mu.getName()]["minus_dl_dq_mm"] = {moment_arm_coord: r6(1000.0 * d)}
            _set(m, s, coords, couplers, vals)
        samples.append(sample)
    coord_info = [{"name": c.getName(), "default": c.getDefaultValue(), "range": [c.getRangeMin(), c.getRangeMax()],
                   "unit": "m" if int(c.getMotionType()) == 2 else "rad", "joint": c.getJoint().getName(),
                   "locked": bool(c.getDefaultLocked())} for c in coords]
    cpl = [{"dependent": d, "independent": ind, "function": f.getConcreteClassName()}
           for d, (f, ind) in couplers.items()]
    return coord_info, cpl, samples


def write_case(out_dir, name, model, sweep, description, moment_arm_coord=None, natural_spline_axis=None,
               scan=None, events=None, diff_step=None):
    """scan: (coordinate, lo, hi) for a one-coordinate sweep: events are located and samples kept away.
    events: known events [{coordinate: value, kind}] to keep samples away from."""
    path = os.path.join(out_dir, name + ".osim")
    write_model(model, path, natural_spline_axis)
    events = list(events or [])
    for e in events:
        coord = next(k for k in e if k not in ("kind", "muscle"))
        moved = avoid([v[coord] for v in sweep], [e], coord)
        sweep = [{**v, coord: q} for v, q in zip(sweep, moved)]
    if scan:
        coord, lo, hi = scan
        events = scan_events(path, coord, lo, hi, over=bool(diff_step))
        moved = avoid([v[coord] for v in sweep], events, coord)
        sweep = [{**v, coord: q} for v, q in zip(sweep, moved)]
    coords, couplers, samples = figures(path, sweep, moment_arm_coord, diff_step)
    doc = {
        "generator": "tools/opensim_small_models.py", "opensim_version": osim.GetVersion(),
        "model": name + ".osim", "description": description,
        "units": {"length": "mm", "angle": "rad", "moment_arm": "mm per rad (r = -dL/dq)",
                  "coordinate_values": "model units: rad for rotational coordinates, m for translational"},
        "notes": ["Values set with Coordinate.setValue(state, v, False), state realized to position; coupled "
                  "coordinates set to their coupler function's value. Bodies: getTransformInGround (origin mm, "
                  "rotation row-major). 'wrapped': OpenSim's current path has more points than the active "
                  "path points."],
        "coordinates": coords, "couplers": couplers, "events": events, "samples": samples,
    }
    if diff_step:
        doc["notes"].append(f"minus_dl_dq_mm: -dL/dq by central differences of getLength, step {diff_step} "
                            "rad (computeMomentArm, under moment_arms_mm, differs from it on paths with "
                            "several wraps). over: the wrap objects the current path passes over, in order.")
        doc["difference_step"] = diff_step
    jpath = os.path.join(out_dir, name + ".json")
    with open(jpath, "w", encoding="utf-8") as f:
        f.write(compact_json(doc, width=200) + "\n")
    wrapped = [smp["muscles"][k]["wrapped"] for smp in samples for k in smp["muscles"]]
    print(f"{name}: {os.path.getsize(path) / 1e3:.1f} KB .osim, {os.path.getsize(jpath) / 1e3:.1f} KB .json, "
          f"{len(samples)} samples, wrapped in {sum(wrapped)} of {len(wrapped)}")
    return samples


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", nargs="?", default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    osim.Logger.setLevelString("warn")
    os.makedirs(args.out, exist_ok=True)
    for name, kind, quad, geom, points, wrange in WRAP_CASES:
        lo, hi = -1.2, 1.2
        sweep = [{"theta": v} for v in np.linspace(lo, hi, N_SAMPLES)]
        desc = (f"Pin joint (theta about z) ground->link; one muscle wrapping over a Wrap{kind.capitalize()} "
                f"fixed in ground, quadrant '{quad}'" + (f", path-wrap range {list(wrange)}" if wrange else "") +
                f"; theta swept over [{lo}, {hi}] in {N_SAMPLES} steps.")
        write_case(args.out, name, wrap_model(name, kind, quad, geom, points, wrange, (lo, hi)), sweep, desc,
                   moment_arm_coord="theta", scan=("theta", lo, hi))

    for name, wraps, points in MULTI_WRAP_CASES:
        lo, hi = -1.2, 1.2
        sweep = [{"theta": v} for v in np.linspace(lo, hi, MULTI_N_SAMPLES)]
        desc = ("Pin joint (theta about z) ground->link; one muscle over " +
                ", ".join(f"a Wrap{k.capitalize()} '{w}' on {b} (quadrant '{q}')" for w, k, b, q, _ in wraps) +
                f", in that PathWrapSet order; theta swept over [{lo}, {hi}] in {MULTI_N_SAMPLES} steps.")
        write_case(args.out, name, multi_wrap_model(name, wraps, points, (lo, hi)), sweep, desc,
                   moment_arm_coord="theta", scan=("theta", lo, hi), diff_step=MULTI_DIFF_STEP)

    rng = np.random.default_rng(7)
    jm = joints_model()
    names = ["free_rx", "free_ry", "free_rz", "free_tx", "free_ty", "free_tz", "pin_angle", "universal_x",
             "ball_x", "ball_y", "ball_z"]
    ranges = {"free_tx": (-0.5, 0.5), "free_ty": (0.0, 1.5), "free_tz": (-0.5, 0.5), "pin_angle": (-1.0, 1.0)}
    sweep = []
    for i in range(N_SAMPLES):
        t = i / (N_SAMPLES - 1)
        vals = {}
        for k, n in enumerate(names):
            lo, hi = ranges.get(n, (-1.2, 1.2))
            vals[n] = lo + (hi - lo) * (0.5 + 0.4 * math.sin(2 * math.pi * (t * (1 + k % 3) + rng.uniform())))
        sweep.append(vals)
    sweep[0] = {n: 0.0 for n in names}
    write_case(args.out, "joints", jm, sweep,
               "FreeJoint ground->base, PinJoint base->link1, UniversalJoint link1->link2, BallJoint link2->link3, "
               "WeldJoint link3->link4, all offset frames translated and rotated; CoordinateCouplerConstraint "
               "universal_y = SimmSpline(pin_angle); one muscle across the chain. Sample 0 is all zeros.")

    cm = custom_model()
    sweep = [{"q1": -1.0 + 2.0 * i / (N_SAMPLES - 1), "q2": 0.9 * math.sin(2.5 * i / (N_SAMPLES - 1) * math.pi)}
             for i in range(N_SAMPLES)]
    write_case(args.out, "custom_functions", cm, sweep,
               "CustomJoint ground->link: rotation1 about (1,1,0) LinearFunction(q1); rotation2 about (0,0.3,1) "
               "MultiplierFunction(0.5 x SimmSpline)(q2); rotation3 about x Constant 0.15; translation1 x "
               "PiecewiseLinearFunction(q1); translation2 y NaturalCubicSpline(q1) (read by OpenSim as "
               "SimmSpline); translation3 z LinearFunction(q2). Muscle: fixed origin, a MovingPathPoint "
               "(PiecewiseLinear/SimmSpline/Constant of q1), a ConditionalPathPoint active for q2 in [-0.2, 1], "
               "fixed insertion.", moment_arm_coord=None, natural_spline_axis="translation2",
               events=[{"q2": -0.2, "kind": "conditional_switch", "muscle": "muscle"},
                       {"q2": 1.0, "kind": "conditional_switch", "muscle": "muscle"}])

    mf = more_functions_model()
    sweep = [{"q1": -1.0 + 2.0 * i / (N_SAMPLES - 1), "q2": 0.95 * math.sin(2.2 * i / (N_SAMPLES - 1) * math.pi)}
             for i in range(N_SAMPLES)]
    samples = write_case(args.out, "more_functions", mf, sweep,
                         "CustomJoint ground->link: rotation1 about z Sine(0.8, 1.7, 0.3, 0.1)(q1); rotation2 about x "
                         "PolynomialFunction(0.3, -0.2, 0.9, 0.05)(q2); translation1 x StepFunction(-0.3, 0.5, "
                         "-0.02, 0.04)(q1); translation2 y Sine(0.03, 2, 0, -0.25)(q2). One muscle; a Ligament and a "
                         "PathActuator (path forces, not muscles: OpenSim's getMuscles() does not list them); "
                         "three markers, their locations in ground per sample under 'markers_mm'.")
    path = os.path.join(args.out, "more_functions.json")
    with open(path, encoding="utf-8") as f:
        doc = json.load(f)
    doc["markers_mm"] = markers_in_ground(os.path.join(args.out, "more_functions.osim"), sweep)
    doc["forces"] = [{"name": f.getName(), "class": f.getConcreteClassName()}
                     for f in (mf.getForceSet().get(i) for i in range(mf.getForceSet().getSize()))]
    with open(path, "w", encoding="utf-8") as f:
        f.write(compact_json(doc, width=200) + "\n")
    del samples


if __name__ == "__main__":
    main()
