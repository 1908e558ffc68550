"""The skin layer's settings tables (declared once, natively: musclerig_native.skin_parameters()
for a skin, bulge_parameters() for a mesh bound to muscles) as Blender sees them: the properties
of MuscleRigSkin and MuscleRigBound, the conversion to native SkinParams / BulgeParams and the
panels' rows. "mm" lengths are Blender lengths (unit="LENGTH") crossing multiplied by mm per unit."""

from __future__ import annotations

from .. import native

_cache: dict = {}

# Settings that change the skin's mesh (its vertex and face counts): a new mesh is made.
TOPOLOGY = ("rays", "sections", "torso_sections", "transitions", "tessellation")


_SOURCES = {"skin": ("skin_parameters", "SkinParams"), "bulge": ("bulge_parameters", "BulgeParams")}


def table(which: str = "skin") -> list[dict]:
    if which not in _cache:
        rows = getattr(native.native, _SOURCES[which][0])() if native.native is not None else []
        _cache[which] = list(rows)
    return _cache[which]


def blender_properties(update, which: str = "skin") -> dict:
    import bpy
    props = {}
    for r in table(which):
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


def to_native(settings, mm: float = 1000.0, which: str = "skin"):
    p = getattr(native.native, _SOURCES[which][1])()
    for r in table(which):
        value = getattr(settings, r["name"])
        setattr(p, r["name"], value * mm if r["unit"] == "mm" else value)
    return p


def from_native(settings, p, mm: float = 1000.0, which: str = "skin") -> None:
    for r in table(which):
        value = getattr(p, r["name"])
        if r["kind"] == "int":
            value = int(round(value))  # the bulge table's whole-number settings cross as doubles
        setattr(settings, r["name"], value / mm if r["unit"] == "mm" else value)


def scale_defaults(settings, mm: float, which: str = "skin") -> None:
    """Lengths still at their defaults (stored for 1 unit = 1 m) set to the same mm in this scene's
    units, so that a scene in centimetres or at another unit scale starts from the same sizes."""
    for r in table(which):
        if r["unit"] != "mm":
            continue
        if abs(getattr(settings, r["name"]) - r["default"] / 1000.0) < 1e-9:
            setattr(settings, r["name"], r["default"] / mm)


def signature(settings, names=None, which: str = "skin") -> tuple:
    return tuple(getattr(settings, r["name"]) for r in table(which) if names is None or r["name"] in names)


def panel_rows(which: str = "skin") -> list[str]:
    return [r["name"] for r in table(which)]
