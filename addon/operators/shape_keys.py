"""Operators of the shape keys workflow (thin wrappers over the library, muscle/shape_keys.py)."""

import math

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

from .. import native
from ..muscle import shape_keys
from ..muscle.shape_keys import ShapeKeyError


def _muscles(context) -> list:
    """The selected muscles, the active one first."""
    out = []
    for obj in [context.active_object] + list(context.selected_objects):
        if obj is not None and obj.type == "MESH" and obj.musclerig_muscle.bound_vertices and obj not in out:
            out.append(obj)
    return out


def default_dof(obj) -> str:
    """A DOF to offer for a muscle: on a BODY armature the first rotation DOF of the bone its
    insertion rides on, on another rig that bone's X axis."""
    try:
        arm, _, insertion, _ = shape_keys.spanned_bones(obj)
    except ShapeKeyError:
        return ""
    for item in arm.data.musclerig.dofs:
        if item.bone == insertion and not item.translation:
            return item.name
    return f"{insertion}:X"


class MUSCLERIG_OT_bake_shape_keys(bpy.types.Operator):
    """Store the selected muscles' quasi-static shapes over DOFs of the rig as shape keys driven by the bones"""

    bl_idname = "musclerig.bake_shape_keys"
    bl_label = "Bake Shape Keys"
    bl_options = {"REGISTER", "UNDO"}

    dofs: StringProperty(name="DOFs", description="BODY DOF names (r_elbow_flexion), or bones with their local "
                                                  "rotation axis (forearm.R:X, a minus sign for the other way), "
                                                  "separated by commas")
    samples: IntProperty(name="Samples", default=5, soft_min=2, soft_max=33,
                         description="Samples per DOF over its range (at least 2; more: closer between samples)")
    use_limits: BoolProperty(name="Use the Bone's Limits", default=True,
                             description="Sample each DOF over its bone's rotation limits (a local-space Limit "
                                         "Rotation constraint); off: over the range below")
    minimum: FloatProperty(name="Minimum", subtype="ANGLE", default=0.0, description="The range's start")
    maximum: FloatProperty(name="Maximum", subtype="ANGLE", default=math.radians(120.0), description="The range's end")
    skinning: EnumProperty(name="Skinning", default="FITTED",
                           items=[("FITTED", "Fitted", "Weights fitted to the samples: closest to the simulated "
                                                       "shapes between samples"),
                                  ("LINE", "Along the Line", "Each vertex's place along the action line: smooth "
                                                             "for motions of DOFs not baked, farther off between "
                                                             "samples")],
                           description="How the shapes mesh is weighted to its two bones")
    characters: BoolProperty(name="Bound Meshes Too", default=True,
                             description="Also bake the push on character meshes bound to these muscles (their "
                                         "live bulge key is muted)")

    @classmethod
    def poll(cls, context):
        if not native.poll_object_mode(cls, context):
            if native.available():
                cls.poll_message_set("Works in Object Mode")
            return False
        if not _muscles(context):
            cls.poll_message_set("Select a muscle: a mesh bound with Make Muscle or Add Ellipsoid Muscle")
            return False
        return True

    def invoke(self, context, event):
        if not self.dofs:
            self.dofs = default_dof(_muscles(context)[0])
        return context.window_manager.invoke_props_dialog(self)

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "dofs")
        layout.prop(self, "samples")
        layout.prop(self, "use_limits")
        row = layout.row(align=True)
        row.enabled = not self.use_limits
        row.prop(self, "minimum")
        row.prop(self, "maximum")
        layout.prop(self, "skinning")
        layout.prop(self, "characters")

    def execute(self, context):
        muscles = _muscles(context)
        dofs = shape_keys.parse_dof_list(self.dofs or default_dof(muscles[0]))
        ranges = None if self.use_limits else [(self.minimum, self.maximum)] * len(dofs)
        try:
            result = shape_keys.bake_shape_keys(context, muscles, dofs, self.samples, ranges, self.characters,
                                                self.skinning)
        except ShapeKeyError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        for message in result.warnings:
            self.report({"WARNING"}, message)
        for s in result.shapes:
            where = f" (largest at {math.degrees(s.between_at[1]):.1f} degrees of {s.between_at[0]})" \
                if s.between_at[0] else ""
            self.report({"INFO"}, f"'{s.name}': {s.keys} shape keys; between samples within "
                                  f"{s.between_mm:.2f} mm of the simulated shape{where}")
        for c in result.characters:
            self.report({"INFO"}, f"'{c.name}': {c.keys} shape keys (its live bulge key muted); between samples "
                                  f"within {c.between_mm:.2f} mm")
        return {"FINISHED"}


class MUSCLERIG_OT_remove_shape_keys(bpy.types.Operator):
    """Remove the shapes objects and baked shape keys Bake Shape Keys made for the selected objects"""

    bl_idname = "musclerig.remove_shape_keys"
    bl_label = "Remove Shape Keys"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if context.mode != "OBJECT":
            cls.poll_message_set("Works in Object Mode")
            return False
        objs = [context.active_object] + list(context.selected_objects)
        if not any(o is not None and (o.get(shape_keys.SHAPES_TAG) or o.get(shape_keys.CHARACTER_DATA) is not None
                                      or (o.type == "MESH" and o.musclerig_muscle.bound_vertices
                                          and shape_keys.shapes_object_of(o) is not None)) for o in objs):
            cls.poll_message_set("Select a muscle with baked shape keys, its shapes object or a mesh with baked keys")
            return False
        return True

    def execute(self, context):
        objs = list(dict.fromkeys(o for o in [context.active_object] + list(context.selected_objects) if o))
        done = shape_keys.remove_shape_keys(context, objs)
        self.report({"INFO"}, "removed " + (", ".join(done) if done else "nothing"))
        return {"FINISHED"}


CLASSES = (MUSCLERIG_OT_bake_shape_keys, MUSCLERIG_OT_remove_shape_keys)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
