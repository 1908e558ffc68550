"""The muscle parameter table (declared once, natively: musclerig_native.muscle_parameters()) as
Blender sees it: the properties of MuscleRigMuscle, the conversions to and from native
MuscleParams, the preset values and the panel's rows all come from here.

Only the rows flagged animated (PARAM_ANIMATED: activation) are animatable in Blender: every other
parameter is the muscle's set-up, read when its runtime is built (Slices and Points are its grid's
topology, which bound meshes and bakes are made on), so it cannot be keyframed.

A row's unit says how it crosses: "mm" lengths are Blender lengths (unit="LENGTH", shown in the
scene's unit system) and cross multiplied by mm per unit; enums are Blender enums whose
identifiers are the choices in capitals ("quasi-static" -> "QUASI_STATIC").
"""

from __future__ import annotations

from .. import native

_cache: dict = {}


def _rows() -> list[dict]:
    if "rows" not in _cache:
        _cache["rows"] = list(native.native.muscle_parameters()) if native.native is not None else []
    return _cache["rows"]


def _flags() -> dict:
    N = native.native
    if N is None:
        return {"figure": 0, "open_min": 0, "dynamic_only": 0, "animated": 0, "resamples": 0}
    return {"figure": N.PARAM_FIGURE, "open_min": N.PARAM_OPEN_MIN, "dynamic_only": N.PARAM_DYNAMIC_ONLY,
            "animated": N.PARAM_ANIMATED, "resamples": N.PARAM_RESAMPLES}


def enum_id(choice: str) -> str:
    return choice.upper().replace("-", "_")


def table() -> list[dict]:
    """The rows (empty when the native module did not load: no muscle can run then anyway)."""
    return _rows()


def row(name: str) -> dict:
    return next(r for r in table() if r["name"] == name)


def flag(r: dict, name: str) -> bool:
    return bool(r["flags"] & _flags()[name])


def label(r: dict) -> str:
    return r["label"] + (" (s)" if r["unit"] == "s" else "")


def blender_properties(update) -> dict:
    """name -> a bpy.props definition per row. No hard limits: a value out of range is refused by
    name when the muscle is built (MuscleParams.validate), never clamped silently."""
    import bpy
    props = {}
    for r in table():
        doc = f"{r['doc']} ({r['mms_key']}; valid: {r['range']})"
        kw = {"name": label(r), "description": doc}
        if flag(r, "animated"):  # read every frame: keyframe it
            kw["options"] = {"ANIMATABLE"}
        else:  # the muscle's set-up, read when it is built (Slices and Points its topology): not keyframable
            kw["update"] = update
            kw["options"] = set()
        if r["kind"] == "enum":
            items = [(enum_id(c), c.replace("-", " ").title() if c != "rk4" else "RK4", d)
                     for c, d in zip(r["choices"], r["choice_docs"])]
            props[r["name"]] = bpy.props.EnumProperty(items=items, default=enum_id(r["choices"][int(r["default"])]),
                                                      **kw)
        elif r["kind"] == "int":
            props[r["name"]] = bpy.props.IntProperty(default=int(r["default"]), soft_min=int(r["min"]),
                                                     soft_max=int(r["soft_max"]), **kw)
        elif r["unit"] == "mm":  # a length: Blender units at the default unit scale (1 unit = 1 m)
            props[r["name"]] = bpy.props.FloatProperty(default=r["default"] / 1000.0, soft_min=r["min"] / 1000.0,
                                                       soft_max=r["soft_max"] / 1000.0, unit="LENGTH", precision=4,
                                                       **kw)
        else:
            props[r["name"]] = bpy.props.FloatProperty(default=r["default"], soft_min=r["min"],
                                                       soft_max=r["soft_max"], precision=4 if r["unit"] == "s" else 3,
                                                       **kw)
    return props


def to_native(settings, mm: float = 1000.0):
    """The native MuscleParams of a muscle's settings (lengths to mm)."""
    N = native.native
    p = N.MuscleParams()
    for r in table():
        value = getattr(settings, r["name"])
        if r["kind"] == "enum":
            setattr(p, r["name"], _enum_value(N, r, [enum_id(c) for c in r["choices"]].index(value)))
        else:
            setattr(p, r["name"], value * mm if r["unit"] == "mm" else value)
    return p


def from_native(settings, p, mm: float = 1000.0, skip=("activation",)) -> None:
    """Sets a muscle's settings from native MuscleParams (lengths from mm); `skip`: rows left alone."""
    for r in table():
        if r["name"] in skip:
            continue
        value = getattr(p, r["name"])
        if r["kind"] == "enum":
            setattr(settings, r["name"], enum_id(r["choices"][int(value)]))
        else:
            setattr(settings, r["name"], value / mm if r["unit"] == "mm" else value)


def _enum_value(N, r: dict, index: int):
    enum = {"integrator": N.Integrator, "volume": N.VolumeMode, "mode": N.SolveMode}[r["name"]]
    return enum(index)


def enum_value(r: dict, index: int):
    """The native enum value of choice `index` of an enum row."""
    return _enum_value(native.native, r, int(index))


def preset_names() -> list[str]:
    """What a preset holds: every parameter but the animatable ones."""
    return [r["name"] for r in table() if not flag(r, "animated")]


def panel_rows() -> list[tuple[str, bool]]:
    """(name, dynamic only) per row, in the table's order."""
    return [(r["name"], flag(r, "dynamic_only")) for r in table()]
