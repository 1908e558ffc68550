"""What a `.M` model file says (thesis Figures 5.8-5.10), as plain data. No bpy.

Instances used: `skeleton` (the BODY instance), `bone` (a mesh on a DOF node's frame), `model` of
type `muscle` (one or more action lines, each `origin`/`insertion joint DOF position x y z [keyblob
n]`, `tendon_origin`, `tendon_insertion`, `mms` index or -1, `rotation` in degrees) and `mms` (the
shape file and its parameters: one key per row of the parameter table, lengths in mm, enums as
words). Positions are mm in the named DOF node's frame. Control points (which the printed extract
does not show) are written `control joint DOF position x y z`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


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
class ModelSpec:
    skeleton: dict | None = None
    bones: list = field(default_factory=list)
    muscles: list = field(default_factory=list)
    mms: dict = field(default_factory=dict)
    ignored: list = field(default_factory=list)  # "type id" of instances this reader does not use
    warnings: list = field(default_factory=list)  # problems that do not stop an import


SKELETON_KEYS = {"high": "total_height", "spine_ratio": "spine_ratio", "high_lateral_scale": "high_lateral_scale",
                 "low_lateral_scale": "low_lateral_scale", "frontal_ratio": "frontal_ratio"}


def mms_keys() -> dict:
    """The keys of an `inst mms` instance: the parameter table's .M keys -> its rows (the thesis's
    names for Figure 4.19's parameters, the parameter names for MuscleRig's)."""
    from ..muscle import params
    return {r["model_key"]: r for r in params.table()}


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


def _attach(model, f) -> Attach:
    t = _texts(f)
    if len(t) < 6 or t[0] != "joint" or t[2] != "position":
        raise ModelFileError(f"{_where(model, f)}: '{f.key}' must read 'joint DOF position x y z'")
    pos = tuple(_number(model, f, k) for k in (3, 4, 5))
    return Attach(t[1], pos)


def interpret(model, known_dofs=None) -> ModelSpec:
    """Turns a parsed ModelFile into a ModelSpec; DOF names are checked against `known_dofs`
    (None: not checked, e.g. to find the skeleton instance's template first)."""
    spec = ModelSpec()
    known = set(known_dofs or ())
    keys = mms_keys()

    def check_dof(item, dof):
        if known_dofs is not None and dof not in known:
            raise ModelFileError(f"{_where(model, item)}: unknown DOF '{dof}' (attachments name a BODY DOF node, "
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
            parent = _texts(d["parent"])
            if len(parent) != 2 or parent[0] != "joint":
                raise ModelFileError(f"{_where(model, d['parent'])}: 'parent' must read 'joint DOF'")
            check_dof(d["parent"], parent[1])
            spec.bones.append(BoneSpec(inst.id, _text(model, d["name"]), parent[1], _text(model, d["file"]),
                                       _texts(d["group"]) if "group" in d else []))
        elif inst.type == "model":
            fields = inst.fields
            kind = next((_texts(f)[0] for f in fields if f.key == "type" and f.values), "")
            if kind != "muscle":
                spec.ignored.append(f"model {inst.id} ({kind or 'no type'})")
                continue
            name = next((_texts(f)[0] for f in fields if f.key == "name" and f.values), f"muscle_{inst.id}")
            groups = next((_texts(f) for f in fields if f.key == "group"), [])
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
        else:
            spec.ignored.append(f"{inst.type} {inst.id}")
    for m in spec.muscles:
        for k, line in enumerate(m.lines):
            if line.mms >= 0 and line.mms not in spec.mms:
                spec.warnings.append(f"{model.file}: muscle '{m.name}', action line {k + 1} uses mms {line.mms}, "
                                     "which is not defined: imported without a shape")
                line.mms = -1
    return spec
