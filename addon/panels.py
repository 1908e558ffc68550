"""The MuscleRig sidebar tab in the 3D viewport."""

import bpy

from . import native


class MUSCLERIG_UL_joint_map(bpy.types.UIList):
    def draw_item(self, context, layout, data, item, icon, active_data, active_property, index):
        obj = context.active_object
        row = layout.row(align=True)
        row.label(text=item.name, icon="BONE_DATA" if item.bone else "ERROR")
        row.prop_search(item, "bone", obj.data, "bones", text="")


class MUSCLERIG_PT_main(bpy.types.Panel):
    bl_label = "MuscleRig"
    bl_idname = "MUSCLERIG_PT_main"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "MuscleRig"

    def draw(self, context):
        layout = self.layout
        if not native.available():
            box = layout.box()
            box.alert = True
            box.label(text="Native module not loaded", icon="ERROR")
            for line in _wrap(native.problem(), 48):
                box.label(text=line)
        layout.operator("musclerig.add_body_skeleton", icon="ARMATURE_DATA")


class MUSCLERIG_PT_mapping(bpy.types.Panel):
    bl_label = "BODY Mapping"
    bl_idname = "MUSCLERIG_PT_mapping"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "MuscleRig"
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
            missing = settings.unmapped()
            if missing:
                col = layout.column(align=True)
                col.label(text=f"Unmapped ({len(missing)}):", icon="INFO")
                for line in _wrap(", ".join(missing), 48):
                    col.label(text=line)


def _wrap(text: str, width: int) -> list[str]:
    words, lines, line = text.split(), [], ""
    for w in words:
        if line and len(line) + 1 + len(w) > width:
            lines.append(line)
            line = w
        else:
            line = f"{line} {w}".strip()
    return lines + ([line] if line else [])


CLASSES = (MUSCLERIG_UL_joint_map, MUSCLERIG_PT_main, MUSCLERIG_PT_mapping)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
