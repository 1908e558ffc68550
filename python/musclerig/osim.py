"""OpenSim models (.osim, format 4.x) and motions (.mot/.sto), read by MuscleRig itself: bodies
and joints, coordinates with their couplers, and muscles as their geometry paths; kinematics for
any coordinate values; path lengths and moment arms. No Blender, no `opensim` package.

Conventions (OpenSim's, in the model's units: metres, radians):
- A joint joins its parent frame P (a body, or a PhysicalOffsetFrame on one: translation, and an
  orientation as a body-fixed X-Y-Z rotation sequence) to its child frame; the mobilizer's
  transform X_FM is made by the joint kind from its coordinates; a body's frame in ground is
  X_GP * X_FM * inverse(X_BM), X_BM being the child offset frame on the body.
- CustomJoint: the SpatialTransform's three rotations applied in order, each about its axis as
  the previous rotations left it (body-fixed), then the three translations along their axes in F;
  each axis' amount is its function of its coordinates.
- A path's length is the sum of the distances between its active points, in ground: PathPoints;
  ConditionalPathPoints only while their coordinate is within their range; MovingPathPoints at
  functions of coordinates. Moment arm r = -dL/dq (OpenSim's sign), with coupled coordinates
  following their couplers.

What the reader does not support is listed by name in `OsimModel.unsupported`, never dropped
silently; a model whose kinematics or paths need it raises OsimError naming the element.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np


class OsimError(ValueError):
    """A model or motion file MuscleRig cannot use; the message names the file, line and element."""


# ---- functions of coordinates --------------------------------------------------------------------

class Function:
    def __call__(self, x: float) -> float:
        raise NotImplementedError


@dataclass
class Constant(Function):
    value: float

    def __call__(self, x):
        return self.value


@dataclass
class Linear(Function):
    slope: float
    intercept: float

    def __call__(self, x):
        return self.slope * x + self.intercept


class PiecewiseLinear(Function):
    def __init__(self, x, y):
        self.x, self.y = np.asarray(x, float), np.asarray(y, float)

    def __call__(self, v):
        x, y = self.x, self.y
        if v <= x[0]:
            return float(y[0] + (v - x[0]) * (y[1] - y[0]) / (x[1] - x[0]))
        if v >= x[-1]:
            return float(y[-1] + (v - x[-1]) * (y[-1] - y[-2]) / (x[-1] - x[-2]))
        return float(np.interp(v, x, y))


class CubicSpline(Function):
    """A cubic spline through (x, y) with linear extension beyond its ends by the end slopes.

    kind "simm": OpenSim's SimmSpline, the Forsythe-Malcolm-Moler spline (the end cubics' third
    derivatives taken from divided differences of the first and last four points; with three
    points, zero third derivatives there); "natural": zero second derivatives at the ends."""

    def __init__(self, x, y, kind: str = "simm"):
        x, y = np.asarray(x, float), np.asarray(y, float)
        self.x, self.y, n = x, y, len(x)
        if n == 2:
            s = (y[1] - y[0]) / max(x[1] - x[0], 1e-20)
            self.b, self.c, self.d = np.full(2, s), np.zeros(2), np.zeros(2)
            return
        h = np.maximum(np.diff(x), 1e-20)
        delta = np.diff(y) / h
        # The second derivatives' halves sigma_i (s''(x_i) = 2 sigma_i... in FMM's scaling) from the
        # tridiagonal system h[i-1] s[i-1] + 2 (h[i-1] + h[i]) s[i] + h[i] s[i+1] = delta[i] - delta[i-1].
        A = np.zeros((n, n))
        r = np.zeros(n)
        for i in range(1, n - 1):
            A[i, i - 1], A[i, i], A[i, i + 1] = h[i - 1], 2 * (h[i - 1] + h[i]), h[i]
            r[i] = delta[i] - delta[i - 1]
        if kind == "natural":
            A[0, 0] = A[-1, -1] = 1.0
        else:
            A[0, 0], A[0, 1] = -h[0], h[0]
            A[-1, -2], A[-1, -1] = h[-1], -h[-1]
            if n > 3:
                # Third derivatives at the ends from third divided differences.
                d3a = (r[2] / (x[3] - x[1]) - r[1] / (x[2] - x[0]))
                d3b = (r[n - 2] / (x[n - 1] - x[n - 3]) - r[n - 3] / (x[n - 2] - x[n - 4]))
                r[0] = d3a * h[0] * h[0] / (x[3] - x[0])
                r[-1] = -d3b * h[-1] * h[-1] / (x[n - 1] - x[n - 4])
        sigma = np.linalg.solve(A, r)
        b = np.empty(n)
        b[:-1] = delta - h * (sigma[1:] + 2 * sigma[:-1])
        b[-1] = delta[-1] + h[-1] * (sigma[-2] + 2 * sigma[-1])
        self.b = b
        self.c = 3 * sigma
        self.d = np.append((sigma[1:] - sigma[:-1]) / h, (sigma[-1] - sigma[-2]) / h[-1])

    def __call__(self, v):
        x = self.x
        if v < x[0]:
            return float(self.y[0] + (v - x[0]) * self.b[0])
        if v > x[-1]:
            return float(self.y[-1] + (v - x[-1]) * self.b[-1])
        k = min(max(int(np.searchsorted(x, v, side="right")) - 1, 0), len(x) - 2)
        dx = v - x[k]
        return float(self.y[k] + dx * (self.b[k] + dx * (self.c[k] + dx * self.d[k])))


@dataclass
class Multiplier(Function):
    function: Function
    scale: float

    def __call__(self, x):
        return self.scale * self.function(x)


# ---- the model ---------------------------------------------------------------------------------------

@dataclass
class Coordinate:
    name: str
    joint: str
    default: float
    range: tuple
    motion: str          # "rotational", "translational", "coupled"
    locked: bool = False


@dataclass
class Axis:
    """One TransformAxis (or a fixed joint axis): amount = function(coordinate values)."""
    rotation: bool
    axis: np.ndarray
    coordinates: list
    function: Function | None  # None: the coordinate itself


@dataclass
class Joint:
    name: str
    kind: str
    parent_body: str
    child_body: str
    X_PF: np.ndarray     # 4x4: the parent offset frame in its body
    X_BM: np.ndarray     # 4x4: the child offset frame in its body
    axes: list           # [Axis]: rotations in order, then translations
    coordinates: list


@dataclass
class Coupler:
    name: str
    dependent: str
    independent: list
    function: Function


@dataclass
class PathPoint:
    name: str
    body: str
    location: np.ndarray | None = None            # metres in the body
    condition: tuple | None = None                # (coordinate, lo, hi): active within
    moving: tuple | None = None                   # ((coord, Function) for x, y, z)


@dataclass
class Muscle:
    name: str
    kind: str
    points: list
    max_isometric_force: float = 0.0
    optimal_fiber_length: float = 0.0
    tendon_slack_length: float = 0.0
    pennation_angle: float = 0.0
    wraps: list = field(default_factory=list)


@dataclass
class OsimModel:
    file: str
    name: str
    bodies: list                       # names, ground first, parents before children
    joints: dict                       # child body -> Joint
    coordinates: dict                  # name -> Coordinate (model order)
    couplers: list
    muscles: list
    meshes: dict                       # body -> [(file, scale [3], X_BG 4x4 of the geometry's frame)]
    unsupported: list = field(default_factory=list)

    def default_values(self) -> dict:
        return {c.name: c.default for c in self.coordinates.values()}


# ---- XML helpers ----------------------------------------------------------------------------------------

class _Element(ET.Element):
    """An element that knows its source line."""


def _parse_with_lines(path: str):
    """The XML as ElementTree elements, each with its source line (`_line`), read with expat."""
    import xml.parsers.expat as expat
    stack, root = [], []

    def start(tag, attrs):
        el = _Element(tag, attrs)
        el._line = parser.CurrentLineNumber  # type: ignore[attr-defined]
        if stack:
            stack[-1].append(el)
        else:
            root.append(el)
        stack.append(el)

    def end(tag):
        stack.pop()

    def text(data):
        if stack:
            el = stack[-1]
            if len(el):
                el[-1].tail = (el[-1].tail or "") + data
            else:
                el.text = (el.text or "") + data
    parser = expat.ParserCreate()
    parser.StartElementHandler, parser.EndElementHandler, parser.CharacterDataHandler = start, end, text
    try:
        with open(path, "rb") as f:
            parser.ParseFile(f)
    except expat.ExpatError as exc:
        raise OsimError(f"{path}:{exc.lineno}: malformed XML: {expat.ErrorString(exc.code)}") from None
    except OSError as exc:
        raise OsimError(f"{path}: {exc.strerror}") from None
    if not root:
        raise OsimError(f"{path}: empty XML")
    return root[0]


def _where(file, el) -> str:
    return f"{file}:{getattr(el, '_line', '?')}"


def _text(el, tag, default=None):
    c = el.find(tag)
    return c.text.strip() if c is not None and c.text is not None else default


def _floats(file, el, tag, count=None, default=None):
    t = _text(el, tag)
    if t is None:
        if default is not None:
            return np.asarray(default, float)
        raise OsimError(f"{_where(file, el)}: <{el.tag} name=\"{el.get('name', '')}\"> has no <{tag}>")
    try:
        v = np.array([float(s) for s in t.split()])
    except ValueError:
        raise OsimError(f"{_where(file, el)}: <{tag}> of <{el.tag} name=\"{el.get('name', '')}\"> is not numbers: "
                        f"'{t}'") from None
    if count is not None and len(v) != count:
        raise OsimError(f"{_where(file, el)}: <{tag}> of <{el.tag} name=\"{el.get('name', '')}\"> needs {count} "
                        f"numbers, has {len(v)}")
    return v


def rotation_xyz(o) -> np.ndarray:
    """A body-fixed X-Y-Z rotation sequence (OpenSim's frame orientations)."""
    return rot(np.array([1.0, 0, 0]), o[0]) @ rot(np.array([0, 1.0, 0]), o[1]) @ rot(np.array([0, 0, 1.0]), o[2])


def rot(axis, angle) -> np.ndarray:
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    x, y, z = a
    c, s = math.cos(angle), math.sin(angle)
    C = 1 - c
    return np.array([[c + x * x * C, x * y * C - z * s, x * z * C + y * s],
                     [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
                     [z * x * C - y * s, z * y * C + x * s, c + z * z * C]])


def transform(R=None, p=None) -> np.ndarray:
    X = np.eye(4)
    if R is not None:
        X[:3, :3] = R
    if p is not None:
        X[:3, 3] = p
    return X


def _inverse(X) -> np.ndarray:
    R, p = X[:3, :3], X[:3, 3]
    return transform(R.T, -R.T @ p)


FUNCTIONS = ("Constant", "LinearFunction", "SimmSpline", "NaturalCubicSpline", "PiecewiseLinearFunction",
             "MultiplierFunction")


def _function(file, el) -> Function:
    """The first function element inside `el` (or `el` itself)."""
    f = el if el.tag in FUNCTIONS else next((c for c in el if c.tag in FUNCTIONS or c.tag.endswith("Function")
                                            or c.tag.endswith("Spline") or c.tag == "Constant"), None)
    if f is None:
        raise OsimError(f"{_where(file, el)}: <{el.tag}> has no function")
    if f.tag == "Constant":
        return Constant(float(_floats(file, f, "value", 1)[0]))
    if f.tag == "LinearFunction":
        c = _floats(file, f, "coefficients", 2)
        return Linear(float(c[0]), float(c[1]))
    if f.tag in ("SimmSpline", "NaturalCubicSpline", "PiecewiseLinearFunction"):
        x, y = _floats(file, f, "x"), _floats(file, f, "y")
        if len(x) != len(y):
            raise OsimError(f"{_where(file, f)}: <{f.tag}> has {len(x)} x values but {len(y)} y values")
        if len(x) < 2:
            raise OsimError(f"{_where(file, f)}: <{f.tag}> needs at least 2 points, has {len(x)}")
        if np.any(np.diff(x) <= 0):
            raise OsimError(f"{_where(file, f)}: <{f.tag}>'s x values must increase")
        if f.tag == "PiecewiseLinearFunction":
            return PiecewiseLinear(x, y)
        return CubicSpline(x, y, "simm" if f.tag == "SimmSpline" else "natural")
    if f.tag == "MultiplierFunction":
        inner = f.find("function")
        return Multiplier(_function(file, inner if inner is not None else f), float(_floats(file, f, "scale", 1)[0]))
    raise OsimError(f"{_where(file, f)}: function <{f.tag}> is not supported (supported: {', '.join(FUNCTIONS)})")


def _socket_name(text: str | None) -> str:
    """The last component of a socket path: '/bodyset/femur_r' -> 'femur_r', '../femur_r_offset' -> ..."""
    return (text or "").strip().rstrip("/").split("/")[-1]


# ---- reading --------------------------------------------------------------------------------------

JOINT_KINDS = ("CustomJoint", "PinJoint", "UniversalJoint", "BallJoint", "WeldJoint", "FreeJoint", "SliderJoint",
               "PlanarJoint", "GimbalJoint")
PATH_POINT_KINDS = ("PathPoint", "ConditionalPathPoint", "MovingPathPoint")


def read_model(path: str) -> OsimModel:
    root = _parse_with_lines(path)
    m = root.find("Model") if root.tag == "OpenSimDocument" else (root if root.tag == "Model" else None)
    if m is None:
        raise OsimError(f"{path}: not an OpenSim model (no <Model>)")
    if root.tag == "OpenSimDocument" and int(root.get("Version", "40000")) < 40000:
        raise OsimError(f"{path}: OpenSim format {root.get('Version')} (before 4.0); open it in OpenSim 4 and save it "
                        "again")
    unsupported = []
    body_els = {b.get("name"): b for b in m.iter("Body")}
    bodies = ["ground"] + list(body_els)
    joints, coords = {}, {}
    joint_set = m.find("JointSet")
    for jel in (joint_set.find("objects") if joint_set is not None and joint_set.find("objects") is not None else []):
        if jel.tag not in JOINT_KINDS:
            unsupported.append(f"joint '{jel.get('name')}' ({jel.tag})")
            continue
        joints_entry = _joint(path, jel, body_els, coords, unsupported)
        if joints_entry is not None:
            joints[joints_entry.child_body] = joints_entry
    for b in body_els:
        if b not in joints:
            raise OsimError(f"{_where(path, body_els[b])}: body '{b}' is joined to nothing (no joint names it as child)")
    # Parents before children.
    order, placed = ["ground"], {"ground"}
    pending = list(joints.values())
    while pending:
        progress = False
        for j in list(pending):
            if j.parent_body in placed:
                order.append(j.child_body)
                placed.add(j.child_body)
                pending.remove(j)
                progress = True
        if not progress:
            raise OsimError(f"{path}: joints form a loop or name a parent that is not joined to ground: "
                            + ", ".join(f"'{j.name}'" for j in pending))
    couplers = []
    cs = m.find("ConstraintSet")
    for c in (cs.find("objects") if cs is not None and cs.find("objects") is not None else []):
        if c.tag != "CoordinateCouplerConstraint":
            unsupported.append(f"constraint '{c.get('name')}' ({c.tag})")
            continue
        if _text(c, "isEnforced", "true") == "false":
            continue
        dep = _text(c, "dependent_coordinate_name")
        ind = (_text(c, "independent_coordinate_names") or "").split()
        for n in [dep] + ind:
            if n not in coords:
                raise OsimError(f"{_where(path, c)}: constraint '{c.get('name')}' names coordinate '{n}', which no "
                                "joint has")
        fel = c.find("coupled_coordinates_function")
        if fel is None:
            raise OsimError(f"{_where(path, c)}: constraint '{c.get('name')}' has no coupled_coordinates_function")
        couplers.append(Coupler(c.get("name"), dep, ind, _function(path, fel)))
        coords[dep].motion = "coupled"
    muscles = []
    fs = m.find("ForceSet")
    for f in (fs.find("objects") if fs is not None and fs.find("objects") is not None else []):
        gp = f.find("GeometryPath")
        if gp is None:
            unsupported.append(f"force '{f.get('name')}' ({f.tag}): not a path actuator")
            continue
        muscles.append(_muscle(path, f, gp, body_els, coords, unsupported))
    meshes = {}
    for name, bel in body_els.items():
        for mesh in bel.iter("Mesh"):
            file = _text(mesh, "mesh_file")
            if file:
                scale = _floats(path, mesh, "scale_factors", 3, default=(1, 1, 1))
                meshes.setdefault(name, []).append((file, scale))
        for w in bel.iter("WrapObjectSet"):
            objs = w.find("objects")
            for o in (objs if objs is not None else []):
                unsupported.append(f"wrap object '{o.get('name')}' ({o.tag}) on body '{name}'")
    return OsimModel(path, m.get("name", os.path.basename(path)), order, joints, coords, couplers, muscles, meshes,
                     unsupported)


def _offset_frames(file, jel):
    frames = {}
    fr = jel.find("frames")
    for f in (fr if fr is not None else []):
        if f.tag != "PhysicalOffsetFrame":
            continue
        parent = _socket_name(_text(f, "socket_parent"))
        X = transform(rotation_xyz(_floats(file, f, "orientation", 3, default=(0, 0, 0))),
                      _floats(file, f, "translation", 3, default=(0, 0, 0)))
        frames[f.get("name")] = (parent, X)
    return frames


def _frame_of(file, jel, socket, frames, body_els):
    name = _socket_name(_text(jel, socket))
    if name in frames:
        body, X = frames[name]
    else:
        body, X = name, np.eye(4)
    if body != "ground" and body not in body_els:
        raise OsimError(f"{_where(file, jel)}: joint '{jel.get('name')}' names body '{body}', which the model lacks")
    return body, X


def _joint(file, jel, body_els, coords, unsupported):
    frames = _offset_frames(file, jel)
    parent, X_PF = _frame_of(file, jel, "socket_parent_frame", frames, body_els)
    child, X_BM = _frame_of(file, jel, "socket_child_frame", frames, body_els)
    names = []
    cs = jel.find("coordinates")
    for c in (cs if cs is not None else []):
        if c.tag != "Coordinate":
            continue
        rng = _floats(file, c, "range", 2, default=(-math.pi, math.pi))
        coords[c.get("name")] = Coordinate(c.get("name"), jel.get("name"), float(_text(c, "default_value", "0")),
                                           (float(rng[0]), float(rng[1])), "rotational",
                                           _text(c, "locked", "false") == "true")
        names.append(c.get("name"))
    kind = jel.tag
    X, Y, Z = np.eye(3)
    axes = []
    if kind == "CustomJoint":
        st = jel.find("SpatialTransform")
        if st is None:
            raise OsimError(f"{_where(file, jel)}: CustomJoint '{jel.get('name')}' has no SpatialTransform")
        for k, ta in enumerate(st.findall("TransformAxis")):
            cnames = (_text(ta, "coordinates") or "").split()
            for n in cnames:
                if n not in coords:
                    raise OsimError(f"{_where(file, ta)}: joint '{jel.get('name')}' axis '{ta.get('name')}' names "
                                    f"coordinate '{n}', which the joint does not have")
            axis = _floats(file, ta, "axis", 3)
            has_f = any(c.tag in FUNCTIONS or c.tag.endswith("Function") or c.tag.endswith("Spline") for c in ta)
            fn = _function(file, ta) if has_f else None
            if fn is None and len(cnames) != 1 and cnames:
                raise OsimError(f"{_where(file, ta)}: axis '{ta.get('name')}' of '{jel.get('name')}' has several "
                                "coordinates but no function")
            if fn is None and not cnames:
                fn = Constant(0.0)
            axes.append(Axis(k < 3, axis, cnames, fn))
            if k >= 3 and cnames and fn is not None and isinstance(fn, Linear) and len(cnames) == 1:
                coords[cnames[0]].motion = "translational" if k >= 3 else coords[cnames[0]].motion
            elif k >= 3 and cnames and fn is None:
                coords[cnames[0]].motion = "translational"
        # A coordinate used only by translation axes is translational.
        for n in names:
            used_rot = any(n in a.coordinates for a in axes if a.rotation)
            if not used_rot and any(n in a.coordinates for a in axes):
                coords[n].motion = "translational"
    elif kind == "PinJoint":
        axes = [Axis(True, Z, names[:1], None)]
    elif kind == "SliderJoint":
        axes = [Axis(False, X, names[:1], None)]
        coords[names[0]].motion = "translational"
    elif kind == "UniversalJoint":
        axes = [Axis(True, X, names[:1], None), Axis(True, Y, names[1:2], None)]
    elif kind in ("BallJoint", "GimbalJoint"):
        axes = [Axis(True, X, names[:1], None), Axis(True, Y, names[1:2], None), Axis(True, Z, names[2:3], None)]
    elif kind == "FreeJoint":
        axes = [Axis(True, X, names[:1], None), Axis(True, Y, names[1:2], None), Axis(True, Z, names[2:3], None),
                Axis(False, X, names[3:4], None), Axis(False, Y, names[4:5], None), Axis(False, Z, names[5:6], None)]
        for n in names[3:6]:
            coords[n].motion = "translational"
    elif kind == "PlanarJoint":
        axes = [Axis(True, Z, names[:1], None), Axis(False, X, names[1:2], None), Axis(False, Y, names[2:3], None)]
        for n in names[1:3]:
            coords[n].motion = "translational"
    elif kind == "WeldJoint":
        axes = []
    needed = {"PinJoint": 1, "SliderJoint": 1, "UniversalJoint": 2, "BallJoint": 3, "GimbalJoint": 3,
              "FreeJoint": 6, "PlanarJoint": 3}.get(kind, 0)
    if len(names) < needed:
        raise OsimError(f"{_where(file, jel)}: {kind} '{jel.get('name')}' needs {needed} coordinates, has {len(names)}")
    if kind == "BallJoint":
        unsupported_note = None  # Simbody's ball joint moves by quaternions; its coordinates are X-Y-Z angles
        del unsupported_note
    return Joint(jel.get("name"), kind, parent, child, X_PF, X_BM, axes, names)


def _muscle(file, f, gp, body_els, coords, unsupported):
    points = []
    pps = gp.find("PathPointSet")
    objs = pps.find("objects") if pps is not None else None
    for p in (objs if objs is not None else []):
        if p.tag not in PATH_POINT_KINDS:
            raise OsimError(f"{_where(file, p)}: muscle '{f.get('name')}': path point <{p.tag}> is not supported")
        body = _socket_name(_text(p, "socket_parent_frame"))
        if body != "ground" and body not in body_els:
            raise OsimError(f"{_where(file, p)}: muscle '{f.get('name')}' point '{p.get('name')}' names body '{body}', "
                            "which the model lacks")
        pt = PathPoint(p.get("name"), body)
        if p.tag == "MovingPathPoint":
            parts = []
            for ax in "xyz":
                c = _socket_name(_text(p, f"socket_{ax}_coordinate"))
                loc = p.find(f"{ax}_location")
                if loc is None:
                    raise OsimError(f"{_where(file, p)}: moving point '{p.get('name')}' has no {ax}_location")
                if c and c not in coords:
                    raise OsimError(f"{_where(file, p)}: moving point '{p.get('name')}' names coordinate '{c}', which "
                                    "no joint has")
                parts.append((c, _function(file, loc)))
            pt.moving = tuple(parts)
        else:
            pt.location = _floats(file, p, "location", 3)
        if p.tag == "ConditionalPathPoint":
            c = _socket_name(_text(p, "socket_coordinate"))
            if c not in coords:
                raise OsimError(f"{_where(file, p)}: conditional point '{p.get('name')}' names coordinate '{c}', which "
                                "no joint has")
            rng = _floats(file, p, "range", 2)
            pt.condition = (c, float(rng[0]), float(rng[1]))
        points.append(pt)
    if len(points) < 2:
        raise OsimError(f"{_where(file, f)}: muscle '{f.get('name')}' has {len(points)} path points; a path needs 2")
    wraps = []
    pws = gp.find("PathWrapSet")
    wobjs = pws.find("objects") if pws is not None else None
    for w in (wobjs if wobjs is not None else []):
        wraps.append(_text(w, "wrap_object") or w.get("name"))
        unsupported.append(f"muscle '{f.get('name')}': wrap over '{wraps[-1]}' (lengths are without it)")

    def num(tag):
        t = _text(f, tag)
        return float(t) if t is not None else 0.0
    return Muscle(f.get("name"), f.tag, points, num("max_isometric_force"), num("optimal_fiber_length"),
                  num("tendon_slack_length"), num("pennation_angle_at_optimal"), wraps)


# ---- kinematics -------------------------------------------------------------------------------------

def resolve(model: OsimModel, values: dict | None = None) -> dict:
    """Every coordinate's value: the given ones, the defaults for the rest, couplers applied.
    Raises OsimError for a name the model does not have."""
    out = model.default_values()
    for k, v in (values or {}).items():
        if k not in out:
            raise OsimError(f"{model.file}: no coordinate '{k}' (the model's: {', '.join(list(out)[:8])}, ...)")
        out[k] = float(v)
    for c in model.couplers:
        out[c.dependent] = c.function(out[c.independent[0]]) if len(c.independent) == 1 else \
            c.function(np.array([out[n] for n in c.independent]))
    return out


def _axis_amount(a: Axis, q: dict) -> float:
    if a.function is None:
        return q[a.coordinates[0]] if a.coordinates else 0.0
    if not a.coordinates:
        return a.function(0.0)
    if len(a.coordinates) == 1:
        return a.function(q[a.coordinates[0]])
    return a.function(np.array([q[c] for c in a.coordinates]))


def mobilizer(j: Joint, q: dict) -> np.ndarray:
    """X_FM of the joint at these values."""
    R = np.eye(3)
    p = np.zeros(3)
    for a in j.axes:
        v = _axis_amount(a, q)
        if a.rotation:
            R = R @ rot(a.axis, v)
        else:
            p = p + v * a.axis / np.linalg.norm(a.axis)
    return transform(R, p)


def body_frames(model: OsimModel, values: dict | None = None) -> dict:
    """body -> 4x4 transform in ground (metres) at these coordinate values (others at default)."""
    q = resolve(model, values)
    X = {"ground": np.eye(4)}
    for b in model.bodies[1:]:
        j = model.joints[b]
        X[b] = X[j.parent_body] @ j.X_PF @ mobilizer(j, q) @ _inverse(j.X_BM)
    return X


def path_points(model: OsimModel, muscle: Muscle, frames: dict, q: dict) -> np.ndarray:
    """The active points of a muscle's path in ground (metres), in order."""
    out = []
    for p in muscle.points:
        if p.condition is not None:
            c, lo, hi = p.condition
            if not (lo <= q[c] <= hi):
                continue
        if p.moving is not None:
            local = np.array([fn(q[c]) if c else fn(0.0) for c, fn in p.moving])
        else:
            local = p.location
        X = frames[p.body]
        out.append(X[:3, :3] @ local + X[:3, 3])
    return np.array(out)


def length(model: OsimModel, muscle: Muscle, values: dict | None = None, frames=None, q=None) -> float:
    """The muscle's path length (metres)."""
    q = q if q is not None else resolve(model, values)
    frames = frames if frames is not None else body_frames(model, q)
    P = path_points(model, muscle, frames, q)
    return float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())


class Paths:
    """Every muscle's path at once: the points' bodies and places gathered, so that a pose's
    lengths are one batched placement and a sum per muscle (what moment arms and motions need)."""

    def __init__(self, model: OsimModel):
        self.model = model
        self.names = [m.name for m in model.muscles]
        index = {b: i for i, b in enumerate(model.bodies)}
        self.body = []
        self.local = []
        self.muscle_points = []  # per muscle: its points' indices, in order
        self.conditions = []     # (point, coordinate, lo, hi)
        self.moving = []         # (point, ((coord, fn) x 3))
        for m in model.muscles:
            idx = []
            for p in m.points:
                k = len(self.body)
                self.body.append(index[p.body])
                self.local.append(p.location if p.location is not None else np.zeros(3))
                if p.condition is not None:
                    self.conditions.append((k,) + p.condition)
                if p.moving is not None:
                    self.moving.append((k, p.moving))
                idx.append(k)
            self.muscle_points.append(idx)
        self.body = np.array(self.body)
        self.local = np.array(self.local, dtype=np.float64)

    def points(self, frames: dict, q: dict) -> tuple[np.ndarray, np.ndarray]:
        """(every path point in ground [k, 3] metres, whether it is active [k])."""
        bodies = self.model.bodies
        R = np.stack([frames[b][:3, :3] for b in bodies])
        t = np.stack([frames[b][:3, 3] for b in bodies])
        local = self.local.copy()
        for k, parts in self.moving:
            local[k] = [fn(q[c]) if c else fn(0.0) for c, fn in parts]
        active = np.ones(len(local), dtype=bool)
        for k, c, lo, hi in self.conditions:
            active[k] = lo <= q[c] <= hi
        return np.einsum("kij,kj->ki", R[self.body], local) + t[self.body], active

    def lengths(self, values: dict | None = None) -> np.ndarray:
        """Every muscle's path length (metres) at these values."""
        q = resolve(self.model, values)
        P, active = self.points(body_frames(self.model, q), q)
        out = np.empty(len(self.names))
        for i, idx in enumerate(self.muscle_points):
            pts = P[[k for k in idx if active[k]]]
            out[i] = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
        return out

    def moment_arms(self, coordinate: str, values: dict | None = None, step: float = 1e-6) -> np.ndarray:
        """Every muscle's moment arm r = -dL/dq about the coordinate (metres per unit)."""
        base = resolve(self.model, values)
        if coordinate not in base:
            raise OsimError(f"{self.model.file}: no coordinate '{coordinate}'")
        up, down = dict(base), dict(base)
        up[coordinate] += step
        down[coordinate] -= step
        return -(self.lengths(up) - self.lengths(down)) / (2 * step)


def moment_arm(model: OsimModel, muscle: Muscle, coordinate: str, values: dict | None = None,
               step: float = 1e-6) -> float:
    """r = -dL/dq (metres per unit of the coordinate), couplers followed, by central differences."""
    base = resolve(model, values)
    if coordinate not in base:
        raise OsimError(f"{model.file}: no coordinate '{coordinate}'")
    up, down = dict(base), dict(base)
    up[coordinate] += step
    down[coordinate] -= step
    return -(length(model, muscle, up) - length(model, muscle, down)) / (2 * step)


# ---- motions ------------------------------------------------------------------------------------

@dataclass
class Motion:
    file: str
    time: np.ndarray
    columns: list
    values: np.ndarray        # [rows, columns], model units (degrees converted)
    in_degrees: bool


def read_motion(path: str, model: OsimModel | None = None) -> Motion:
    """A .mot/.sto table: time and columns; degrees (inDegrees=yes) turned to radians for the
    model's rotational coordinates (all columns but translations when no model is given)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            lines = f.read().splitlines()
    except OSError as exc:
        raise OsimError(f"{path}: {exc.strerror}") from None
    try:
        end = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader")
    except StopIteration:
        raise OsimError(f"{path}: no 'endheader' line: not an OpenSim motion file") from None
    header = {}
    for line in lines[:end]:
        if "=" in line:
            k, v = line.split("=", 1)
            header[k.strip().lower()] = v.strip().lower()
    in_degrees = header.get("indegrees", "no") == "yes"
    columns = lines[end + 1].split()
    if not columns or columns[0].lower() != "time":
        raise OsimError(f"{path}:{end + 2}: the first column must be 'time', found '{columns[0] if columns else ''}'")
    rows = []
    for k, line in enumerate(lines[end + 2:], start=end + 3):
        if not line.strip():
            continue
        try:
            row = [float(x) for x in line.split()]
        except ValueError:
            raise OsimError(f"{path}:{k}: not numbers: '{line[:60]}'") from None
        if len(row) != len(columns):
            raise OsimError(f"{path}:{k}: {len(row)} values for {len(columns)} columns")
        rows.append(row)
    data = np.array(rows, float).reshape(-1, len(columns))
    names = [c.split("/")[-2] if c.endswith("/value") else c for c in columns[1:]]  # .sto state paths
    values = data[:, 1:].copy()
    if in_degrees:
        for i, n in enumerate(names):
            c = model.coordinates.get(n) if model is not None else None
            if c is not None and c.motion == "translational":
                continue
            if c is None and model is not None:
                continue
            values[:, i] = np.radians(values[:, i])
    return Motion(path, data[:, 0], names, values, in_degrees)
