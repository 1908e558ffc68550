"""The MuscleRig sidebar tab in the 3D viewport."""

import bpy

from .. import native, status
from ..muscle import bake


class MUSCLERIG_UL_joint_map(bpy.types.UIList):
    def draw_item(self, context, layout, data, item, icon, active_data, active_property, index):
        obj = context.active_object
        row = layout.row(align=True)
        row.label(text=item.name, icon="BONE_DATA" if item.bone else "ERROR")
        row.prop_search(item, "bone", obj.data, "bones", text="")


class _Sidebar:
    """Panels in the 3D viewport's sidebar, MuscleRig tab."""
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "MuscleRig"


class MUSCLERIG_PT_main(_Sidebar, bpy.types.Panel):
    bl_label = "MuscleRig"
    bl_idname = "MUSCLERIG_PT_main"

    def draw(self, context):
        layout = self.layout
        if not native.available():
            box = layout.box()
            box.alert = True
            box.label(text="Native module not loaded", icon="ERROR")
            for line in _wrap(native.problem(), 48):
                box.label(text=line)
        layout.operator("musclerig.add_body_skeleton", icon="ARMATURE_DATA")
        if native.available() and context.mode == "OBJECT":
            from ..muscle.binding import orphan_points
            orphans = orphan_points(context.scene)
            if orphans:
                box = layout.box()
                box.label(text=f"{len(orphans)} action-line point(s) belong to no muscle", icon="INFO")
                box.operator("musclerig.remove_orphan_points", icon="TRASH")


class MUSCLERIG_PT_mapping(_Sidebar, bpy.types.Panel):
    bl_label = "BODY Mapping"
    bl_idname = "MUSCLERIG_PT_mapping"
    bl_parent_id = "MUSCLERIG_PT_main"

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.type == "ARMATURE"

    def draw(self, context):
        layout = self.layout
        settings = context.active_object.data.musclerig
        layout.operator("musclerig.map_armature", icon="AUTOMERGE_ON")
        if settings.is_body_skeleton:
            layout.label(text="BODY skeleton: " + bpy.path.basename(settings.template_path), icon="CHECKMARK")
        if len(settings.joint_map):
            layout.template_list("MUSCLERIG_UL_joint_map", "", settings, "joint_map", settings, "joint_map_index",
                                 rows=6)
            lost = lost_bones_text(context.active_object)
            if lost:
                col = layout.column(align=True)
                col.alert = True
                for i, line in enumerate(_wrap(lost, 48)):
                    col.label(text=line, icon="ERROR" if i == 0 else "BLANK1")
            missing = settings.unmapped()
            if missing:
                from ..skeleton.rigmap import UNMAPPED_COST
                col = layout.column(align=True)
                col.label(text=f"Unmapped ({len(missing)}):", icon="INFO")
                for line in _wrap(", ".join(missing), 48):
                    col.label(text=line)
                for line in _wrap(UNMAPPED_COST, 48):
                    col.label(text=line)


def lost_bones_text(arm) -> str:
    """What the mapping panel says of joints mapped to bones the armature no longer has."""
    lost = arm.data.musclerig.lost()
    if not lost:
        return ""
    return (f"armature '{arm.name}' has no bone " + ", ".join(f"'{b}' (joint {j})" for j, b in lost)
            + ": renamed or deleted; pick each joint's bone again in the list, or Map Armature to BODY")


class MUSCLERIG_PT_muscle(_Sidebar, bpy.types.Panel):
    bl_label = "Muscle"
    bl_idname = "MUSCLERIG_PT_muscle"
    bl_parent_id = "MUSCLERIG_PT_main"

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.type == "MESH" and obj.musclerig_skin.armature is None

    def draw(self, context):
        from ..muscle import params, runtime
        layout = self.layout
        obj = context.active_object
        s = obj.musclerig_muscle
        if not s.bound_vertices:
            layout.operator("musclerig.make_muscle", icon="MOD_SOFT")
            layout.operator("musclerig.add_ellipsoid_muscle", icon="MESH_UVSPHERE")
            _draw_collider(layout, obj)
            return
        row = layout.row()
        row.prop(s, "enabled")
        row.prop(s, "display", text="")
        layout.prop(s, "armature")
        message = s.error or status.ERRORS.get(obj.name, "")
        if message:
            box = message_box(layout, message, "ERROR", alert=True)
            row = box.row(align=True)
            row.operator("musclerig.retry", icon="FILE_REFRESH")
            row.operator("musclerig.rebind", icon="MOD_SOFT")
        warning = status.WARNINGS.get(obj.name, "")
        if warning:
            box = message_box(layout, warning, "INFO")
            if "moved" in warning or "Edit Mode" in warning:
                box.operator("musclerig.rebind", icon="FILE_REFRESH")
        rt = runtime.RUNTIME.get(obj.name)
        if rt is not None and rt.last_decision:
            layout.label(text=f"Solver: {rt.last_ms:.2f} ms per frame "
                              f"({DECISIONS.get(rt.last_decision, rt.last_decision)})", icon="TIME")
            if rt.status:
                layout.label(text=rt.status, icon="INFO")
        col = layout.column(align=True)
        col.label(text="Action lines")
        for i, line in enumerate(s.lines):
            box = col.box()
            if i:
                row = box.row()
                row.label(text=f"Head {i + 1}")
                row.prop(line, "drives_shape")
            if i:
                op = row.operator("musclerig.remove_from_line", text="", icon="X")
                op.item, op.line = "HEAD", i + 1
            for j, p in enumerate(line.points):
                control = 0 < j < len(line.points) - 1
                row = box.row(align=True)
                row.prop(p, "target", text="Origin" if j == 0 else (f"Control {j}" if control else "Insertion"))
                if control:
                    op = row.operator("musclerig.remove_from_line", text="", icon="X")
                    op.item, op.line, op.index = "CONTROL", i + 1, j
            box.prop(line, "tendon_origin")
            box.prop(line, "tendon_insertion")
            box.prop(line, "rotation")
            for k, w in enumerate(line.wraps):
                row = box.row(align=True)
                row.prop(w, "target", text="Wrap")
                row.prop(w, "kind", text="")
                row.prop(w, "radius", text="")
                op = row.operator("musclerig.remove_from_line", text="", icon="X")
                op.item, op.line, op.index = "WRAP", i + 1, k + 1
        row = col.row(align=True)
        row.operator("musclerig.add_control_point", icon="ADD")
        row.operator("musclerig.add_wrap_surface", icon="MESH_CYLINDER")
        row.operator("musclerig.add_head", icon="FORCE_MAGNETIC")
        col = layout.column(align=True)
        col.label(text="Parameters")
        row = col.row(align=True)
        row.menu("MUSCLERIG_MT_muscle_presets", text=bpy.types.MUSCLERIG_MT_muscle_presets.bl_label)
        row.operator("musclerig.add_muscle_preset", text="", icon="ADD")
        row.operator("musclerig.add_muscle_preset", text="", icon="REMOVE").remove_active = True
        for key, dynamic_only in params.panel_rows():  # every row of the parameter table
            row = col.row()
            row.enabled = not (dynamic_only and s.mode == "QUASI_STATIC")
            row.prop(s, key)
        _draw_contact(layout, obj)
        row = layout.row(align=True)
        row.operator("musclerig.load_mms", icon="FILEBROWSER")
        row.operator("musclerig.save_mms", icon="FILE_TICK")
        row = layout.row(align=True)
        row.prop(s, "show_action_lines")
        row.prop(s, "show_forces", text="")
        box = layout.box()
        box.prop(s, "bake_directory")
        if s.baked:
            stale = rt is not None and rt.bake_stale
            box.label(text=f"Baked {s.bake_start}-{s.bake_end}" + (" (stale: rig or parameters changed)" if stale else ""),
                      icon="ERROR" if stale else "CHECKMARK")
            row = box.row(align=True)
            if bake.is_packed(obj):
                row.label(text="Packed in the .blend", icon="PACKAGE")
                row.operator("musclerig.unpack_bakes", text="Unpack", icon="UGLYPACKAGE")
            else:
                row.operator("musclerig.pack_bakes", text="Pack", icon="PACKAGE")
            box.operator("musclerig.free_bake", icon="TRASH")
        box.operator("musclerig.bake", icon="RENDER_ANIMATION")
        row = box.row(align=True)
        row.operator("musclerig.export_bake", icon="EXPORT")
        row.operator("musclerig.swap_to_cache", icon="FILE_CACHE")
        row = layout.row(align=True)  # blend shapes for game engines (muscle/shape_keys.py)
        row.operator("musclerig.bake_shape_keys", icon="SHAPEKEY_DATA")
        row.operator("musclerig.remove_shape_keys", text="", icon="X")
        row = layout.row(align=True)
        row.operator("musclerig.restore_rest", icon="LOOP_BACK")
        row.operator("musclerig.delete_muscle", icon="TRASH")


def _draw_collider(layout, obj) -> None:
    """A mesh that is no muscle: whether muscles slide over it (muscle/contact.py)."""
    c = obj.musclerig_collider
    box = layout.box()
    box.prop(c, "enabled")
    if c.enabled:
        box.label(text="Collision Groups")
        box.row(align=True).prop(c, "groups", text="")
        message = status.WARNINGS.get(obj.name, "")
        if message.startswith("collider"):
            message_box(box, message, "ERROR", alert=True)


def _draw_contact(layout, obj) -> None:
    """A muscle's contact: its gap and friction (rows of the table, drawn with the parameters),
    its groups, whether it touches other muscles, what it excludes, and where it presses now."""
    from ..muscle import contact
    s = obj.musclerig_muscle
    box = layout.box()
    row = box.row()
    row.label(text="Contact", icon="MOD_PHYSICS")
    row.prop(s, "show_contact", text="Show", toggle=True)
    if not s.contact_thickness > 0:
        box.label(text="Off: set Contact Thickness above 0 to slide over colliders and muscles")
    box.row(align=True).prop(s, "collision_groups", text="")
    box.prop(s, "collide_muscles", text="Against Other Muscles")
    for i, e in enumerate(s.contact_exclude):
        row = box.row(align=True)
        row.prop(e, "target", text="Passes Through")
        row.operator("musclerig.contact_include", text="", icon="X").index = i
    box.operator("musclerig.contact_exclude", icon="REMOVE")
    if s.contact_thickness > 0:
        try:
            pressed = contact.report(obj)
        except Exception as exc:  # drawing must never fail; say what could not be measured
            pressed = []
            box.label(text=f"(contact figures unavailable: {exc})", icon="ERROR")
        for name, count, distance in pressed:
            text = f"{name}: {count} nodes touching" + (f", {-distance:.2f} mm overlap left" if distance < 0 else "")
            box.label(text=text, icon="DOT")
        for name, depth, count in contact.rest_overlaps(obj):
            box.label(text=f"{name}: overlaps it by {depth:.1f} mm at rest ({count} nodes), kept", icon="INFO")


# What the panel says of the last frame, per decision of the time rules (muscle/frame_cache.h).
DECISIONS = {"static": "Solved on this frame", "step": "Simulated from the frame before", "seed": "Start frame",
             "rest": "Rest shape (not simulated: play from the start frame)", "cached": "Kept frame",
             "baked": "Baked frame"}


def _wrap(text: str, width: int) -> list[str]:
    words, lines, line = text.split(), [], ""
    for w in words:
        if line and len(line) + 1 + len(w) > width:
            lines.append(line)
            line = w
        else:
            line = f"{line} {w}".strip()
    return lines + ([line] if line else [])


def message_box(layout, text: str, icon: str, alert: bool = False):
    """A box with the text wrapped to the sidebar, the icon on its first line; returned for buttons."""
    box = layout.box()
    box.alert = alert
    for k, line in enumerate(_wrap(text, 44)):
        box.label(text=line, icon=icon if k == 0 else "BLANK1")
    return box


CLASSES = (MUSCLERIG_UL_joint_map, MUSCLERIG_PT_main, MUSCLERIG_PT_mapping, MUSCLERIG_PT_muscle)

register, unregister = bpy.utils.register_classes_factory(CLASSES)
