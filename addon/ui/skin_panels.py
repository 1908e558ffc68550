"""The skin's panels in the MuscleRig sidebar tab: the skin of the active body, the active volume
primitive, the skin groups of whatever the skin's rays hit, and a character mesh bound to the
muscles."""

import bpy

from .. import native, status
from .panels import _Sidebar, message_box


def _armature_of(obj):
    if obj is None:
        return None
    if obj.type == "ARMATURE":
        return obj
    if obj.type == "MESH" and obj.musclerig_skin.armature is not None:
        return obj.musclerig_skin.armature
    if obj.type == "MESH" and obj.musclerig_muscle.armature is not None:
        return obj.musclerig_muscle.armature
    p = obj.parent
    while p is not None and p.type != "ARMATURE":
        p = p.parent
    return p


def _skin_of(context, arm):
    obj = context.active_object
    if obj is not None and obj.type == "MESH" and obj.musclerig_skin.armature is not None:
        return obj
    return next((o for o in context.scene.objects if o.type == "MESH" and o.musclerig_skin.armature == arm), None)


class MUSCLERIG_PT_skin(_Sidebar, bpy.types.Panel):
    bl_label = "Skin"
    bl_idname = "MUSCLERIG_PT_skin"
    bl_parent_id = "MUSCLERIG_PT_main"

    @classmethod
    def poll(cls, context):
        return _armature_of(context.active_object) is not None

    def draw(self, context):
        from ..skin import params, stage
        layout = self.layout
        arm = _armature_of(context.active_object)
        skin = _skin_of(context, arm)
        row = layout.row(align=True)
        row.operator("musclerig.add_body_primitives", icon="META_BALL")
        row.operator("musclerig.add_primitive", icon="ADD")
        if skin is None:
            layout.operator("musclerig.make_skin", icon="MOD_SKIN")
            return
        s = skin.musclerig_skin
        row = layout.row()
        row.label(text=skin.name, icon="MOD_SKIN")
        row.prop(s, "enabled")
        layout.prop(s, "armature")
        message = s.error or status.ERRORS.get(skin.name, "")
        if message:
            message_box(layout, message, "ERROR", alert=True)
        warning = status.WARNINGS.get(skin.name, "")
        if warning:
            message_box(layout, warning, "INFO")
        t = stage.LAST_TIMING
        if t.skins:
            layout.label(text=f"Skin: {t.total:.2f} ms per frame ({len(skin.data.vertices)} vertices)", icon="TIME")
        col = layout.column(align=True)
        col.label(text="Settings")
        for name in params.panel_rows():  # every row of the skin settings table
            col.prop(s, name)
        layout.operator("musclerig.rebuild_skin", icon="FILE_REFRESH")


class MUSCLERIG_PT_primitive(_Sidebar, bpy.types.Panel):
    bl_label = "Volume Primitive"
    bl_idname = "MUSCLERIG_PT_primitive"
    bl_parent_id = "MUSCLERIG_PT_main"

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.type == "META" and obj.musclerig_primitive.is_primitive

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        p = obj.musclerig_primitive
        layout.prop(p, "kind")
        col = layout.column(align=True)
        col.label(text="Skin Groups (none: the bone's)")
        col.prop(obj.musclerig_part, "groups")
        layout.prop(obj.musclerig_part, "in_skin")
        box = layout.box()
        box.prop(p, "deformable")
        row = box.row(align=True)
        row.label(text=f"Reference: {p.reference_dof or p.reference_bone or 'none'}"
                       + (f" ({p.reference_axis})" if p.reference_bone else ""))
        row.operator("musclerig.set_primitive_reference", text="", icon="DRIVER")
        row = box.row(align=True)
        row.prop(p, "angle_min")
        row.prop(p, "angle_default")
        row.prop(p, "angle_max")
        row = box.row(align=True)
        for state, label in (("MIN", "Min"), ("DEFAULT", "Default"), ("MAX", "Max")):
            st = getattr(p, {"MIN": "at_min", "DEFAULT": "at_default", "MAX": "at_max"}[state])
            op = row.operator("musclerig.set_primitive_state", text=f"Set {label}",
                              icon="CHECKMARK" if st.is_set else "DOT")
            op.state = state


class MUSCLERIG_PT_skin_part(_Sidebar, bpy.types.Panel):
    """Skin groups of a muscle or a bone mesh."""
    bl_label = "Skin Groups"
    bl_idname = "MUSCLERIG_PT_skin_part"
    bl_parent_id = "MUSCLERIG_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return (obj is not None and obj.type == "MESH" and not obj.musclerig_skin.armature
                and (obj.musclerig_muscle.bound_vertices or obj.parent_type == "BONE"))

    def draw(self, context):
        obj = context.active_object
        layout = self.layout
        layout.prop(obj.musclerig_part, "in_skin")
        col = layout.column(align=True)
        arm = _armature_of(obj)
        shown = ""
        if native.available() and arm is not None and not obj.musclerig_part.groups:
            from ..skin import sources
            shown = ", ".join(sources.groups_of(obj, arm))
        col.label(text=f"Groups (none set: from its bones{': ' + shown if shown else ''})")
        col.prop(obj.musclerig_part, "groups")


class MUSCLERIG_PT_bound(_Sidebar, bpy.types.Panel):
    """A character mesh deformed by an armature: bind it so that the muscles push it out."""
    bl_label = "Character Mesh"
    bl_idname = "MUSCLERIG_PT_bound"
    bl_parent_id = "MUSCLERIG_PT_main"

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return (obj is not None and obj.type == "MESH" and not obj.musclerig_skin.armature
                and not obj.musclerig_muscle.bound_vertices and not len(obj.musclerig_muscle.lines)
                and (obj.musclerig_bound.enabled or any(m.type == "ARMATURE" for m in obj.modifiers)))

    def draw(self, context):
        from ..skin import bound_stage, params
        obj = context.active_object
        layout = self.layout
        s = obj.musclerig_bound
        if not s.enabled:
            layout.operator("musclerig.bind_to_muscles", icon="MOD_ARMATURE")
            col = layout.column(align=True)
            for name in params.panel_rows("bulge"):
                col.prop(s, name)
            return
        row = layout.row()
        row.label(text=f"Bound to '{s.armature.name if s.armature else '?'}'", icon="LINKED")
        row.operator("musclerig.unbind_from_muscles", text="Unbind", icon="UNLINKED")
        message = s.error or status.ERRORS.get(obj.name, "")
        if message:
            message_box(layout, message, "ERROR", alert=True)
        warning = status.WARNINGS.get(obj.name, "")
        if warning:
            message_box(layout, warning, "INFO")
        rt = bound_stage.RUNTIME.get(obj.name)
        if rt is not None:
            layout.label(text=f"{rt.binding.anchored_count} of {rt.binding.vertex_count} vertices follow "
                              f"{rt.binding.muscle_count} muscles", icon="MOD_DISPLACE")
            t = bound_stage.LAST_TIMING
            if t.meshes:
                layout.label(text=f"Bound meshes: {t.total:.2f} ms per frame", icon="TIME")
        layout.label(text=f"Shape key: {s.key_name}", icon="SHAPEKEY_DATA")
        col = layout.column(align=True)
        for name in params.panel_rows("bulge"):  # every row of the bulge settings table
            col.prop(s, name)
        col = layout.column(align=True)
        col.prop_search(s, "strength_group", obj, "vertex_groups")
        col.prop_search(s, "thickness_group", obj, "vertex_groups")
        if int(s.mode) == 1 and s.fat > 0:
            row = layout.row(align=True)
            baked = bound_stage.FAT_BAKE_ID in obj
            row.operator("musclerig.bake_fat", icon="REC", text="Bake Fat Again" if baked else "Bake Fat")
            if baked:
                row.operator("musclerig.free_fat_bake", icon="TRASH", text="Free")
            if rt is not None and rt.binding.fat_on:
                layout.label(text=f"Fat: {rt.binding.fat_vertex_count} vertices, last frame {rt.binding.fat_decision}",
                             icon="MOD_SOFT")


CLASSES = (MUSCLERIG_PT_skin, MUSCLERIG_PT_primitive, MUSCLERIG_PT_skin_part, MUSCLERIG_PT_bound)

register, unregister = bpy.utils.register_classes_factory(CLASSES)
