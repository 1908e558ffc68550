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

from .osim_ellipsoid import ellipsoid_wrap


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


class PiecewiseConstant(Function):
    """y[k] for x[k] <= v < x[k+1]; y[0] below the first knot, the last y from the last knot on."""

    def __init__(self, x, y):
        self.x, self.y = np.asarray(x, float), np.asarray(y, float)

    def __call__(self, v):
        k = int(np.searchsorted(self.x, v, side="right")) - 1
        return float(self.y[min(max(k, 0), len(self.y) - 1)])


# A ConditionalPathPoint is active within its range widened by this much (as OpenSim).
CONDITION_TOLERANCE = 1e-5

# ---- the model ---------------------------------------------------------------------------------------

@dataclass
class Coordinate:
    name: str
    joint: str
    default: float
    range: tuple
    motion: str          # "rotational" or "translational"
    locked: bool = False
    coupled: bool = False  # a coupler drives it (OpenSim's motion type says "coupled")

    @property
    def motion_type(self) -> str:
        """OpenSim's motion type: rotational, translational or coupled."""
        return "coupled" if self.coupled else self.motion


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
class WrapObject:
    """A wrap surface on a body (or ground): its pose in the body, quadrant and dimensions."""
    name: str
    kind: str                # WrapSphere, WrapCylinder, WrapEllipsoid, WrapTorus
    body: str
    X: np.ndarray            # 4x4: the wrap frame in its body
    axis: int = 0            # quadrant: 0/1/2 for x/y/z with sign +-1, or sign 0 for all
    sign: int = 0
    active: bool = True
    radius: float = 0.0
    length: float = 0.0
    dimensions: tuple = ()
    inner_radius: float = 0.0
    outer_radius: float = 0.0


@dataclass
class PathWrap:
    object: str
    start: int = -1          # 1-based path point indices; -1: the path's ends
    end: int = -1
    method: str = "hybrid"


WRAP_KINDS = ("WrapSphere", "WrapCylinder", "WrapEllipsoid", "WrapTorus")
WRAPS_SUPPORTED = ("WrapSphere", "WrapCylinder", "WrapTorus", "WrapEllipsoid")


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
    meshes: dict                       # body -> [(file, scale [3])]
    unsupported: list = field(default_factory=list)
    wrap_objects: dict = field(default_factory=dict)  # name -> WrapObject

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


def _number(file, el, tag, default: float | None = None) -> float:
    """One number of an element's child, or the default when absent; OsimError naming the line when
    it is not a finite number."""
    t = _text(el, tag)
    if t is None:
        if default is None:
            raise OsimError(f"{_where(file, el)}: <{el.tag} name=\"{el.get('name', '')}\"> has no <{tag}>")
        return default
    try:
        v = float(t)
    except ValueError:
        raise OsimError(f"{_where(file, el)}: <{tag}> of <{el.tag} name=\"{el.get('name', '')}\"> is not a number: "
                        f"'{t}'") from None
    if not math.isfinite(v):
        raise OsimError(f"{_where(file, el)}: <{tag}> of <{el.tag} name=\"{el.get('name', '')}\"> is {t}")
    return v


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


FUNCTIONS = ("Constant", "LinearFunction", "SimmSpline", "NaturalCubicSpline", "natCubicSpline",
             "PiecewiseLinearFunction", "PiecewiseConstantFunction", "MultiplierFunction")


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
    if f.tag in ("SimmSpline", "NaturalCubicSpline", "natCubicSpline", "PiecewiseLinearFunction",
                 "PiecewiseConstantFunction"):
        x, y = _floats(file, f, "x"), _floats(file, f, "y")
        if len(x) != len(y):
            raise OsimError(f"{_where(file, f)}: <{f.tag}> has {len(x)} x values but {len(y)} y values")
        if len(x) < 2:
            raise OsimError(f"{_where(file, f)}: <{f.tag}> needs at least 2 points, has {len(x)}")
        if np.any(np.diff(x) <= 0):
            raise OsimError(f"{_where(file, f)}: <{f.tag}>'s x values must increase")
        if f.tag == "PiecewiseLinearFunction":
            return PiecewiseLinear(x, y)
        if f.tag == "PiecewiseConstantFunction":
            return PiecewiseConstant(x, y)
        # OpenSim 4 reads a NaturalCubicSpline element as a SimmSpline (the old class name maps to
        # it), so both evaluate the same here.
        return CubicSpline(x, y, "simm")
    if f.tag == "MultiplierFunction":
        inner = f.find("function")
        inner = next((c for c in (inner if inner is not None else f) if c.tag in FUNCTIONS), None)
        if inner is None:
            raise OsimError(f"{_where(file, f)}: <MultiplierFunction> has no function to multiply")
        return Multiplier(_function(file, inner), float(_floats(file, f, "scale", 1)[0]))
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
    try:
        version = int(root.get("Version", "40000"))
    except ValueError:
        raise OsimError(f"{path}: OpenSimDocument Version '{root.get('Version')}' is not a number") from None
    if root.tag == "OpenSimDocument" and version < 40000:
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
        if len(ind) != 1:
            raise OsimError(f"{_where(path, c)}: constraint '{c.get('name')}' has {len(ind)} independent coordinates; "
                            "MuscleRig reads couplers of one")
        couplers.append(Coupler(c.get("name"), dep, ind, _function(path, fel)))
        coords[dep].coupled = True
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

    wraps = {}
    owners = [("ground", m.find("Ground"))] + list(body_els.items())
    for name, bel in owners:
        if bel is None:
            continue
        for w in bel.findall("WrapObjectSet"):
            objs = w.find("objects")
            for o in (objs if objs is not None else []):
                wraps[o.get("name")] = _wrap_object(path, o, name)
                if o.tag not in WRAPS_SUPPORTED:
                    unsupported.append(f"wrap object '{o.get('name')}' ({o.tag}) on '{name}': paths over it are "
                                       "computed without it")
    for mu in muscles:
        for pw in mu.wraps:
            if pw.object not in wraps:
                raise OsimError(f"{path}: muscle '{mu.name}' wraps over '{pw.object}', which no body has")
    for pw_muscle in muscles:
        pw_muscle.wraps = [pw for pw in pw_muscle.wraps if wraps[pw.object].kind in WRAPS_SUPPORTED]
    return OsimModel(path, m.get("name", os.path.basename(path)), order, joints, coords, couplers, muscles, meshes,
                     unsupported, wraps)


def _wrap_object(file, o, body) -> WrapObject:
    if o.tag not in WRAP_KINDS:
        return WrapObject(o.get("name"), o.tag, body, np.eye(4))
    X = transform(rotation_xyz(_floats(file, o, "xyz_body_rotation", 3, default=(0, 0, 0))),
                  _floats(file, o, "translation", 3, default=(0, 0, 0)))
    q = (_text(o, "quadrant", "all") or "all").lower()
    if q in ("all", "unassigned"):
        axis, sign = 0, 0
    elif q.lstrip("+-") in ("x", "y", "z"):
        axis, sign = "xyz".index(q.lstrip("+-")), -1 if q.startswith("-") else 1
    else:
        raise OsimError(f"{_where(file, o)}: wrap object '{o.get('name')}' has quadrant '{q}' (all, x, -x, y, -y, z, -z)")

    def num(tag, default=0.0):
        return _number(file, o, tag, default)
    w = WrapObject(o.get("name"), o.tag, body, X, axis, sign, _text(o, "active", "true") != "false",
                   num("radius"), num("length", 1.0), tuple(_floats(file, o, "dimensions", 3, default=(0, 0, 0))),
                   num("inner_radius"), num("outer_radius"))
    if o.tag in ("WrapSphere", "WrapCylinder") and w.radius <= 0:
        raise OsimError(f"{_where(file, o)}: {o.tag} '{w.name}' needs a positive radius")
    if o.tag == "WrapTorus" and not 0 < w.inner_radius < w.outer_radius:
        raise OsimError(f"{_where(file, o)}: WrapTorus '{w.name}' needs 0 < inner_radius < outer_radius")
    return w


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
        rng = _floats(file, c, "range", 2, default=(-10.0, 10.0))  # OpenSim's default when omitted
        coords[c.get("name")] = Coordinate(c.get("name"), jel.get("name"), _number(file, c, "default_value", 0.0),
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
        rng = _floats(file, w, "range", 2, default=(-1, -1))
        wraps.append(PathWrap(_text(w, "wrap_object") or w.get("name"), int(rng[0]), int(rng[1]),
                              _text(w, "method", "hybrid")))

    def num(tag):
        return _number(file, f, tag, 0.0)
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
    # Couplers in dependency order (one's dependent may be another's independent).
    pending, done = list(model.couplers), set()
    while pending:
        ready = [c for c in pending if not any(o.dependent in c.independent for o in pending if o is not c)]
        if not ready:
            raise OsimError(f"{model.file}: coordinate couplers form a loop: " +
                            ", ".join(f"'{c.name}'" for c in pending))
        for c in ready:
            out[c.dependent] = c.function(out[c.independent[0]])
            pending.remove(c)
            done.add(c.dependent)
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
            if not (lo - CONDITION_TOLERANCE <= q[c] <= hi + CONDITION_TOLERANCE):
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
    if muscle.wraps:
        return wrapped_length(model, muscle, frames, q)
    P = path_points(model, muscle, frames, q)
    return float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())


# ---- wrapping (OpenSim's WrapSphere, WrapCylinder and WrapTorus, in the wrap object's frame;
# WrapEllipsoid in osim_ellipsoid.py) ------------------------------------------------------------

NO_WRAP, INSIDE, WRAPPED, MANDATORY = 0, 1, 2, 3
_EPS = np.finfo(float).eps


def _unit(v):
    n = float(np.linalg.norm(v))
    return (v / n if n >= _EPS else np.zeros(3)), n


def _sgn(x: float) -> int:
    return 1 if x >= 0 else -1  # SIMM's DSIGN: zero counts as positive


def _closest_on_line(pt, line_pt, line_dir):
    """OpenSim's closest point on a line and its parameter in units of |line_dir|."""
    v1, mag = _unit(pt - line_pt)
    v2, mag2 = _unit(line_dir)
    t = float(v1 @ v2) * mag
    return line_pt + t * v2, (t / mag2 if mag2 > 0 else 0.0)


def _intersect_lines(p1, p2, p3, p4):
    """The closest points of two lines and their parameters along p1->p2 and p3->p4 (0..1 on the segments)."""
    v1, m1 = _unit(p2 - p1)
    v2, m2 = _unit(p4 - p3)
    c = np.cross(v1, v2)
    den = float(c @ c)
    if abs(den) < 1e-12:
        return None
    t = float(np.linalg.det(np.array([p3 - p1, v1, c]))) / den
    s_ = float(np.linalg.det(np.array([p3 - p1, v2, c]))) / den
    return p1 + s_ * v1, s_ / m1, p3 + t * v2, t / m2


def _sphere_wrap(p1, p2, w: WrapObject, method: str = "hybrid"):
    R = w.radius
    if np.linalg.norm(p1) < R or np.linalg.norm(p2) < R:
        return INSIDE, None, None, 0.0
    ri, mp = p1 - p2, -p2
    a, b, c = float(ri @ ri), float(-2.0 * mp @ ri), float(mp @ mp - R * R)
    disc = b * b - 4 * a * c
    if disc < 0:
        return NO_WRAP, None, None, 0.0
    l1, l2 = (-b + math.sqrt(disc)) / (2 * a), (-b - math.sqrt(disc)) / (2 * a)
    if not (0 < l1 < 1) or not (0 < l2 < 1) or l1 < l2:
        return NO_WRAP, None, None, 0.0
    code = WRAPPED
    p1p2, _ = _unit(p1 - p2)
    hp2 = np.cross(p1p2, _unit(p2)[0])
    if np.linalg.norm(hp2) < 1e-5:  # the line through the centre: any plane through it
        hp2 = np.cross(p1p2, np.eye(3)[int(np.argmin(np.abs(p1p2)))])
    n, _ = _unit(hp2)

    def tangents(p):
        y, _ = _unit(-p)
        z = np.cross(n, y)
        ang = math.asin(R / np.linalg.norm(p))
        d = np.linalg.norm(p) * math.cos(ang)
        return p + d * (math.cos(ang) * y + math.sin(ang) * z), p + d * (math.cos(ang) * y - math.sin(ang) * z)
    r1a, r1b = tangents(p1)
    r2a, r2b = tangents(p2)
    u1a, u1b, u2a, u2b = (_unit(v)[0] for v in (r1a, r1b, r2a, r2b))
    j1, j2, j3, j4 = u1a @ u2a, u1a @ u2b, u1b @ u2a, u1b @ u2b
    if j1 > j2 and j1 > j3 and j1 > j4:
        r1, r2, o1, o2 = r1a, r2a, r1b, r2b
    elif j2 > j3 and j2 > j4:
        r1, r2, o1, o2 = r1a, r2b, r1b, r2a
    elif j3 > j4:
        r1, r2, o1, o2 = r1b, r2a, r1a, r2b
    else:
        r1, r2, o1, o2 = r1b, r2b, r1a, r2a
    far = False
    if w.sign != 0:
        ax, sg = w.axis, w.sign
        if _sgn(p1[ax]) == sg or _sgn(p2[ax]) == sg:
            mm, tt = _closest_on_line(np.zeros(3), p1, p1p2)
            tt = -tt
            if float(mm @ mm) < R * R and 0.0 < tt < 1.0:
                code = MANDATORY
            elif _sgn(p1[ax]) != _sgn(p2[ax]) and _sgn(mm[ax]) != sg:
                code = WRAPPED
            else:
                return NO_WRAP, None, None, 0.0
        if _sgn(p1[ax]) != sg or _sgn(p2[ax]) != sg:
            axis_v = np.zeros(3)
            axis_v[ax] = sg
            toward, _ = _unit(-p1 - p2)
            r1, o1 = (r1a, r1b) if u1a @ toward > u1b @ toward else (r1b, r1a)
            r2, o2 = (r2a, r2b) if u2a @ toward > u2b @ toward else (r2b, r2a)
            if _unit((r1 - p1) + (r2 - p2))[0] @ axis_v < 0.0:
                r1, r2 = o1, o2
            if float(((r1 + r2) @ ((r1 - p1) + (r2 - p2)))) < 0.0:
                far = True
    angle = math.acos(float(np.clip(_unit(r1)[0] @ _unit(r2)[0], -1.0, 1.0)))
    if far:
        angle = -(2 * math.pi - angle)  # as OpenSim (and SIMM before it) takes a far-side wrap
    return code, r1, r2, R * angle


def _cylinder_wrap(p1, p2, w: WrapObject, method: str = "hybrid"):
    R, L = w.radius, w.length
    dn = np.array([0.0, 0.0, 1.0])
    for p in (p1, p2):
        if p[0] * p[0] + p[1] * p[1] < R * R:
            return INSIDE, None, None, 0.0
    hit = _intersect_lines(p1, p2, np.array([0, 0, -0.5 * L]), np.array([0, 0, 0.5 * L]))
    constrained = w.sign != 0
    code = WRAPPED
    if hit is None:
        return NO_WRAP, None, None, 0.0
    near12, t12, near00, _ = hit
    crosses = float((near12 - near00) @ (near12 - near00)) < R * R and 0.0 < t12 < 1.0
    if not constrained:
        if not crosses:
            return NO_WRAP, None, None, 0.0
        code = MANDATORY
    p11, p22 = np.array([0, 0, p1[2]]), np.array([0, 0, p2[2]])

    def tangents(p, pa):
        vv, dist_p = _unit(p - pa)
        sin_t = R / dist_p
        d = R * sin_t
        pp = pa + d * vv
        d2 = math.sqrt(max(R * R - d * d, 0.0))
        uu = np.cross(dn, vv)
        return pp + d2 * uu, pp - d2 * uu, dist_p
    r1a, r1b, d1 = tangents(p1, p11)
    r2a, r2b, d2 = tangents(p2, p22)
    long_wrap = far = False
    if constrained:
        ax, sg = w.axis, w.sign
        if _sgn(p1[ax]) == sg or _sgn(p2[ax]) == sg:
            if crosses:
                code = MANDATORY
            elif _sgn(p1[ax]) != _sgn(p2[ax]) and _sgn(near12[ax]) != sg:
                code = WRAPPED
            else:
                return NO_WRAP, None, None, 0.0
        m1a, m1b, m2a, m2b = r1a - p11, r1b - p11, r2a - p22, r2b - p22
        alpha = math.acos(float(np.clip(m1a @ m2b / (np.linalg.norm(m1a) * np.linalg.norm(m2b)), -1, 1)))
        beta = math.acos(float(np.clip(m1b @ m2a / (np.linalg.norm(m1b) * np.linalg.norm(m2a)), -1, 1)))
        on = lambda v: _sgn(v[ax]) == sg  # noqa: E731
        if on(r1a) and on(r1b):
            if on(r2a):
                r1, r2, far = r1b, r2a, not alpha > beta
            else:
                r1, r2, far = r1a, r2b, alpha > beta
        elif on(r1a):
            r1, r2, far = r1a, r2b, alpha > beta
        elif on(r1b):
            r1, r2, far = r1b, r2a, not alpha > beta
        elif on(r2a):
            r1, r2, far = r1b, r2a, not alpha > beta
        elif on(r2b):
            r1, r2, far = r1a, r2b, alpha > beta
        else:
            r1, r2, far = (r1a, r2b, True) if alpha > beta else (r1b, r2a, True)
        if float(((r1 - p11) + (r2 - p22)) @ ((r1 - p1) + (r2 - p2))) < 0.0:
            long_wrap = True
    else:
        u1a, u1b, u2a, u2b = (_unit(v)[0] for v in (r1a - p11, r1b - p11, r2a - p22, r2b - p22))
        j1, j2, j3, j4 = u1a @ u2a, u1a @ u2b, u1b @ u2a, u1b @ u2b
        if j1 > j2 and j1 > j3 and j1 > j4:
            r1, r2 = r1a, r2a
        elif j2 > j3 and j2 > j4:
            r1, r2 = r1a, r2b
        elif j3 > j4:
            r1, r2 = r1b, r2a
        else:
            r1, r2 = r1b, r2b
    # The apex of the wrap on the cylinder, between the two ends' axis points.
    t = d1 / (d1 + d2)
    mpt = p1 + t * (p2 - p1)
    axispt, _ = _closest_on_line(mpt, np.zeros(3), dn)
    normal, _ = _unit(np.cross(_unit(p1 - axispt)[0], _unit(p2 - axispt)[0]))
    v1, _ = _unit(np.cross(dn, normal))
    v2, _ = _unit(np.cross(normal, dn))
    apex1, apex2 = axispt + R * v1, axispt + R * v2
    nearer1 = float((mpt - apex1) @ (mpt - apex1)) < float((mpt - apex2) @ (mpt - apex2))
    apex = (apex2 if nearer1 else apex1) if far else (apex1 if nearer1 else apex2)
    # Slide the tangent points along the cylinder to the plane of p1, p2 and the apex.
    plane, _ = _unit(np.cross(_unit(p1 - apex)[0], _unit(p2 - apex)[0]))
    d = -float(p1 @ plane)

    def slide(r, own_axis, other_axis):
        a, b = r - 10.0 * dn, r + 10.0 * dn
        vec = b - a
        dp = float(vec @ plane)
        if abs(dp) < 1e-5:
            return r
        tt = (-d - float(plane @ a)) / dp
        if tt < -1e-5 or tt > 1 + 1e-5:
            return r
        rp = a + tt * vec
        ra, _ = _closest_on_line(rp, own_axis, other_axis)
        if float((ra - other_axis) @ (ra - other_axis)) < float((own_axis - other_axis) @ (own_axis - other_axis)):
            return rp
        return r
    r1 = slide(r1, p11, p22)
    r2 = slide(r2, p22, p11)
    half = 0.5 * L
    if (r1[2] < -half or r1[2] > half) and (r2[2] < -half or r2[2] > half):
        return NO_WRAP, None, None, 0.0
    # The spiral from r1 to r2 round the cylinder (a helix: Pythagoras on the unrolled surface).
    a1, a2 = np.array([0, 0, r1[2]]), np.array([0, 0, r2[2]])
    uu, vv = (r1 - a1) / R, (r2 - a2) / R
    theta = math.acos(float(np.clip(uu @ vv / (np.linalg.norm(uu) * np.linalg.norm(vv)), -1, 1)))
    if long_wrap:
        theta = 2 * math.pi - theta
    return code, r1, r2, math.hypot(R * theta, abs(r2[2] - r1[2]))


def _circle_closest(R: float, a, b):
    """The point on the line from a (toward b) nearest the circle of radius R round z in z = 0,
    reached downhill from a (as OpenSim's solver, started there, reaches it)."""
    d, mag = _unit(b - a)

    def f(u):
        x = a + u * d
        return float(x @ x) + R * R - 2 * R * math.hypot(x[0], x[1])
    step = 1e-3 * max(mag, 1e-6)
    if f(step) > f(0.0):
        step = -step
    lo, mid = 0.0, step
    while f(2 * mid - lo) < f(mid) and abs(mid) < 1e3:
        lo, mid = mid, 2 * mid - lo
    hi = 2 * mid - lo
    lo, hi = min(lo, hi), max(lo, hi)
    g = (math.sqrt(5) - 1) / 2
    for _ in range(200):  # golden section to machine precision
        x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
        if f(x1) < f(x2):
            hi = x2
        else:
            lo = x1
        if hi - lo < 1e-13:
            break
    u = 0.5 * (lo + hi)
    return a + u * d, math.sqrt(max(f(u), 0.0))


def _torus_wrap(p1, p2, w: WrapObject, method: str = "hybrid"):
    """OpenSim's WrapTorus: a cylinder of the tube's radius, tangent to the ring at the ring's point
    nearest the line, wrapping on the side facing the torus' centre."""
    R = w.outer_radius
    a1, d1 = _circle_closest(R, p1, p2)
    a2, d2 = _circle_closest(R, p2, p1)
    if w.sign != 0:
        ok1, ok2 = _sgn(a1[w.axis]) == w.sign, _sgn(a2[w.axis]) == w.sign
        if not ok1 and not ok2:
            return NO_WRAP, None, None, 0.0
        use_first = (d1 < d2) if (ok1 and ok2) else ok1
    else:
        use_first = d1 < d2
    near = a1 if use_first else a2
    c = np.array([near[0], near[1], 0.0]) * R / math.hypot(near[0], near[1])
    x_axis, _ = _unit(-c)
    y_axis = np.array([0.0, 0.0, -1.0])
    Rm = np.array([x_axis, y_axis, np.cross(x_axis, y_axis)])  # rows: the cylinder's axes in the torus frame
    cyl = WrapObject(w.name, "WrapCylinder", w.body, np.eye(4), axis=0, sign=1, radius=w.inner_radius,
                     length=10000.0)
    code, r1, r2, wl = _cylinder_wrap(Rm @ (p1 - c), Rm @ (p2 - c), cyl)
    if code not in (WRAPPED, MANDATORY):
        return NO_WRAP, None, None, 0.0
    _LAST_TORUS_FRAME[:] = [c, Rm, cyl, r1, r2, wl]
    return WRAPPED, Rm.T @ r1 + c, Rm.T @ r2 + c, wl


_LAST_TORUS_FRAME: list = []  # the last torus wrap's cylinder: centre, axes, the cylinder, r1, r2 (its frame)


def _helix(r1, r2, R: float, wl: float, n: int) -> list:
    """n points along the helix from r1 to r2 round a cylinder on z (the way whose length is wl)."""
    a1, a2 = np.array([0.0, 0.0, r1[2]]), np.array([0.0, 0.0, r2[2]])
    uu, vv = (r1 - a1) / R, (r2 - a2) / R
    theta = math.acos(float(np.clip(uu @ vv / (np.linalg.norm(uu) * np.linalg.norm(vv)), -1, 1)))
    axial = r2[2] - r1[2]
    if abs(math.hypot(R * (2 * math.pi - theta), axial) - wl) < abs(math.hypot(R * theta, axial) - wl):
        theta, sense = 2 * math.pi - theta, -1.0
    else:
        sense = 1.0
    ax, _ = _unit(np.cross(uu, vv))
    if not np.any(ax):
        ax = np.array([0.0, 0.0, 1.0])
    out = []
    for k in range(1, n + 1):
        t = k / (n + 1)
        out.append(a1 + R * (rot(ax, sense * t * theta) @ uu) + t * (a2 - a1))
    return out


def _arc(w: WrapObject, r1, r2, wl: float, n: int) -> list:
    """n points between the tangent points along the wrap's surface path (the wrap frame)."""
    if w.kind == "WrapSphere":
        n1, n2 = _unit(r1)[0], _unit(r2)[0]
        ax, _ = _unit(np.cross(n1, n2))
        angle = math.acos(float(np.clip(n1 @ n2, -1, 1)))
        if wl < 0:  # far side: the long way round
            angle = -(2 * math.pi - angle)
        return [w.radius * (rot(ax, angle * k / (n + 1)) @ n1) for k in range(1, n + 1)] if np.any(ax) else \
            [r1 + (r2 - r1) * k / (n + 1) for k in range(1, n + 1)]
    if w.kind == "WrapCylinder":
        return _helix(r1, r2, w.radius, wl, n)
    if w.kind == "WrapTorus":
        c, Rm, cyl, c1, c2, cwl = _LAST_TORUS_FRAME
        return [Rm.T @ p + c for p in _helix(c1, c2, cyl.radius, cwl, n)]
    from . import osim_ellipsoid
    poly = osim_ellipsoid.LAST_SURFACE_PATH
    if len(poly) < 2:
        return [r1 + (r2 - r1) * k / (n + 1) for k in range(1, n + 1)]
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    acc = np.concatenate([[0.0], np.cumsum(seg)])
    out = []
    for k in range(1, n + 1):
        s_ = acc[-1] * k / (n + 1)
        i = min(int(np.searchsorted(acc, s_, side="right")) - 1, len(seg) - 1)
        f = (s_ - acc[i]) / seg[i] if seg[i] > 0 else 0.0
        out.append(poly[i] + f * (poly[i + 1] - poly[i]))
    return out


def _fit_length(a, b, inner: list, length: float) -> list:
    """The inner points pushed away from the chord a-b (or pulled toward it) so that the polyline
    a, inner..., b is `length` long: a sampled arc then carries the surface path's exact length."""
    if not inner or length <= 0:
        return inner
    d, m = _unit(b - a)
    feet = [a + ((p - a) @ d) * d for p in inner]

    def total(s_):
        pts = [a] + [f + s_ * (p - f) for p, f in zip(inner, feet)] + [b]
        return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    lo, hi = 0.0, 1.0
    if total(0.0) > length:
        return inner  # shorter than the chord: nothing to fit (a degenerate wrap)
    while total(hi) < length and hi < 1e3:
        hi *= 2
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if total(mid) < length else (lo, mid)
    s_ = 0.5 * (lo + hi)
    return [f + s_ * (p - f) for p, f in zip(inner, feet)]


_WRAPPERS = {"WrapSphere": _sphere_wrap, "WrapCylinder": _cylinder_wrap, "WrapTorus": _torus_wrap,
             "WrapEllipsoid": ellipsoid_wrap}


def wrapped_length(model: OsimModel, muscle: Muscle, frames: dict, q: dict) -> float:
    """A muscle's path length with its wrap objects (OpenSim's GeometryPath: each wrap takes the
    segment its surface must take (the straight line crosses it), else the one it lengthens least;
    with several wraps, up to 8 passes until the length settles within 0.5 mm)."""
    return _wrapped(model, muscle, frames, q)[0]


def path_polyline(model: OsimModel, muscle: Muscle, frames: dict, q: dict, arc: int = 16) -> np.ndarray:
    """The muscle's path in ground (metres): its active points, and over each wrap its tangent
    points with `arc` points between them along the surface path, placed so that the polyline's
    length is the path's length (wrapped_length) to rounding."""
    return _wrapped(model, muscle, frames, q, arc)[1]


def _wrapped(model, muscle, frames, q, arc: int = 0):
    pts = []  # [position in ground, index in the path point set (-1 for wrap points), wrap name, wrap length]
    for i, p in enumerate(muscle.points):
        if p.condition is not None:
            c, lo, hi = p.condition
            if not (lo - CONDITION_TOLERANCE <= q[c] <= hi + CONDITION_TOLERANCE):
                continue
        local = np.array([fn(q[c]) if c else fn(0.0) for c, fn in p.moving]) if p.moving is not None else p.location
        X = frames[p.body]
        pts.append([X[:3, :3] @ local + X[:3, 3], i, None, 0.0])
    active = {e[1] for e in pts}
    n_points = len(muscle.points)

    def total(path):
        out = 0.0
        for a, b in zip(path, path[1:]):
            if a[2] is not None and a[2] == b[2]:
                out += b[3]
            else:
                out += float(np.linalg.norm(a[0] - b[0]))
        return out
    passes = 1 if len(muscle.wraps) < 2 else 8
    last = math.inf
    for _ in range(passes):
        for pw in muscle.wraps:
            w = model.wrap_objects[pw.object]
            pts = [e for e in pts if e[2] != w.name]
            if not w.active:
                continue
            lo = 0 if pw.start < 1 else pw.start - 1
            hi = n_points - 1 if pw.end < 1 else pw.end - 1
            first = next((i for i in range(lo, hi + 1) if i in active), None)
            last_pt = next((i for i in range(hi, lo - 1, -1) if i in active), None)
            if first is None or last_pt is None:
                continue
            start = next(k for k, e in enumerate(pts) if e[1] == first)
            end = next(k for k, e in enumerate(pts) if e[1] == last_pt)
            Xw = frames[w.body] @ w.X
            Rw, tw = Xw[:3, :3], Xw[:3, 3]
            best, best_change = None, math.inf
            for k in range(start, end):
                a, b = pts[k], pts[k + 1]
                if a[2] is not None and a[2] == b[2]:
                    continue
                code, r1, r2, wl = _WRAPPERS[w.kind](Rw.T @ (a[0] - tw), Rw.T @ (b[0] - tw), w, pw.method)
                if code in (MANDATORY, WRAPPED) and arc:
                    inner = [Rw @ p + tw for p in _arc(w, r1, r2, wl, arc)]
                else:
                    inner = []
                if code == MANDATORY:
                    best = (k, r1, r2, wl, inner)
                    break
                if code == WRAPPED:
                    g1, g2 = Rw @ r1 + tw, Rw @ r2 + tw
                    change = float(np.linalg.norm(a[0] - g1) + wl + np.linalg.norm(g2 - b[0]) -
                                   np.linalg.norm(a[0] - b[0]))
                    if change < best_change:
                        best, best_change = (k, r1, r2, wl, inner), change
            if best is not None:
                k, r1, r2, wl, inner = best
                pts[k + 1:k + 1] = [[Rw @ r1 + tw, -1, w.name, 0.0], [Rw @ r2 + tw, -1, w.name, wl, inner]]
        length = total(pts)
        if abs(length - last) < 0.0005:
            break
        last = length
    if not arc:
        return total(pts), None
    poly = []
    for e_prev, e in zip([None] + pts[:-1], pts):
        if e_prev is not None and e[2] is not None and e_prev[2] == e[2] and len(e) > 4:
            poly += _fit_length(e_prev[0], e[0], e[4], e[3])
        poly.append(e[0])
    return total(pts), np.array(poly)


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
            active[k] = lo - CONDITION_TOLERANCE <= q[c] <= hi + CONDITION_TOLERANCE
        return np.einsum("kij,kj->ki", R[self.body], local) + t[self.body], active

    def lengths(self, values: dict | None = None) -> np.ndarray:
        """Every muscle's path length (metres) at these values."""
        q = resolve(self.model, values)
        frames = body_frames(self.model, q)
        P, active = self.points(frames, q)
        out = np.empty(len(self.names))
        for i, idx in enumerate(self.muscle_points):
            m = self.model.muscles[i]
            if m.wraps:
                out[i] = wrapped_length(self.model, m, frames, q)
                continue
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
    model's rotational coordinates (with no model given: every column but those named like
    translations, *_tx, *_ty, *_tz)."""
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
    columns = lines[end + 1].split() if end + 1 < len(lines) else []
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
            if model is None:
                if n.endswith(("_tx", "_ty", "_tz")):
                    continue
            elif c is None or c.motion == "translational":
                continue
            values[:, i] = np.radians(values[:, i])
    return Motion(path, data[:, 0], names, values, in_degrees)
