"""What a `.M` model file says (thesis Figures 5.8-5.10, sections 5.3.2 and 5.4), as plain data,
and the instances that write it back. No Blender: the add-on's import/export and `musclerig skin`
both use it.

Instances read:

- `skeleton` (the BODY instance: the five normalization parameters and the template);
- `bone` (a mesh on a DOF node's frame, in skin groups);
- `model` of type `muscle` (one or more action lines, each `origin`/`insertion joint DOF position
  x y z [keyblob n]`, `tendon_origin`, `tendon_insertion`, `mms` index or -1, `rotation` in
  degrees; control points `control joint DOF position x y z`);
- `mms` (the shape file and its parameters: one key per row of the muscle parameter table,
  lengths in mm, enums as words);
- `model` of type `metaball` or `ellipsoid` (a volume primitive, see PrimitiveSpec);
- `skin` (the skin's settings: one key per row of the skin settings table, see SkinSpec).

Positions are mm in the named DOF node's frame. Skin groups are the native group names
(`musclerig_native.skin_group_names()`) or the model file's spellings (r_arm_upper, left_ankle,
...); they are kept as the canonical names. Angles are degrees in the file, radians here.

A volume primitive (MuscleRig's syntax for the thesis's "quadric" model, 5.3.2):

    inst model 400 { name "r_biceps_fat" , type metaball , parent joint r_shoulder_twisting ,
      group r_arm_upper , origin 0 -150 20 , axes 45 48 160 , rotation 1 0 0 0 , stiffness 2 ,
      reference joint r_elbow_flexion , angles 0 0 150 ,
      at_min axes 45 48 160 , at_max origin 0 -150 35 axes 55 60 140 , } ;

`origin` is the centre, `axes` the semi-axes of the surface it shows alone, `rotation` a
quaternion w x y z (the ellipsoid's axes are its rotation's columns), all in the parent DOF node's
frame. A primitive with a `reference` DOF is deformable: `angles` gives the DOF's minimum,
default and maximum angles (degrees) and `at_min`/`at_max` its shape at the minimum and maximum
(any of `origin`, `axes`, `rotation`; those not given are the default shape's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace


class ModelFileError(ValueError):
    """A .M file that parses but does not make a model; the message names file and line."""


@dataclass
class Attach:
    dof: str
    position: tuple  # mm in the DOF node's frame


@dataclass
class LineSpec:
    origin: Attach
    insertion: Attach
    controls: list = field(default_factory=list)
    tendon_origin: float = 0.0
    tendon_insertion: float = 0.0
    mms: int = -1
    rotation: float = 0.0  # radians


@dataclass
class MuscleSpec:
    id: int
    name: str
    groups: list
    lines: list


@dataclass
class BoneSpec:
    id: int
    name: str
    dof: str
    file: str
    groups: list


@dataclass
class MmsSpec:
    id: int
    file: str
    params: dict


@dataclass
class ShapeSpec:
    """An ellipsoid in a DOF node's frame: centre (mm), semi-axes (mm), rotation (w, x, y, z)."""
    centre: tuple = (0.0, 0.0, 0.0)
    axes: tuple = (1.0, 1.0, 1.0)
    rotation: tuple = (1.0, 0.0, 0.0, 0.0)


@dataclass
class PrimitiveSpec:
    """A volume primitive (thesis 5.2.1): an ellipsoid (unblendable) or a metaball (blendable), on a
    DOF node's frame, in skin groups (canonical names; empty: its joint's group). `shape` is its
    shape at the reference DOF's default angle, the only one when it has no reference; a deformable
    primitive also has its shapes at the minimum and maximum angles (radians)."""
    id: int
    name: str
    kind: str                 # "metaball" or "ellipsoid"
    dof: str                  # the parent DOF node
    groups: list
    shape: ShapeSpec
    stiffness: float = 2.0    # a metaball element's stiffness (Blender's), above the skin's threshold
    reference: str = ""       # the reference DOF ("": not deformable)
    angle_min: float = 0.0
    angle_default: float = 0.0
    angle_max: float = 0.0
    at_min: ShapeSpec | None = None
    at_max: ShapeSpec | None = None

    @property
    def deformable(self) -> bool:
        return bool(self.reference)


@dataclass
class SkinSpec:
    """An `inst skin` instance: skin setting name (the table's `name`) -> value, in the table's
    units (lengths mm); settings the file does not give are left out (they take the defaults)."""
    id: int = 1
    settings: dict = field(default_factory=dict)


@dataclass
class ModelSpec:
    skeleton: dict | None = None
    bones: list = field(default_factory=list)
    muscles: list = field(default_factory=list)
    mms: dict = field(default_factory=dict)
    primitives: list = field(default_factory=list)
    skin: SkinSpec | None = None
    ignored: list = field(default_factory=list)  # "type id" of instances this reader does not use
    warnings: list = field(default_factory=list)  # problems that do not stop an import


SKELETON_KEYS = {"high": "total_height", "spine_ratio": "spine_ratio", "high_lateral_scale": "high_lateral_scale",
                 "low_lateral_scale": "low_lateral_scale", "frontal_ratio": "frontal_ratio"}

PRIMITIVE_KINDS = ("metaball", "ellipsoid")

_cache: dict = {}


def _native():
    import musclerig_native
    return musclerig_native


def mms_keys() -> dict:
    """The keys of an `inst mms` instance: the muscle parameter table's .M keys -> its rows (the
    thesis's names for Figure 4.19's parameters, the parameter names for MuscleRig's)."""
    if "mms" not in _cache:
        _cache["mms"] = {r["model_key"]: r for r in _native().muscle_parameters()}
    return _cache["mms"]


def skin_keys() -> dict:
    """The keys of an `inst skin` instance: the skin settings table's .M keys -> its rows."""
    if "skin" not in _cache:
        _cache["skin"] = {r["model_key"]: r for r in _native().skin_parameters()}
    return _cache["skin"]


def canonical_group(name: str) -> str | None:
    """The canonical skin group a name (canonical or the model file's spelling) stands for, or None."""
    N = _native()
    g = N.skin_group_index(name)
    return N.skin_group_names()[g] if g >= 0 else None


# ---- reading --------------------------------------------------------------------------------------

def _where(model, item) -> str:
    return f"{model.file}:{item.line}"


def _texts(f):
    return [v.text for v in f.values]


def _text(model, f) -> str:
    if not f.values:
        raise ModelFileError(f"{_where(model, f)}: '{f.key}' needs a value")
    return f.values[0].text


def _number(model, f, i=0) -> float:
    try:
        v = f.values[i]
    except IndexError:
        raise ModelFileError(f"{_where(model, f)}: '{f.key}' needs a value") from None
    if v.kind.name != "NUMBER":
        raise ModelFileError(f"{_where(model, f)}: '{f.key}' needs a number, found '{v.text}'")
    return v.number


def _numbers(model, f, values, count: int, what: str) -> tuple:
    """`count` numbers from `values` (ModelValues of field f), exactly."""
    if len(values) != count or any(v.kind.name != "NUMBER" for v in values):
        found = " ".join(v.text for v in values) or "nothing"
        raise ModelFileError(f"{_where(model, f)}: '{what}' needs {count} numbers, found '{found}'")
    out = tuple(float(v.number) for v in values)
    if not all(math.isfinite(x) for x in out):
        raise ModelFileError(f"{_where(model, f)}: '{what}' has a value that is not finite")
    return out


def _groups(model, f) -> list:
    """A `group` field's groups as canonical names; an unknown one is refused, naming the line."""
    out = []
    for text in _texts(f):
        g = canonical_group(text)
        if g is None:
            raise ModelFileError(f"{_where(model, f)}: unknown skin group '{text}' (groups: "
                                 f"{', '.join(_native().skin_group_names())}, or the model file's spellings "
                                 f"such as r_arm_upper, l_leg_lower, left_ankle)")
        if g not in out:
            out.append(g)
    return out


def _attach(model, f) -> Attach:
    t = _texts(f)
    if len(t) < 6 or t[0] != "joint" or t[2] != "position":
        raise ModelFileError(f"{_where(model, f)}: '{f.key}' must read 'joint DOF position x y z'")
    pos = tuple(_number(model, f, k) for k in (3, 4, 5))
    return Attach(t[1], pos)


def _joint_dof(model, f) -> str:
    t = _texts(f)
    if len(t) != 2 or t[0] != "joint":
        raise ModelFileError(f"{_where(model, f)}: '{f.key}' must read 'joint DOF'")
    return t[1]


def _quaternion(model, f, values, what) -> tuple:
    q = _numbers(model, f, values, 4, what)
    n = math.sqrt(sum(c * c for c in q))
    if n < 1e-12:
        raise ModelFileError(f"{_where(model, f)}: '{what}' is a zero quaternion (w x y z; 1 0 0 0 is no turn)")
    return tuple(c / n for c in q)


_SHAPE_PARTS = {"origin": 3, "axes": 3, "rotation": 4}


def _positive_axes(model, f, axes, what):
    if any(a <= 0 for a in axes):
        raise ModelFileError(f"{_where(model, f)}: '{what}' semi-axes must be positive (mm), found "
                             f"{' '.join(f'{a:g}' for a in axes)}")


def _state(model, f, default: ShapeSpec) -> ShapeSpec:
    """`at_min`/`at_max`: labelled parts (origin x y z, axes a b c, rotation w x y z), each at most
    once; those not given are the default shape's."""
    vals = list(f.values)
    parts = {}
    i = 0
    if not vals:
        raise ModelFileError(f"{_where(model, f)}: '{f.key}' needs one or more of 'origin x y z', 'axes a b c', "
                             f"'rotation w x y z'")
    while i < len(vals):
        label = vals[i].text
        if vals[i].kind.name != "WORD" or label not in _SHAPE_PARTS:
            raise ModelFileError(f"{_where(model, f)}: '{f.key}': expected origin, axes or rotation, found "
                                 f"'{label}'")
        if label in parts:
            raise ModelFileError(f"{_where(model, f)}: '{f.key}' gives '{label}' twice")
        j = i + 1
        while j < len(vals) and vals[j].kind.name == "NUMBER":
            j += 1
        what = f"{f.key} {label}"
        parts[label] = (_quaternion(model, f, vals[i + 1:j], what) if label == "rotation"
                        else _numbers(model, f, vals[i + 1:j], _SHAPE_PARTS[label], what))
        if label == "axes":
            _positive_axes(model, f, parts[label], what)
        i = j
    return ShapeSpec(parts.get("origin", default.centre), parts.get("axes", default.axes),
                     parts.get("rotation", default.rotation))


def _primitive(model, inst, kind: str, check_dof) -> PrimitiveSpec:
    d = {}
    for f in inst.fields:
        if f.key in d:
            raise ModelFileError(f"{_where(model, f)}: primitive {inst.id} gives '{f.key}' twice")
        d[f.key] = f
    known = {"name", "type", "parent", "group", "origin", "axes", "rotation", "stiffness", "reference", "angles",
             "at_min", "at_max"}
    for key, f in d.items():
        if key not in known:
            raise ModelFileError(f"{_where(model, f)}: a {kind} primitive has no '{key}' (keys: "
                                 f"{', '.join(sorted(known))})")
    for key in ("parent", "origin", "axes"):
        if key not in d:
            raise ModelFileError(f"{model.file}:{inst.line}: {kind} primitive {inst.id} has no '{key}'")
    name = _text(model, d["name"]) if "name" in d else f"primitive_{inst.id}"
    dof = _joint_dof(model, d["parent"])
    check_dof(d["parent"], dof)
    centre = _numbers(model, d["origin"], d["origin"].values, 3, "origin")
    axes = _numbers(model, d["axes"], d["axes"].values, 3, "axes")
    _positive_axes(model, d["axes"], axes, "axes")
    rotation = _quaternion(model, d["rotation"], d["rotation"].values, "rotation") if "rotation" in d \
        else (1.0, 0.0, 0.0, 0.0)
    shape = ShapeSpec(centre, axes, rotation)
    p = PrimitiveSpec(inst.id, name, kind, dof, _groups(model, d["group"]) if "group" in d else [], shape)
    if "stiffness" in d:
        (p.stiffness,) = _numbers(model, d["stiffness"], d["stiffness"].values, 1, "stiffness")
        if p.stiffness <= 0:
            raise ModelFileError(f"{_where(model, d['stiffness'])}: 'stiffness' must be positive, found "
                                 f"{p.stiffness:g}")
    if "reference" in d:
        p.reference = _joint_dof(model, d["reference"])
        check_dof(d["reference"], p.reference)
        if "angles" not in d:
            raise ModelFileError(f"{_where(model, d['reference'])}: primitive '{name}' has a reference DOF but no "
                                 f"'angles min default max' (degrees)")
        lo, mid, hi = _numbers(model, d["angles"], d["angles"].values, 3, "angles")
        if not lo <= mid <= hi or lo == hi:
            raise ModelFileError(f"{_where(model, d['angles'])}: 'angles' must read min default max with "
                                 f"min <= default <= max and min < max, found {lo:g} {mid:g} {hi:g}")
        p.angle_min, p.angle_default, p.angle_max = (math.radians(a) for a in (lo, mid, hi))
        p.at_min = _state(model, d["at_min"], shape) if "at_min" in d else replace(shape)
        p.at_max = _state(model, d["at_max"], shape) if "at_max" in d else replace(shape)
    else:
        for key in ("angles", "at_min", "at_max"):
            if key in d:
                raise ModelFileError(f"{_where(model, d[key])}: '{key}' needs a 'reference joint DOF' (the DOF "
                                     f"whose angle deforms primitive '{name}')")
    return p


def _skin(model, inst) -> SkinSpec:
    keys = skin_keys()
    out = SkinSpec(inst.id)
    for f in inst.fields:
        row = keys.get(f.key)
        if row is None:
            raise ModelFileError(f"{_where(model, f)}: unknown skin setting '{f.key}' (settings: "
                                 f"{', '.join(keys)})")
        if row["name"] in out.settings:
            raise ModelFileError(f"{_where(model, f)}: skin setting '{f.key}' is given twice")
        (value,) = _numbers(model, f, f.values, 1, f.key)
        unit = " mm" if row["unit"] == "mm" else ""
        if row["kind"] == "int":
            if value != math.floor(value):
                raise ModelFileError(f"{_where(model, f)}: '{f.key}' must be a whole number, found {value:g}")
        if not row["min"] <= value <= row["max"]:
            raise ModelFileError(f"{_where(model, f)}: '{f.key}' = {value:g} is out of range "
                                 f"({row['min']:g} to {row['max']:g}{unit})")
        out.settings[row["name"]] = int(value) if row["kind"] == "int" else value
    return out


def interpret(model, known_dofs=None) -> ModelSpec:
    """Turns a parsed ModelFile into a ModelSpec; DOF names are checked against `known_dofs`
    (None: not checked, e.g. to find the skeleton instance's template first)."""
    spec = ModelSpec()
    known = set(known_dofs or ())
    keys = mms_keys()

    def check_dof(item, dof):
        if known_dofs is not None and dof not in known:
            raise ModelFileError(f"{_where(model, item)}: unknown DOF '{dof}' (a joint names a BODY DOF node, "
                                 f"e.g. r_elbow_flexion)")

    for inst in model.instances:
        if inst.type == "skeleton":
            values = {}
            for f in inst.fields:
                if f.key in SKELETON_KEYS:
                    values[SKELETON_KEYS[f.key]] = _number(model, f)
                elif f.key == "template":
                    values["template"] = _texts(f)[0] if f.values else ""
                elif f.key == "gender":
                    values["gender"] = _texts(f)[0] if f.values else ""
            spec.skeleton = values
        elif inst.type == "bone":
            d = {f.key: f for f in inst.fields}
            for key in ("name", "parent", "file"):
                if key not in d:
                    raise ModelFileError(f"{model.file}:{inst.line}: bone {inst.id} has no '{key}'")
            dof = _joint_dof(model, d["parent"])
            check_dof(d["parent"], dof)
            spec.bones.append(BoneSpec(inst.id, _text(model, d["name"]), dof, _text(model, d["file"]),
                                       _groups(model, d["group"]) if "group" in d else []))
        elif inst.type == "model":
            fields = inst.fields
            kind = next((_texts(f)[0] for f in fields if f.key == "type" and f.values), "")
            if kind in PRIMITIVE_KINDS:
                spec.primitives.append(_primitive(model, inst, kind, check_dof))
                continue
            if kind != "muscle":
                spec.ignored.append(f"model {inst.id} ({kind or 'no type'})")
                continue
            name = next((_texts(f)[0] for f in fields if f.key == "name" and f.values), f"muscle_{inst.id}")
            group_field = next((f for f in fields if f.key == "group"), None)
            groups = _groups(model, group_field) if group_field is not None else []
            lines, current = [], None
            for f in fields:
                if f.key == "origin":
                    current = {"origin": _attach(model, f), "controls": [], "at": f}
                    check_dof(f, current["origin"].dof)
                    lines.append(current)
                elif f.key in ("control", "insertion", "tendon_origin", "tendon_insertion", "mms", "rotation"):
                    if current is None:
                        raise ModelFileError(f"{_where(model, f)}: '{f.key}' before any 'origin' of muscle '{name}'")
                    if f.key == "control":
                        a = _attach(model, f)
                        check_dof(f, a.dof)
                        current["controls"].append(a)
                    elif f.key == "insertion":
                        current["insertion"] = _attach(model, f)
                        check_dof(f, current["insertion"].dof)
                    elif f.key == "mms":
                        current["mms"] = int(_number(model, f))
                    elif f.key == "rotation":
                        current["rotation"] = math.radians(_number(model, f))
                    else:
                        current[f.key] = _number(model, f)
            specs = []
            for line in lines:
                if "insertion" not in line:
                    raise ModelFileError(f"{_where(model, line['at'])}: an action line of '{name}' has no insertion")
                specs.append(LineSpec(line["origin"], line["insertion"], line["controls"],
                                      line.get("tendon_origin", 0.0), line.get("tendon_insertion", 0.0),
                                      line.get("mms", -1), line.get("rotation", 0.0)))
            if not specs:
                raise ModelFileError(f"{model.file}:{inst.line}: muscle '{name}' has no action line")
            spec.muscles.append(MuscleSpec(inst.id, name, groups, specs))
        elif inst.type == "mms":
            params, file = {}, ""
            for f in inst.fields:
                if f.key == "file":
                    file = _texts(f)[0] if f.values else ""
                elif f.key in keys:
                    row = keys[f.key]
                    if row["kind"] == "enum":
                        word = _text(model, f).lower()
                        if word not in row["choices"]:
                            raise ModelFileError(f"{_where(model, f)}: '{f.key}' must be {row['range']}, found '{word}'")
                        params[row["name"]] = row["choices"].index(word)
                    else:
                        params[row["name"]] = _number(model, f)
            spec.mms[inst.id] = MmsSpec(inst.id, file, params)
        elif inst.type == "skin":
            if spec.skin is not None:
                raise ModelFileError(f"{model.file}:{inst.line}: a second 'inst skin' (skin {spec.skin.id} came "
                                     f"first); a model has one skin")
            spec.skin = _skin(model, inst)
        else:
            spec.ignored.append(f"{inst.type} {inst.id}")
    for m in spec.muscles:
        for k, line in enumerate(m.lines):
            if line.mms >= 0 and line.mms not in spec.mms:
                spec.warnings.append(f"{model.file}: muscle '{m.name}', action line {k + 1} uses mms {line.mms}, "
                                     "which is not defined: imported without a shape")
                line.mms = -1
    return spec


# ---- writing --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Quoted:
    """A value written as a quoted string (names, files)."""
    text: str


def value(x):
    """A native ModelValue: numbers as NUMBER, Quoted as STRING, other text as a bare WORD."""
    N = _native()
    v = N.ModelValue()
    if isinstance(x, Quoted):
        v.kind, v.text = N.ModelValue.Kind.STRING, x.text
    elif isinstance(x, (int, float)) and not isinstance(x, bool):
        v.kind, v.number, v.text = N.ModelValue.Kind.NUMBER, float(x), repr(x)
    else:
        v.kind, v.text = N.ModelValue.Kind.WORD, str(x)
    return v


def make_field(key: str, *values):
    f = _native().ModelField()
    f.key = key
    f.values = [value(x) for x in values]
    return f


def make_instance(kind: str, ident: int, fields: list):
    i = _native().ModelInstance()
    i.type, i.id, i.fields = kind, int(ident), fields
    return i


def model_file_text(path: str, instances: list) -> str:
    """The text of a .M file holding these instances."""
    mf = _native().ModelFile()
    mf.file = path
    mf.instances = instances
    return mf.to_text()


def _r(x: float) -> float:
    return round(float(x), 9)


def _shape_values(s: ShapeSpec) -> tuple:
    return ("origin", *map(_r, s.centre), "axes", *map(_r, s.axes), "rotation", *map(_r, s.rotation))


def primitive_instance(p: PrimitiveSpec):
    """The `inst model N { type metaball|ellipsoid ... }` of a primitive (angles written in degrees)."""
    fields = [make_field("name", Quoted(p.name)), make_field("type", p.kind), make_field("parent", "joint", p.dof)]
    if p.groups:
        fields.append(make_field("group", *p.groups))
    fields += [make_field("origin", *map(_r, p.shape.centre)), make_field("axes", *map(_r, p.shape.axes)),
               make_field("rotation", *map(_r, p.shape.rotation)), make_field("stiffness", _r(p.stiffness))]
    if p.deformable:
        fields += [make_field("reference", "joint", p.reference),
                   make_field("angles", *(_r(math.degrees(a)) for a in (p.angle_min, p.angle_default, p.angle_max))),
                   make_field("at_min", *_shape_values(p.at_min or p.shape)),
                   make_field("at_max", *_shape_values(p.at_max or p.shape))]
    return make_instance("model", p.id, fields)


def skin_instance(settings: dict, ident: int = 1):
    """The `inst skin N { ... }` of skin settings (name -> value, the table's units), in the
    table's order; settings not given are not written (they take their defaults when read)."""
    fields = []
    for r in _native().skin_parameters():
        if r["name"] in settings:
            v = settings[r["name"]]
            fields.append(make_field(r["model_key"], int(v) if r["kind"] == "int" else _r(v)))
    return make_instance("skin", ident, fields)


def skin_settings(params) -> dict:
    """Every setting of a native SkinParams, name -> value (for skin_instance)."""
    return {r["name"]: getattr(params, r["name"]) for r in _native().skin_parameters()}


def skin_params(spec: SkinSpec | None):
    """Native SkinParams with the spec's settings (the defaults for the rest), validated."""
    N = _native()
    p = N.SkinParams()
    if spec is not None:
        for name, v in spec.settings.items():
            setattr(p, name, v)
        p.validate(f"skin {spec.id}")
    return p


# ---- loading --------------------------------------------------------------------------------------

NORMALIZATION = ("total_height", "frontal_ratio", "high_lateral_scale", "low_lateral_scale", "spine_ratio")


def bundled_template() -> str:
    """The bundled newton.tpl: in the installed package (musclerig/data) or, from a source
    checkout, the repository's samples/."""
    import os
    here = os.path.dirname(os.path.abspath(__file__))
    for folder in (os.path.join(here, "data"), os.path.join(os.path.dirname(os.path.dirname(here)), "samples")):
        path = os.path.join(folder, "newton.tpl")
        if os.path.exists(path):
            return path
    raise _native().ValidationError("the bundled newton.tpl was not found (reinstall the musclerig package)")


@dataclass
class LoadedModel:
    path: str
    base: str            # the folder the model's files are relative to
    spec: ModelSpec
    loaded: object       # musclerig.skeleton.LoadedSkeleton
    warnings: list


def resolve(base: str, name: str, what: str = "file", model: str = "", roots=()) -> str:
    """A file the model in folder `base` names, if it may be read (musclerig.file_refs: the model's
    folder, `roots`, or one the user allowed); else ModelFileError naming the model and the reference."""
    from .file_refs import OutsideModelFolder, referenced
    try:
        return referenced(base, name, what, model, roots)
    except OutsideModelFolder as exc:
        raise ModelFileError(str(exc)) from None


def load_model(path: str, fallback_template: str | None = None) -> LoadedModel:
    """Reads a .M file and builds its skeleton: the skeleton instance's template beside the file,
    else (with a warning) the bundled newton.tpl; DOF names are then checked against it. Raises
    ModelFileError or musclerig_native.MuscleRigError naming the file (and line)."""
    import os
    from .skeleton import load_skeleton
    N = _native()
    base = os.path.dirname(os.path.abspath(path))
    mf = N.read_model_file(path)
    first = interpret(mf)  # the skeleton instance: which template to load
    sk_spec = first.skeleton or {}
    template = sk_spec.get("template") or ""
    fallback = fallback_template or bundled_template()
    warnings = []
    try:  # a template may also be one of MuscleRig's own (the samples' `../newton.tpl`)
        tpl = resolve(base, template, "template", path, [os.path.dirname(fallback)]) if template else fallback
    except ModelFileError as exc:
        warnings.append(f"{exc}; using the bundled newton.tpl")
        tpl = fallback
    if not os.path.exists(tpl):
        warnings.append(f"{path}: template '{template}' not found beside it; using the bundled newton.tpl")
        tpl = fallback
    kwargs = {k: sk_spec[k] for k in NORMALIZATION if k in sk_spec}
    try:
        loaded = load_skeleton(tpl, None, **kwargs)
    except (N.MuscleRigError, OSError) as exc:
        raise N.ValidationError(f"{path}: the skeleton instance could not be built: {exc}") from None
    spec = interpret(mf, loaded.skeleton.dof_names)
    return LoadedModel(path, base, spec, loaded, list(spec.warnings) + warnings)
