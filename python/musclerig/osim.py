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

The reader is this module; the evaluation (body frames, couplers, path lengths over the four wrap
kinds, the paths' polylines) is native (musclerig_native.OsimModel, native/src/osim/), built once
per model from native_description(). What the reader does not support is listed by name in
`OsimModel.unsupported`, never dropped silently; a model whose kinematics or paths need it raises
OsimError naming the element.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

from . import file_refs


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


@dataclass
class Sine(Function):
    """OpenSim's Sine: amplitude sin(omega x + phase) + offset."""
    amplitude: float
    omega: float
    phase: float
    offset: float

    def __call__(self, x):
        return self.amplitude * math.sin(self.omega * x + self.phase) + self.offset


class Polynomial(Function):
    """OpenSim's PolynomialFunction: its coefficients from the highest power down to the constant."""

    def __init__(self, coefficients):
        self.coefficients = np.asarray(coefficients, float)

    def __call__(self, x):
        y = 0.0
        for c in self.coefficients:  # Horner, highest power first
            y = y * x + float(c)
        return y


@dataclass
class Step(Function):
    """OpenSim's StepFunction: start_value before start, end_value after end, and between them the
    smooth step y0 + (y1 - y0) t^3 (10 - 15 t + 6 t^2), t = (x - start) / (end - start)."""
    start: float
    end: float
    start_value: float
    end_value: float

    def __call__(self, x):
        if x <= self.start:
            return self.start_value
        if x >= self.end:
            return self.end_value
        t = (x - self.start) / (self.end - self.start)
        return self.start_value + (self.end_value - self.start_value) * t * t * t * (10 + t * (6 * t - 15))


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
WRAPS_SUPPORTED = ("WrapSphere", "WrapCylinder", "WrapTorus", "WrapEllipsoid")  # all natively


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
class Marker:
    name: str
    body: str                 # the body (or 'ground') its frame is fixed to
    location: np.ndarray      # [3], m, in that body's frame
    fixed: bool = False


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
    markers: list = field(default_factory=list)       # [Marker], the model's MarkerSet

    def default_values(self) -> dict:
        return {c.name: c.default for c in self.coordinates.values()}


# ---- geometry search path ---------------------------------------------------------------------------

def find_geometry(model_dir: str, file: str, folders=()) -> str:
    """Where OpenSim finds a geometry file: as given (absolute), beside the model, in the model's
    Geometry folder, then in each of `folders` (the add-on preferences' geometry folders, or
    `musclerig osim --geometry`, in order);
    "" when it is nowhere. Only places the model may read from count (musclerig.file_refs: its
    folder, or one the user allowed, `folders` included): a mesh named elsewhere is refused
    (OutsideModelFolder) when it is found nowhere allowed."""
    folders = [os.path.abspath(f) for f in folders]
    candidates = [file] if os.path.isabs(file) else []
    candidates += [os.path.join(model_dir, file), os.path.join(model_dir, "Geometry", file),
                   os.path.join(model_dir, "Geometry", os.path.basename(file))]
    candidates += [os.path.join(f, os.path.basename(file)) for f in folders]
    refused = None
    for c in candidates:
        try:
            c = file_refs.referenced(model_dir, c, "mesh file", roots=folders)
        except file_refs.OutsideModelFolder as exc:
            refused = refused or exc
            continue
        if os.path.isfile(c):
            return c
    if refused is not None and not os.path.isfile(os.path.join(model_dir, "Geometry", os.path.basename(file))):
        raise refused
    return ""



def geometry_files(model: "OsimModel", folders=()) -> list[dict]:
    """Each mesh file the model's bodies name, where the search path (find_geometry) finds it:
    [{"body", "file", "found": path or "", "problem": why not, or ""}], in the model's order."""
    model_dir = os.path.dirname(os.path.abspath(model.file))
    out = []
    for body, items in model.meshes.items():
        for item in items:
            file = item[0]
            try:
                found, problem = find_geometry(model_dir, file, folders), ""
            except file_refs.OutsideModelFolder as exc:
                found, problem = "", str(exc)
            if not found and not problem:
                problem = ("missing: looked beside the model, in its Geometry folder" +
                           (" and in " + ", ".join(os.path.abspath(f) for f in folders) if folders else
                            " (no --geometry folder given)"))
            out.append({"body": body, "file": file, "found": found, "problem": problem})
    return out

# ---- XML helpers ----------------------------------------------------------------------------------------

class _Element(ET.Element):
    """An element that knows its source line and column (`_line`, `_column`, from 1) and where its
    text starts (`_text_at`: line, column)."""


# Limits of every XML file read here (.osim, .vtp): a file past them is refused by name and line
# before it can take the memory or the stack it asks for (docs/file-formats.md).
MAX_XML_DEPTH = 100
MAX_XML_ELEMENTS = 200_000


def parse_xml(path: str, error=None, data: bytes | None = None):
    """The XML of `path` (or `data`, named `path`) as ElementTree elements that know their source
    line and column, read with expat; `error` (OsimError by default) naming the file and line for
    malformed XML, nesting deeper than MAX_XML_DEPTH or more than MAX_XML_ELEMENTS elements."""
    import xml.parsers.expat as expat
    error = error or OsimError
    stack, root, count = [], [], [0]

    def start(tag, attrs):
        count[0] += 1
        where = f"{path}:{parser.CurrentLineNumber}:{parser.CurrentColumnNumber + 1}"
        if len(stack) >= MAX_XML_DEPTH:
            raise error(f"{where}: <{tag}>: elements nested deeper than {MAX_XML_DEPTH} levels")
        if count[0] > MAX_XML_ELEMENTS:
            raise error(f"{where}: <{tag}>: more than {MAX_XML_ELEMENTS} elements")
        el = _Element(tag, attrs)
        el._line = parser.CurrentLineNumber  # type: ignore[attr-defined]
        el._column = parser.CurrentColumnNumber + 1  # type: ignore[attr-defined]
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
                if el.text is None:
                    el._text_at = (parser.CurrentLineNumber, parser.CurrentColumnNumber + 1)  # type: ignore[attr-defined]
                el.text = (el.text or "") + data
    parser = expat.ParserCreate()
    parser.StartElementHandler, parser.EndElementHandler, parser.CharacterDataHandler = start, end, text
    try:
        if data is not None:
            parser.Parse(data, True)
        else:
            with open(path, "rb") as f:
                parser.ParseFile(f)
    except expat.ExpatError as exc:
        raise error(f"{path}:{exc.lineno}: malformed XML: {expat.ErrorString(exc.code)}") from None
    except error:
        raise
    except (LookupError, ValueError) as exc:
        # The XML declaration names an encoding Python does not know (LookupError) or one expat
        # cannot read (ValueError: multi-byte codecs such as UTF-7); expat raises these itself.
        raise error(f"{path}:{parser.CurrentLineNumber}: XML encoding not supported: {exc}") from None
    except OSError as exc:
        raise error(f"{path}: {exc.strerror}") from None
    if not root:
        raise error(f"{path}: empty XML")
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


def rigid_inverse(X) -> np.ndarray:
    """The inverse of a rigid 4x4 transform (rotation transposed, translation carried back)."""
    R, p = X[:3, :3], X[:3, 3]
    return transform(R.T, -R.T @ p)


FUNCTIONS = ("Constant", "LinearFunction", "SimmSpline", "NaturalCubicSpline", "natCubicSpline",
             "PiecewiseLinearFunction", "PiecewiseConstantFunction", "MultiplierFunction", "Sine",
             "PolynomialFunction", "StepFunction")
# OpenSim 4.6's other function classes, refused by name: a GCVSpline is smoothed by generalized
# cross-validation, a multivariate polynomial takes several coordinates, an expression is a formula
# in text; none is evaluated here.
OTHER_FUNCTIONS = ("GCVSpline", "MultivariatePolynomialFunction", "ExpressionBasedFunction",
                   "SmoothSegmentedFunction")


def _is_function_element(c) -> bool:
    """Whether a child element is a function: a known class, any tag OpenSim names like one, or an
    element named 'function' (OpenSim 4 writes `<Kind name="function">` inside a TransformAxis)."""
    return (c.tag in FUNCTIONS or c.tag in OTHER_FUNCTIONS or c.tag == "function" or c.get("name") == "function"
            or c.tag.endswith(("Function", "Spline")))


def _function(file, el) -> Function:
    """The first function element inside `el` (or `el` itself). A kind MuscleRig does not evaluate
    is refused by name with its file and line, never taken as the identity."""
    f = el if el.tag in FUNCTIONS else next((c for c in el if _is_function_element(c)), None)
    if f is None:
        raise OsimError(f"{_where(file, el)}: <{el.tag}> has no function")
    if f.tag == "function" and f.tag not in FUNCTIONS:  # OpenSim 3's <function><Kind>...</Kind></function>
        return _function(file, f)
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
        inner = next((c for c in (inner if inner is not None else f) if _is_function_element(c)), None)
        if inner is None:
            raise OsimError(f"{_where(file, f)}: <MultiplierFunction> has no function to multiply")
        return Multiplier(_function(file, inner), float(_floats(file, f, "scale", 1)[0]))
    if f.tag == "Sine":
        return Sine(*(_number(file, f, k, d) for k, d in (("amplitude", 1.0), ("omega", 1.0), ("phase", 0.0),
                                                          ("offset", 0.0))))
    if f.tag == "PolynomialFunction":
        c = _floats(file, f, "coefficients")
        if len(c) < 1:
            raise OsimError(f"{_where(file, f)}: <PolynomialFunction> has no coefficients")
        return Polynomial(c)
    if f.tag == "StepFunction":
        t0, t1 = _number(file, f, "transition_start_time", 0.99), _number(file, f, "transition_end_time", 1.01)
        if not t1 > t0:
            raise OsimError(f"{_where(file, f)}: <StepFunction>'s transition_end_time ({t1}) must come after its "
                            f"transition_start_time ({t0})")
        return Step(t0, t1, _number(file, f, "start_value", 0.0), _number(file, f, "end_value", 1.0))
    raise OsimError(f"{_where(file, f)}: function <{f.tag}> is not supported (supported: {', '.join(FUNCTIONS)}); "
                    "replace it in OpenSim by one of those (a SimmSpline through its values, for example)")


def _socket_name(text: str | None) -> str:
    """The last component of a socket path: '/bodyset/femur_r' -> 'femur_r', '../femur_r_offset' -> ..."""
    return (text or "").strip().rstrip("/").split("/")[-1]


# ---- reading --------------------------------------------------------------------------------------

JOINT_KINDS = ("CustomJoint", "PinJoint", "UniversalJoint", "BallJoint", "WeldJoint", "FreeJoint", "SliderJoint",
               "PlanarJoint", "GimbalJoint")
PATH_POINT_KINDS = ("PathPoint", "ConditionalPathPoint", "MovingPathPoint")


def read_model(path: str) -> OsimModel:
    root = parse_xml(path)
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
    if not body_els:
        raise OsimError(f"{_where(path, m)}: model '{m.get('name', '')}' has no bodies (no <Body> in its BodySet)")
    bodies = ["ground"] + list(body_els)
    joints, coords = {}, {}
    joint_set = m.find("JointSet")
    skipped = {}  # child body -> the joint of a kind MuscleRig does not read
    for jel in (joint_set.find("objects") if joint_set is not None and joint_set.find("objects") is not None else []):
        if jel.tag not in JOINT_KINDS:
            unsupported.append(f"joint '{jel.get('name')}' ({jel.tag})")
            child = _socket_name(_text(jel, "socket_child_frame"))
            for f in (jel.find("frames") if jel.find("frames") is not None else []):
                if f.get("name") == child:
                    child = _socket_name(_text(f, "socket_parent"))
            skipped[child] = jel
            continue
        joints_entry = _joint(path, jel, body_els, coords, unsupported)
        if joints_entry is not None:
            joints[joints_entry.child_body] = joints_entry
    for b in body_els:
        if b not in joints and b in skipped:
            j = skipped[b]
            raise OsimError(f"{_where(path, j)}: body '{b}' is placed by joint '{j.get('name')}', a {j.tag}, which "
                            f"MuscleRig does not read (it reads {', '.join(JOINT_KINDS)})")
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
        if not is_muscle_kind(f.tag):
            # A ligament, a path actuator, a path spring: a path that pulls, but not a muscle (no fibres,
            # no activation), so no belly is made for it.
            unsupported.append(f"{_path_force_noun(f.tag)} '{f.get('name')}' ({f.tag}): a path force, not a muscle")
            continue
        muscles.append(_muscle(path, f, gp, body_els, coords, unsupported))
    markers = []
    ms = m.find("MarkerSet")
    for mk in (ms.find("objects") if ms is not None and ms.find("objects") is not None else []):
        if mk.tag != "Marker":
            unsupported.append(f"marker set entry '{mk.get('name')}' ({mk.tag})")
            continue
        body = _socket_name(_text(mk, "socket_parent_frame") or _text(mk, "body"))
        if body != "ground" and body not in body_els:
            raise OsimError(f"{_where(path, mk)}: marker '{mk.get('name')}' is fixed to '{body}', which is not a body "
                            "of the model (markers on offset frames are not read)")
        markers.append(Marker(mk.get("name"), body, _floats(path, mk, "location", 3, default=(0, 0, 0)),
                              _text(mk, "fixed", "false") == "true"))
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
                     unsupported, wraps, markers)


def is_muscle_kind(tag: str) -> bool:
    """Whether a force class is one of OpenSim's muscles (Thelen2003Muscle, Millard2012EquilibriumMuscle,
    RigidTendonMuscle, DeGrooteFregly2016Muscle, the *_Deprecated ones, ...), not another path force."""
    return tag.endswith("Muscle") or "Muscle_" in tag


def _path_force_noun(tag: str) -> str:
    return "ligament" if "Ligament" in tag else ("path spring" if tag == "PathSpring" else "path actuator")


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
            has_f = any(_is_function_element(c) for c in ta if c.tag not in ("coordinates", "axis"))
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
    Raises OsimError for a name the model does not have, a value that is not finite (NaN, an
    infinity) and a coupler whose function makes one (as the native resolve refuses them)."""
    out = model.default_values()
    for k, v in (values or {}).items():
        if k not in out:
            raise OsimError(f"{model.file}: no coordinate '{k}' (the model's: {', '.join(list(out)[:8])}, ...)")
        if not model.coordinates[k].locked:  # a locked coordinate stays at its default, as in OpenSim
            out[k] = float(v)
            if not math.isfinite(out[k]):
                raise OsimError(f"{model.file}: coordinate '{k}' is {out[k]}, not a finite number")
    for c in coupler_order(model):
        v = out[c.independent[0]]
        out[c.dependent] = float(c.function(v))
        if not math.isfinite(out[c.dependent]):
            raise OsimError(f"{model.file}: the coupler of '{c.dependent}' makes {out[c.dependent]} from "
                            f"'{c.independent[0]}' = {v}")
    return out


def body_frames(model: OsimModel, values: dict | None = None) -> dict:
    """body -> 4x4 transform in ground (metres) at these coordinate values (others at default),
    evaluated natively."""
    q = resolve(model, values)
    X = native_model(model).body_frames(values_vector(model, q))
    return {b: X[i] for i, b in enumerate(model.bodies)}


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
    """The muscle's path length (metres), wraps included."""
    q = q if q is not None else resolve(model, values)
    return wrapped_length(model, muscle, frames, q)


# ---- paths, natively (native/src/osim/model.cpp) -----------------------------------------------

def wrapped_length(model: OsimModel, muscle: Muscle, frames: dict, q: dict) -> float:
    """A muscle's path length with its wrap objects (OpenSim's GeometryPath: each wrap takes the
    segment its surface must take (the straight line crosses it), else the one it lengthens least;
    with several wraps, OpenSim's up to 8 rounds and its 0.5 mm stopping rule; docs/opensim.md).
    `frames` is not needed (the native evaluation makes its own); kept for callers that have it."""
    return float(native_model(model).lengths(values_vector(model, q))[model.muscles.index(muscle)])


def shown_points(model: OsimModel, muscle: Muscle, q: dict) -> np.ndarray:
    """Each of the muscle's path points in ground (metres) at resolved values q: an active point
    at its place, an inactive conditional one on the previous active point (the next when none is
    before it), so a line through all of them is as long as the path without wraps."""
    return native_model(model).shown_points(model.muscles.index(muscle), values_vector(model, q))


def path_polyline(model: OsimModel, muscle: Muscle, frames: dict, q: dict, arc: int = 16) -> np.ndarray:
    """The muscle's path in ground (metres): its active points, and over each engaged wrap its
    tangent points with `arc` points between them along the surface path, placed so that the
    polyline's length is the path's length to rounding."""
    return native_model(model).polyline(model.muscles.index(muscle), values_vector(model, q), arc)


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
        """Every muscle's path length (metres) at these values (natively, wraps included)."""
        q = resolve(self.model, values)
        return native_model(self.model).lengths(values_vector(self.model, q))

    def moment_arms(self, coordinate: str, values: dict | None = None, step: float = 1e-6) -> np.ndarray:
        """Every muscle's moment arm r = -dL/dq about the coordinate (metres per unit)."""
        base = resolve(self.model, values)
        if coordinate not in base:
            raise OsimError(f"{self.model.file}: no coordinate '{coordinate}'")
        import musclerig_native
        return musclerig_native.osim_moment_arms(native_model(self.model), values_vector(self.model, base),
                                                 list(self.model.coordinates).index(coordinate), step)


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


# ---- native evaluation ----------------------------------------------------------------------------

_KINDS = {"WrapSphere": 0, "WrapCylinder": 1, "WrapTorus": 2, "WrapEllipsoid": 3}
_METHODS = {"hybrid": 0, "midpoint": 1, "axial": 2}


def coupler_order(model: OsimModel) -> list:
    """The couplers in dependency order (one's dependent may be another's independent)."""
    pending, out = list(model.couplers), []
    while pending:
        ready = [c for c in pending if not any(o.dependent in c.independent for o in pending if o is not c)]
        if not ready:
            raise OsimError(f"{model.file}: coordinate couplers form a loop: " +
                            ", ".join(f"'{c.name}'" for c in pending))
        out += ready
        pending = [c for c in pending if c not in ready]
    return out


def native_description(model: OsimModel) -> dict:
    """The plain description musclerig_native.build_osim_model builds the native model from."""
    coords = list(model.coordinates)
    ci = {n: i for i, n in enumerate(coords)}
    bi = {b: i for i, b in enumerate(model.bodies)}
    functions, seen = [], {}

    def fn(f) -> int:
        if f is None:
            return -1
        if id(f) in seen:
            return seen[id(f)]
        d = {"kind": 0, "a": 0.0, "b": 0.0, "x": None, "y": None, "cb": None, "cc": None, "cd": None, "inner": -1}
        if isinstance(f, Constant):
            d["a"] = f.value
        elif isinstance(f, Linear):
            d.update(kind=1, a=f.slope, b=f.intercept)
        elif isinstance(f, CubicSpline):
            d.update(kind=2, x=list(f.x), y=list(f.y), cb=list(f.b), cc=list(f.c), cd=list(f.d))
        elif isinstance(f, PiecewiseLinear):
            d.update(kind=3, x=list(f.x), y=list(f.y))
        elif isinstance(f, PiecewiseConstant):
            d.update(kind=4, x=list(f.x), y=list(f.y))
        elif isinstance(f, Multiplier):
            d.update(kind=5, a=f.scale, inner=fn(f.function))
        elif isinstance(f, Sine):
            d.update(kind=6, a=f.amplitude, b=f.omega, c=f.phase, d=f.offset)
        elif isinstance(f, Polynomial):
            d.update(kind=7, x=list(f.coefficients))
        elif isinstance(f, Step):
            d.update(kind=8, a=f.start, b=f.end, c=f.start_value, d=f.end_value)
        else:
            raise OsimError(f"{model.file}: a function of kind {type(f).__name__} cannot be evaluated")
        functions.append(d)
        seen[id(f)] = len(functions) - 1
        return seen[id(f)]

    joints = [{"parent": 0, "X_PF": np.eye(4), "X_MB": np.eye(4), "axes": []}]
    for b in model.bodies[1:]:
        j = model.joints[b]
        axes = []
        for a in j.axes:
            if len(a.coordinates) > 1:
                raise OsimError(f"{model.file}: joint '{j.name}' has an axis driven by several coordinates")
            coord = ci[a.coordinates[0]] if a.coordinates else -1
            axes.append((bool(a.rotation), np.asarray(a.axis, float), coord, fn(a.function)))
        joints.append({"parent": bi[j.parent_body], "X_PF": j.X_PF, "X_MB": rigid_inverse(j.X_BM), "axes": axes})
    wraps = list(model.wrap_objects.values())
    wi = {w.name: i for i, w in enumerate(wraps)}
    muscles = []
    for m in model.muscles:
        points = []
        for p in m.points:
            d = {"body": bi[p.body], "local": np.zeros(3) if p.location is None else np.asarray(p.location, float),
                 "condition": -1, "lo": 0.0, "hi": 0.0, "moving": p.moving is not None, "coordinates": [-1, -1, -1],
                 "functions": [-1, -1, -1]}
            if p.condition is not None:
                d.update(condition=ci[p.condition[0]], lo=p.condition[1], hi=p.condition[2])
            if p.moving is not None:
                d["coordinates"] = [ci[c] if c else -1 for c, _ in p.moving]
                d["functions"] = [fn(f) for _, f in p.moving]
            points.append(d)
        muscles.append({"name": m.name, "points": points,
                        "wraps": [(wi[pw.object], pw.start, pw.end, _METHODS.get((pw.method or "hybrid").lower(), 0))
                                  for pw in m.wraps]})
    return {"body_count": len(model.bodies), "joints": joints, "functions": functions,
            "couplers": [(ci[c.dependent], ci[c.independent[0]], fn(c.function)) for c in coupler_order(model)],
            "defaults": [c.default for c in model.coordinates.values()], "muscles": muscles,
            "wraps": [{"kind": _KINDS.get(w.kind, 0), "body": bi[w.body], "X": w.X, "axis": w.axis, "sign": w.sign,
                       "active": w.active and w.kind in _KINDS, "radius": w.radius, "length": w.length,
                       "inner": w.inner_radius, "outer": w.outer_radius,
                       "dims": np.asarray(w.dimensions if len(w.dimensions) == 3 else (0, 0, 0), float)}
                      for w in wraps]}


def native_model(model: OsimModel):
    """The model's native twin (built once per model, kept on it)."""
    nm = getattr(model, "_native", None)
    if nm is None:
        import musclerig_native
        try:
            nm = musclerig_native.build_osim_model(native_description(model))
        except musclerig_native.MuscleRigError as exc:
            raise OsimError(f"{model.file}: {exc}") from None
        model._native = nm
    return nm


def values_vector(model: OsimModel, q: dict) -> np.ndarray:
    return np.array([q[n] for n in model.coordinates], dtype=np.float64)


# ---- motions ------------------------------------------------------------------------------------

@dataclass
class Motion:
    file: str
    time: np.ndarray
    columns: list
    values: np.ndarray        # [rows, columns], model units (degrees converted)
    in_degrees: bool
    lines: list = field(default_factory=list)  # each row's line in the file (from 1)
    title: str = ""           # the header's first line when it is not a key=value (OpenSim's table name)


def _first_non_finite(line: str) -> tuple[int, str]:
    """The column (from 1) and the text of the first value of a line that is not a finite number."""
    import re
    for m in re.finditer(r"\S+", line):
        if not math.isfinite(float(m.group())):
            return m.start() + 1, m.group()
    return 1, line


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
    title = lines[0].strip() if end > 0 and "=" not in lines[0] else ""
    columns = lines[end + 1].split() if end + 1 < len(lines) else []
    if not columns or columns[0].lower() != "time":
        raise OsimError(f"{path}:{end + 2}: the first column must be 'time', found '{columns[0] if columns else ''}'")
    rows, row_lines = [], []
    for k, line in enumerate(lines[end + 2:], start=end + 3):
        if not line.strip():
            continue
        try:
            row = [float(x) for x in line.split()]
        except ValueError:
            raise OsimError(f"{path}:{k}: not numbers: '{line[:60]}'") from None
        if len(row) != len(columns):
            raise OsimError(f"{path}:{k}: {len(row)} values for {len(columns)} columns")
        if not all(map(math.isfinite, row)):
            at, word = _first_non_finite(line)
            raise OsimError(f"{path}:{k}:{at}: '{word}' is not a finite number")
        if rows and not row[0] > rows[-1][0]:
            raise OsimError(f"{path}:{k}:1: time {row[0]:g} does not come after the row before it ({rows[-1][0]:g}); "
                            "a motion's times must increase (sort the rows, or remove the repeated ones)")
        rows.append(row)
        row_lines.append(k)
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
    return Motion(path, data[:, 0], names, values, in_degrees, row_lines, title)


def sample_motion(motion: Motion, times) -> np.ndarray:
    """The motion's values at `times` (s): [len(times), columns], each column interpolated linearly
    between the rows around each time, held at the first and last rows outside them."""
    t = np.asarray(times, dtype=np.float64)
    out = np.empty((len(t), len(motion.columns)), dtype=np.float64)
    for c in range(len(motion.columns)):
        out[:, c] = np.interp(t, motion.time, motion.values[:, c])
    return out


# What a muscle's column may hold: the states a states file names (/forceset/MUSCLE/STATE), and its
# force (N), from an analysis's table of forces.
MUSCLE_STATES = ("activation", "fiber_length", "force")
# Names of outputs read as a muscle's force (a TableReporter's MUSCLE|OUTPUT columns).
FORCE_OUTPUTS = ("tendon_force", "actuation", "fiber_force")


def bare_column_state(motion: "Motion") -> str:
    """What a column named by a muscle alone holds, from the table's title or file name: its force
    (a ForceReporter's forces, a MuscleAnalysis' TendonForce, an Actuation_force file), its fibre
    length (a MuscleAnalysis' FiberLength, metres), else its activation (a static optimization's
    activations)."""
    name = (motion.title + " " + os.path.basename(motion.file)).lower().replace("_", "")
    if "fiberlength" in name or "fibrelength" in name:
        return "fiber_length"
    if "force" in name:
        return "force"
    return "activation"


@dataclass
class MotionColumns:
    """What each column of a motion or states file is, for a model."""
    coordinates: dict         # coordinate -> column
    muscle_states: dict       # (muscle, state) -> column; state in MUSCLE_STATES
    speeds: list              # coordinate speeds (/jointset/J/Q/speed): not keyed, the pose needs none
    unknown: list             # names the model has no use for


def motion_columns(motion: Motion, model: OsimModel) -> MotionColumns:
    """Sorts a motion's columns: coordinates (a .mot, or /value in a states .sto), muscle states
    (/forceset/M/activation or fiber_length; M.activation as OpenSim 3 wrote them; M|tendon_force,
    actuation or fiber_force as a force; a bare muscle name is what bare_column_state says the table
    holds: a force, a fibre length or an activation) and speeds. An activation outside 0-1 is
    refused by file:line and column (a force file not named as one is not read as activations); a
    negative fibre length too."""
    muscles = {m.name for m in model.muscles}
    out = MotionColumns({}, {}, [], [])
    bare = bare_column_state(motion)
    for c, name in enumerate(motion.columns):
        parts = [p for p in name.replace(".", "/").replace("|", "/").split("/") if p]
        if name in model.coordinates:
            out.coordinates.setdefault(name, c)
        elif len(parts) >= 2 and parts[-1] in MUSCLE_STATES and parts[-2] in muscles:
            out.muscle_states.setdefault((parts[-2], parts[-1]), c)
        elif len(parts) >= 2 and parts[-1] in FORCE_OUTPUTS and parts[-2] in muscles:
            out.muscle_states.setdefault((parts[-2], "force"), c)
        elif name in muscles:
            out.muscle_states.setdefault((name, bare), c)
        elif len(parts) >= 2 and parts[-1] == "speed" and parts[-2] in model.coordinates:
            out.speeds.append(name)
        else:
            out.unknown.append(name)
    for (muscle, state), c in out.muscle_states.items():
        if state == "activation":
            bad = np.nonzero((motion.values[:, c] < 0.0) | (motion.values[:, c] > 1.0))[0]
            why = ("is outside 0-1 (a file of forces or other values under bare muscle names is read as activations "
                   "unless its title or name says Force or FiberLength)")
        elif state == "fiber_length":
            bad = np.nonzero(motion.values[:, c] <= 0.0)[0]
            why = "is not a length (a fibre length is positive, in metres)"
        else:
            continue
        if len(bad):
            r = int(bad[0])
            line = motion.lines[r] if r < len(motion.lines) else "?"
            raise OsimError(f"{motion.file}:{line}: column {c + 2} ('{motion.columns[c]}'): muscle '{muscle}'s "
                            f"{state.replace('_', ' ')} {motion.values[r, c]:g} {why}")
    return out


@dataclass
class MarkerTrajectories:
    """An experimental marker file (.trc): per marker its places over time (metres), NaN where the
    file leaves it blank (the marker was not seen)."""
    file: str
    time: np.ndarray            # [frames], s
    names: list                 # marker names
    points: np.ndarray          # [frames, markers, 3], metres, in the lab frame (OpenSim's ground)
    rate: float                 # DataRate, Hz


_TRC_UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}


def read_trc(path: str) -> MarkerTrajectories:
    """A .trc marker file (PathFileType 4, X/Y/Z): its header's DataRate, NumFrames, NumMarkers and
    Units (mm, cm or m), the marker names, and one row per frame (Frame#, Time, then X Y Z per
    marker; an empty triple is a marker not seen). Every count is checked against the file, every
    number is finite, times increase; errors name file:line."""
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            lines = f.read().splitlines()
    except OSError as exc:
        raise OsimError(f"{path}: {exc.strerror}") from None
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise OsimError(f"{path}:1: not a .trc marker file (the first line must start with 'PathFileType')")
    keys, vals = lines[1].split("\t"), lines[2].split("\t")
    header = {k.strip(): v.strip() for k, v in zip(keys, vals)}
    try:
        rate = float(header["DataRate"])
        n_frames, n_markers = int(header["NumFrames"]), int(header["NumMarkers"])
    except (KeyError, ValueError):
        raise OsimError(f"{path}:3: the header needs DataRate, NumFrames and NumMarkers as numbers") from None
    units = header.get("Units", "m").lower()
    if units not in _TRC_UNITS:
        raise OsimError(f"{path}:3: Units '{header.get('Units')}' (MuscleRig reads mm, cm or m)")
    if not (math.isfinite(rate) and rate > 0) or n_markers < 0 or n_frames < 0:
        raise OsimError(f"{path}:3: DataRate must be positive and the counts not negative")
    names = [n.strip() for n in lines[3].split("\t")[2:] if n.strip()]
    if len(names) != n_markers:
        raise OsimError(f"{path}:4: {len(names)} marker names for NumMarkers {n_markers}")
    rows = [(k, line) for k, line in enumerate(lines[5:], start=6) if line.strip()]
    if len(rows) > n_frames:
        raise OsimError(f"{path}:{rows[n_frames][0]}: more rows than NumFrames ({n_frames})")
    if len(rows) < n_frames:
        raise OsimError(f"{path}:3: NumFrames is {n_frames} but the file has {len(rows)} rows: it was cut short "
                        "(copy it again), or its header is wrong (set NumFrames to the rows it has)")
    scale = _TRC_UNITS[units]
    time_s = np.empty(len(rows))
    points = np.full((len(rows), n_markers, 3), np.nan)
    for i, (k, line) in enumerate(rows):
        cells = line.split("\t")
        if len(cells) < 2:
            raise OsimError(f"{path}:{k}: a row needs Frame# and Time")
        if len(cells) > 2 + 3 * n_markers:
            raise OsimError(f"{path}:{k}: {len(cells)} values for {n_markers} markers")
        try:
            time_s[i] = float(cells[1])
            for m in range(n_markers):
                xyz = cells[2 + 3 * m: 5 + 3 * m]
                if len(xyz) == 3 and all(c.strip() for c in xyz):
                    points[i, m] = [float(c) * scale for c in xyz]
                elif any(c.strip() for c in xyz):
                    raise OsimError(f"{path}:{k}: marker '{names[m]}' has {sum(bool(c.strip()) for c in xyz)} of "
                                    "its 3 coordinates (give all three or none)")
        except OsimError:
            raise
        except ValueError:
            raise OsimError(f"{path}:{k}: not numbers: '{line[:60]}'") from None
        if not math.isfinite(time_s[i]) or np.isinf(points[i]).any():
            raise OsimError(f"{path}:{k}: a value that is not a finite number")
        if i and not time_s[i] > time_s[i - 1]:
            raise OsimError(f"{path}:{k}: time {time_s[i]:g} does not come after the row before it "
                            f"({time_s[i - 1]:g})")
    return MarkerTrajectories(path, time_s, names, points, rate)
