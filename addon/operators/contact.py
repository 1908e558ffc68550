"""Contact operators (muscle/contact.py): mark colliders, and a muscle's exclusion list."""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, IntProperty

from ..muscle import contact
from .muscles import MuscleOperator, active_muscle


class MUSCLERIG_OT_mark_colliders(bpy.types.Operator):
    """Mark the selected meshes as colliders muscles slide over (or unmark them)"""
    bl_idname = "musclerig.mark_colliders"
    bl_label = "Mark as Colliders"
    bl_options = {"REGISTER", "UNDO"}

    on: BoolProperty(name="Collider", default=True, description="Mark them (off: unmark them)")

    @classmethod
    def poll(cls, context):
        if not any(o.type == "MESH" and not o.musclerig_muscle.enabled for o in context.selected_objects):
            cls.poll_message_set("Select meshes that are not muscles (bones, or closed meshes of your own)")
            return False
        return True

    def execute(self, context):
        names = contact.mark_colliders(context.selected_objects, self.on)
        self.report({"INFO"}, f"{'marked' if self.on else 'unmarked'} {len(names)} collider(s)"
                              + (f": {', '.join(names)}" if names else ""))
        return {"FINISHED"}


class MUSCLERIG_OT_contact_exclude(MuscleOperator, bpy.types.Operator):
    """The active muscle passes through the other selected colliders and muscles (no contact with them)"""
    bl_idname = "musclerig.contact_exclude"
    bl_label = "Exclude Selected"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        muscle = active_muscle(context)
        added = contact.exclude(muscle, [o for o in context.selected_objects if o is not muscle])
        if not added:
            self.report({"WARNING"}, "select colliders or muscles besides the active muscle to exclude them")
            return {"CANCELLED"}
        self.report({"INFO"}, f"muscle '{muscle.name}' no longer touches {', '.join(added)}")
        return {"FINISHED"}


class MUSCLERIG_OT_contact_include(MuscleOperator, bpy.types.Operator):
    """Remove this body from the muscle's exclusion list: they touch again"""
    bl_idname = "musclerig.contact_include"
    bl_label = "Touch Again"
    bl_options = {"REGISTER", "UNDO"}

    index: IntProperty(name="Index", min=0, description="The entry of the exclusion list, from 0")

    def execute(self, context):
        try:
            contact.include(active_muscle(context), self.index)
        except IndexError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        return {"FINISHED"}


CLASSES = (MUSCLERIG_OT_mark_colliders, MUSCLERIG_OT_contact_exclude, MUSCLERIG_OT_contact_include)

register, unregister = bpy.utils.register_classes_factory(CLASSES)
