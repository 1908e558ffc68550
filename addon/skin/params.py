"""The skin's settings table (declared once, natively: musclerig_native.skin_parameters()) as
Blender sees it: the properties of MuscleRigSkin, the conversion to native SkinParams and the
panel's rows. "mm" lengths are Blender lengths (unit="LENGTH") crossing multiplied by mm per unit."""

from __future__ import annotations

from .. import native

_cache: dict = {}

# Settings that change the skin's mesh (its vertex and face counts): a new mesh is made.
TOPOLOGY = ("rays", "sections", "torso_sections", "transitions", "tessellation")


def table() -> list[dict]:
    if "rows" not in _cache:
        _cache["rows"] = list(native.native.skin_parameters()) if native.native is not None else []
    return _cache["rows"]


def blender_properties(update) -> dict:
    import bpy
    props = {}
    for r in table():
        doc = f"{r['doc']} (.M key {r['model_key']}; valid: {r['min']:g} to {r['max']:g}{' mm' if r['unit'] == 'mm' else ''})"
        kw = {"name": r["label"], "description": doc, "update": update}
        if r["kind"] == "int":
            props[r["name"]] = bpy.props.IntProperty(default=int(r["default"]), soft_min=int(r["min"]),
                                                     soft_max=int(r["soft_max"]), **kw)
        elif r["unit"] == "mm":
            props[r["name"]] = bpy.props.FloatProperty(default=r["default"] / 1000.0, soft_min=r["min"] / 1000.0,
                                                       soft_max=r["soft_max"] / 1000.0, unit="LENGTH", precision=3,
                                                       **kw)
        else:
            props[r["name"]] = bpy.props.FloatProperty(default=r["default"], soft_min=r["min"],
                                                       soft_max=r["soft_max"], precision=3, **kw)
    return props


def to_native(settings, mm: float = 1000.0):
    p = native.native.SkinParams()
    for r in table():
        value = getattr(settings, r["name"])
        setattr(p, r["name"], value * mm if r["unit"] == "mm" else value)
    return p


def from_native(settings, p, mm: float = 1000.0) -> None:
    for r in table():
        value = getattr(p, r["name"])
        setattr(settings, r["name"], value / mm if r["unit"] == "mm" else value)


def signature(settings, names=None) -> tuple:
    return tuple(getattr(settings, r["name"]) for r in table() if names is None or r["name"] in names)


def panel_rows() -> list[str]:
    return [r["name"] for r in table()]
