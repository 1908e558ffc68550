"""Everything that differs between the Blenders MuscleRig supports, in one place: Blender 4.5 LTS
(CPython 3.11) and Blender 5.2 (CPython 3.13), the two `make test` runs the whole suite on. The rest
of the add-on (and the tests, tools and docs' scripts) call these functions instead of checking
versions themselves.

What changed between them, as MuscleRig meets it:

- Actions: 4.4 made actions layered, with slots; 4.5 still offers the legacy `Action.fcurves` (the
  F-Curves of the first slot), 5.0 removed it. F-Curves are read and made through the action's
  channelbag for the slot the ID uses (`fcurves`, `fcurve`, `fcurve_ensure`), which works on both.
- EEVEE's render engine is `BLENDER_EEVEE_NEXT` in 4.2-4.5 and `BLENDER_EEVEE` again from 5.0
  (`EEVEE`).
- The Alembic and USD exporters lost their `visible_objects_only` option in 5.x (they write the
  selected objects): `EXPORT_HIDDEN_TOO` is the option where it exists.
- USD prim names: 4.5's exporter writes ASCII identifiers (each byte of 'é' becomes '_'), 5.2's
  keeps Unicode letters (`USD_UNICODE_NAMES`, for musclerig.cache_paths).
- Properties that add-ons define (bpy.props) are no longer read as `id["name"]` in 5.x; without the
  add-on they are in `id.bl_system_properties_get()` (`stored_properties`).
- String properties take `PATH_SUPPORTS_BLEND_RELATIVE` from 4.5 (`relative_path_options`).
"""

from __future__ import annotations

import bpy

VERSION = tuple(bpy.app.version)

# The render engine identifier of EEVEE in this Blender.
EEVEE = "BLENDER_EEVEE_NEXT" if (4, 2, 0) <= VERSION < (5, 0, 0) else "BLENDER_EEVEE"


# Keyword arguments of bpy.ops.wm.alembic_export and usd_export that export hidden objects as well.
EXPORT_HIDDEN_TOO = {"visible_objects_only": False} if VERSION < (5, 0, 0) else {}

# Whether the USD exporter keeps Unicode letters in prim names (5.2 does, 4.5 does not; the versions
# between are not tested).
USD_UNICODE_NAMES = VERSION >= (5, 0, 0)


def relative_path_options() -> set:
    """StringProperty options for a file or folder path that may be relative to the .blend (`//`)."""
    return {"PATH_SUPPORTS_BLEND_RELATIVE"} if VERSION >= (4, 5, 0) else set()


def _channelbag(action, slot):
    """The channelbag of `slot` in a layered action (None when it has none)."""
    if slot is None or not hasattr(action, "layers"):
        return None
    for layer in action.layers:
        for strip in layer.strips:
            bag = strip.channelbag(slot) if hasattr(strip, "channelbag") else None
            if bag is not None:
                return bag
    return None


def action_fcurves(action, slot=None) -> list:
    """The F-Curves of `action` for `slot` (an ActionSlot), or of all its slots when slot is None."""
    if action is None:
        return []
    if hasattr(action, "layers") and (len(action.layers) or not hasattr(action, "fcurves")):
        if slot is not None:
            bag = _channelbag(action, slot)
            return list(bag.fcurves) if bag is not None else []
        out = []
        for layer in action.layers:
            for strip in layer.strips:
                for bag in getattr(strip, "channelbags", ()):
                    out.extend(bag.fcurves)
        return out
    return list(getattr(action, "fcurves", ()))  # a legacy action (read from an old file in 4.x)


def fcurves(id_data) -> list:
    """The F-Curves that animate `id_data` (an object, a material, ...): its action's, for the slot
    it uses ([] without an action)."""
    ad = getattr(id_data, "animation_data", None)
    if ad is None or ad.action is None:
        return []
    slot = getattr(ad, "action_slot", None)
    if slot is None and hasattr(ad.action, "layers") and len(ad.action.layers):
        return []  # an action whose slot does not fit this ID animates nothing of it
    return action_fcurves(ad.action, slot)


def fcurve(id_data, data_path: str, index: int = 0):
    """The F-Curve animating `data_path[index]` of `id_data`, or None."""
    return next((fc for fc in fcurves(id_data) if fc.data_path == data_path and fc.array_index == index), None)


def fcurve_ensure(id_data, data_path: str, index: int = 0, group: str = ""):
    """The F-Curve animating `data_path[index]` of `id_data`, made (with an action and slot as
    Blender makes them when keying) when there is none."""
    found = fcurve(id_data, data_path, index)
    if found is not None:
        return found
    ad = id_data.animation_data or id_data.animation_data_create()
    if ad.action is None:
        ad.action = bpy.data.actions.new(f"{id_data.name}Action")
    action = ad.action
    if hasattr(action, "fcurve_ensure_for_datablock"):  # 4.4+: makes the slot, layer and strip as needed
        if VERSION >= (5, 0, 0):  # 5.0 added the group
            return action.fcurve_ensure_for_datablock(id_data, data_path, index=index, group_name=group)
        fc = action.fcurve_ensure_for_datablock(id_data, data_path, index=index)
        if group:
            bag = _channelbag(action, id_data.animation_data.action_slot)
            fc.group = bag.groups.get(group) or bag.groups.new(group)
        return fc
    return action.fcurves.new(data_path, index=index, action_group=group)


def stored_properties(id_data):
    """What add-ons' bpy.props store in `id_data`, as ID properties readable without the add-on
    registered (e.g. `stored_properties(obj)["musclerig_muscle"]["enabled"]`): the ID itself in 4.5,
    its system properties from 5.0 ({} when it has none)."""
    if hasattr(id_data, "bl_system_properties_get"):
        return id_data.bl_system_properties_get() or {}
    return id_data


def use_nodes(id_data) -> None:
    """Gives a material or world its node tree: Blender 4.x makes one on use_nodes = True; 5.x always
    has one (use_nodes is deprecated there, to be removed in 6.0)."""
    if VERSION < (5, 0, 0):
        id_data.use_nodes = True


def driver_curve(id_data, data_path: str):
    """A new driver on `data_path` whose F-Curve is empty, ready for the caller's keyframes: Blender
    4.x gives a new driver a Generator modifier, 5.x two keyframes (0, 0) and (1, 1) instead (left
    there, they survive beside the caller's keys at the same x and win over them)."""
    id_data.driver_remove(data_path)
    fc = id_data.driver_add(data_path)
    for mod in list(fc.modifiers):
        fc.modifiers.remove(mod)
    fc.keyframe_points.clear()
    return fc
