"""The OpenSim Model panel in the MuscleRig sidebar tab: the active OpenSim armature's coordinates
as sliders, what its model has that was not imported, and its source file."""

import math

import bpy

from .. import status
from .panels import _Sidebar, _wrap, message_box


def _osim_armature(context):
    from ..io.osim_import import osim_armature_of
    return osim_armature_of(context.active_object)


class MUSCLERIG_UL_osim_coordinates(bpy.types.UIList):
    """One row per coordinate: its value (radians or metres; degrees shown beside rotations)."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_property, index):
        row = layout.row(align=True)
        row.enabled = item.motion != "COUPLED" and not item.locked
        row.alert = not (item.range_min - 1e-9 <= item.value <= item.range_max + 1e-9)  # outside its range
        rotational = item.motion == "ROTATIONAL"
        row.prop(item, "value", text=item.name, slider=rotational)
        if rotational:
            row.label(text=f"{math.degrees(item.value):7.1f}\u00b0")
        elif item.motion == "TRANSLATIONAL":
            row.label(text="m")
        else:
            row.label(text="coupled")
        if item.locked:
            row.label(text="", icon="LOCKED")


class MUSCLERIG_PT_osim(_Sidebar, bpy.types.Panel):
    bl_label = "OpenSim Model"
    bl_idname = "MUSCLERIG_PT_osim"
    bl_parent_id = "MUSCLERIG_PT_main"

    @classmethod
    def poll(cls, context):
        return _osim_armature(context) is not None

    def draw(self, context):
        from ..skeleton import osim_rig
        layout = self.layout
        arm = _osim_armature(context)
        s = arm.musclerig_osim
        layout.label(text=f"{s.model_name or arm.name}: {len(arm.data.bones)} bodies", icon="ARMATURE_DATA")
        message = s.error or status.ERRORS.get(arm.name, "")
        if message:
            box = message_box(layout, message, "ERROR", alert=True)
            box.operator("musclerig.osim_retry", icon="FILE_REFRESH")
        layout.label(text="Coordinates (radians, metres)")
        layout.template_list("MUSCLERIG_UL_osim_coordinates", "", s, "coordinates", s, "coordinates_index", rows=8)
        active = s.coordinates[s.coordinates_index] if 0 <= s.coordinates_index < len(s.coordinates) else None
        if active is not None:
            col = layout.column(align=True)
            scale = math.degrees(1.0) if active.motion == "ROTATIONAL" else 1.0
            unit = "\u00b0" if active.motion == "ROTATIONAL" else " m"
            col.label(text=f"{active.name} ({active.joint}): range {active.range_min * scale:.4g} to "
                           f"{active.range_max * scale:.4g}{unit}, default {active.default * scale:.4g}{unit}")
        row = layout.row(align=True)
        row.operator("musclerig.osim_default_pose", icon="ARMATURE_DATA")
        row.operator("musclerig.import_osim_motion", text="Import Motion", icon="ANIM")
        muscle = context.active_object
        if muscle is not None and muscle.get("musclerig_osim_muscle"):
            from ..io import osim_import as oi
            box = layout.box()
            box.label(text=f"Muscle {muscle['musclerig_osim_muscle']}", icon="MOD_PHYSICS")
            box.prop(muscle.musclerig_muscle, "activation")
            if oi.FIBER_LENGTH_PROP in muscle:
                box.label(text=f"Fibre length: {muscle[oi.FIBER_LENGTH_PROP]:.2f} mm "
                               f"({muscle.get(oi.FIBER_FRACTION_PROP, 0.0):.2f} of optimal)")
            if oi.FORCE_PROP in muscle:
                box.label(text=f"Force: {muscle[oi.FORCE_PROP]:.1f} N "
                               f"({muscle.get(oi.FORCE_FRACTION_PROP, 0.0):.2f} of maximum isometric)")
        layout.prop(s, "colour_by")
        t = osim_rig.LAST_TIMING
        if t.armatures:
            layout.label(text=f"Kinematics: {t.total:.2f} ms per frame", icon="TIME")
        if len(s.unsupported):
            col = layout.column(align=True)
            col.label(text=f"Not imported ({len(s.unsupported)}):", icon="INFO")
            for note in s.unsupported:
                for line in _wrap(note.name, 48):
                    col.label(text=line)
        layout.prop(s, "source")


CLASSES = (MUSCLERIG_UL_osim_coordinates, MUSCLERIG_PT_osim)

_register, _unregister = bpy.utils.register_classes_factory(CLASSES)


def register():
    from . import preferences
    _register()
    preferences.register()


def unregister():
    from . import preferences
    preferences.unregister()
    _unregister()
