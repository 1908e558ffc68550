"""Skin operators: thin wrappers over skin/library.py. Problems are reported with self.report
(scripts see them as RuntimeError from bpy.ops)."""

from __future__ import annotations

import bpy
from bpy.props import EnumProperty, FloatProperty, StringProperty

from .. import native, units
from ..skin import bind, library


def _armature(context, name: str):
    if name:
        return bpy.data.objects.get(name)
    obj = context.active_object
    if obj is not None and obj.type == "ARMATURE":
        return obj
    if obj is not None and obj.type == "MESH" and obj.musclerig_skin.armature is not None:
        return obj.musclerig_skin.armature
    if obj is not None and obj.parent is not None and obj.parent.type == "ARMATURE":
        return obj.parent
    return next((o for o in context.selected_objects if o.type == "ARMATURE"), None)


def _run(op, fn, *args, **kwargs):
    try:
        return fn(*args, **kwargs), True
    except library.SkinSetupError as exc:
        op.report({"ERROR"}, str(exc))
        return None, False


class ArmatureOperator:
    @classmethod
    def poll(cls, context):
        if not native.poll_object_mode(cls, context):
            if native.available():
                cls.poll_message_set("Works in Object Mode")
            return False
        if _armature(context, "") is None:
            cls.poll_message_set("Select the body's armature (or its skin)")
            return False
        return True


class MUSCLERIG_OT_make_skin(ArmatureOperator, bpy.types.Operator):
    """Cover the armature's body with a skin (thesis 5.2.3): ray-cast contours over its bones, muscles and
    volume primitives, smoothed by B-spline patches, regenerated every frame"""

    bl_idname = "musclerig.make_skin"
    bl_label = "Make Skin"
    bl_options = {"REGISTER", "UNDO"}
    armature: StringProperty(name="Armature", description="The armature to cover (empty: the active one)")
    name: StringProperty(name="Name", default="Skin", description="The skin object's name")

    def execute(self, context):
        arm = _armature(context, self.armature)
        obj, ok = _run(self, library.make_skin, context, arm, self.name)
        if not ok:
            return {"CANCELLED"}
        for o in context.selected_objects:
            o.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        context.scene.frame_set(context.scene.frame_current)
        return {"FINISHED"}


class MUSCLERIG_OT_rebuild_skin(bpy.types.Operator):
    """Give the skin's mesh the topology of its settings (after changing rays, sections or tessellation)"""

    bl_idname = "musclerig.rebuild_skin"
    bl_label = "Rebuild Skin"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if not native.poll_object_mode(cls, context):
            return False
        if obj is None or obj.type != "MESH" or obj.musclerig_skin.armature is None:
            cls.poll_message_set("Select a skin made with Make Skin")
            return False
        return True

    def execute(self, context):
        obj = context.active_object
        _, ok = _run(self, library.rebuild_mesh, obj, context.scene)
        if not ok:
            return {"CANCELLED"}
        obj.musclerig_skin.error = ""
        context.scene.frame_set(context.scene.frame_current)
        return {"FINISHED"}


class MUSCLERIG_OT_add_body_primitives(ArmatureOperator, bpy.types.Operator):
    """Cover the skeleton with a default set of volume primitives (torso, head, limbs; metaballs on their
    bones, in their skin groups), sized to the body: a skin appears over them at once"""

    bl_idname = "musclerig.add_body_primitives"
    bl_label = "Add Body Primitives"
    bl_options = {"REGISTER", "UNDO"}
    armature: StringProperty(name="Armature", description="The body (empty: the active armature)")

    def execute(self, context):
        arm = _armature(context, self.armature)
        made, ok = _run(self, library.add_body_primitives, context, arm)
        if not ok:
            return {"CANCELLED"}
        self.report({"INFO"}, f"{len(made)} primitives on '{arm.name}'")
        context.scene.frame_set(context.scene.frame_current)
        return {"FINISHED"}


class MUSCLERIG_OT_add_primitive(ArmatureOperator, bpy.types.Operator):
    """Add a volume primitive (a metaball ellipsoid) on a bone at the 3D cursor, in the bone's skin group"""

    bl_idname = "musclerig.add_primitive"
    bl_label = "Add Primitive"
    bl_options = {"REGISTER", "UNDO"}
    armature: StringProperty(name="Armature", description="The body (empty: the active armature)")
    bone: StringProperty(name="Bone", description="The bone it rides on (empty: the active bone)")
    radius: FloatProperty(name="Radius", default=0.04, min=1e-6, unit="LENGTH",
                          description="Its semi-axes to start with (edit the element to shape it)")
    kind: EnumProperty(name="Kind", items=[("METABALL", "Metaball", "Blends with the others its contours sample"),
                                           ("ELLIPSOID", "Ellipsoid", "Does not blend")], default="METABALL",
                       description="Blendable or not")
    name: StringProperty(name="Name", default="Primitive", description="The new object's name")

    def execute(self, context):
        arm = _armature(context, self.armature)
        bone = self.bone or (arm.data.bones.active.name if arm.data.bones.active else "")
        if not bone:
            self.report({"ERROR"}, f"armature '{arm.name}': choose the bone the primitive rides on")
            return {"CANCELLED"}
        radius = self.radius if self.properties.is_property_set("radius") else 40.0 / units.mm_per_unit(context.scene)
        _, ok = _run(self, library.add_primitive, context, arm, bone, context.scene.cursor.location.copy(), radius,
                     self.kind, self.name)
        return {"FINISHED"} if ok else {"CANCELLED"}

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self)

    def draw(self, context):
        arm = _armature(context, self.armature)
        if arm is not None:
            self.layout.prop_search(self, "bone", arm.data, "bones")
        self.layout.prop(self, "radius")
        self.layout.prop(self, "kind")
        self.layout.prop(self, "name")


def _active_primitive(context):
    obj = context.active_object
    return obj if obj is not None and obj.type == "META" and obj.musclerig_primitive.is_primitive else None


class PrimitiveOperator:
    @classmethod
    def poll(cls, context):
        if not native.poll_object_mode(cls, context):
            return False
        if _active_primitive(context) is None:
            cls.poll_message_set("Select a skin primitive (a metaball added by MuscleRig)")
            return False
        return True


class MUSCLERIG_OT_set_primitive_reference(PrimitiveOperator, bpy.types.Operator):
    """Make the primitive deformable by a BODY DOF: its bone, axis and limits (then set its three states)"""

    bl_idname = "musclerig.set_primitive_reference"
    bl_label = "Set Reference DOF"
    bl_options = {"REGISTER", "UNDO"}
    dof: StringProperty(name="DOF", description="The BODY DOF whose angle shapes the primitive (e.g. r_elbow_flexion)")

    def execute(self, context):
        obj = _active_primitive(context)
        _, ok = _run(self, library.set_reference_dof, obj, obj.parent, self.dof)
        return {"FINISHED"} if ok else {"CANCELLED"}

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self)

    def draw(self, context):
        obj = _active_primitive(context)
        if obj is not None and obj.parent is not None and obj.parent.type == "ARMATURE":
            self.layout.prop_search(self, "dof", obj.parent.data.musclerig, "dofs")
        else:
            self.layout.prop(self, "dof")


class MUSCLERIG_OT_set_primitive_state(PrimitiveOperator, bpy.types.Operator):
    """Take the element as it is now as the primitive's shape at the reference DOF's minimum, default or
    maximum (pose the DOF there first; its angle is read from the pose)"""

    bl_idname = "musclerig.set_primitive_state"
    bl_label = "Set State"
    bl_options = {"REGISTER", "UNDO"}
    state: EnumProperty(name="State", items=[("MIN", "Minimum", ""), ("DEFAULT", "Default", ""),
                                             ("MAX", "Maximum", "")], default="DEFAULT",
                        description="Which of the three states this is")

    def execute(self, context):
        obj = _active_primitive(context)
        _, ok = _run(self, library.set_state, obj, obj.parent, self.state)
        return {"FINISHED"} if ok else {"CANCELLED"}


class BoundMeshOperator:
    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if not native.poll_object_mode(cls, context):
            return False
        if obj is None or obj.type != "MESH":
            cls.poll_message_set("Select the character mesh (a mesh its armature deforms)")
            return False
        return True


class MUSCLERIG_OT_bind_to_muscles(BoundMeshOperator, bpy.types.Operator):
    """Push this character mesh out where the muscles of its armature bulge: a shape key under its
    Armature modifier, rewritten every frame (weights and modifiers untouched)"""

    bl_idname = "musclerig.bind_to_muscles"
    bl_label = "Bind to Muscles"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        obj = context.active_object
        try:
            names = bind.bind(context, obj)
        except bind.BindError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        anchored = ""
        from ..skin import bound_stage
        try:
            rt = bound_stage.runtime_for(obj, context.scene)
            anchored = f"; {rt.binding.anchored_count} of {rt.binding.vertex_count} vertices within reach"
        except bound_stage.BoundError as exc:
            self.report({"WARNING"}, str(exc))
        for w in bind.setup_warnings(obj):
            self.report({"WARNING"}, w)
        context.scene.frame_set(context.scene.frame_current)
        self.report({"INFO"}, f"'{obj.name}' bound to {len(names)} muscles{anchored}")
        return {"FINISHED"}


class MUSCLERIG_OT_unbind_from_muscles(BoundMeshOperator, bpy.types.Operator):
    """Remove the muscles' push from this mesh: its bulge shape key goes, the mesh is as it was"""

    bl_idname = "musclerig.unbind_from_muscles"
    bl_label = "Unbind from Muscles"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if not super().poll(context):
            return False
        if not context.active_object.musclerig_bound.enabled:
            cls.poll_message_set("This mesh is not bound to muscles")
            return False
        return True

    def execute(self, context):
        for w in bind.unbind(context.active_object):
            self.report({"WARNING"}, w)
        return {"FINISHED"}


class BoundOnlyOperator(BoundMeshOperator):
    @classmethod
    def poll(cls, context):
        if not super().poll(context):
            return False
        if not context.active_object.musclerig_bound.enabled:
            cls.poll_message_set("This mesh is not bound to muscles")
            return False
        return True


class MUSCLERIG_OT_bake_fat(BoundOnlyOperator, bpy.types.Operator):
    """Play the scene's range and keep the fat layer's jiggle in this mesh, so that scrubbing,
    reopening and rendering show exactly the played frames"""

    bl_idname = "musclerig.bake_fat"
    bl_label = "Bake Fat"

    def execute(self, context):
        obj = context.active_object
        wm = context.window_manager
        total = context.scene.frame_end - context.scene.frame_start + 1
        if wm is not None:
            wm.progress_begin(0, total)
        try:
            n = bind.bake_fat(obj, context.scene, progress=(lambda i, t: wm.progress_update(i)) if wm else None)
        except bind.BindError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        finally:
            if wm is not None:
                wm.progress_end()
        self.report({"INFO"}, f"'{obj.name}': the fat's jiggle baked over {n} frames")
        return {"FINISHED"}


class MUSCLERIG_OT_free_fat_bake(BoundOnlyOperator, bpy.types.Operator):
    """Remove this mesh's fat bake: its jiggle is simulated again from the start frame"""

    bl_idname = "musclerig.free_fat_bake"
    bl_label = "Free Fat Bake"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        if not bind.free_fat_bake(context.active_object):
            self.report({"INFO"}, f"'{context.active_object.name}' has no fat bake")
        return {"FINISHED"}


CLASSES = (MUSCLERIG_OT_bind_to_muscles, MUSCLERIG_OT_unbind_from_muscles, MUSCLERIG_OT_bake_fat,
           MUSCLERIG_OT_free_fat_bake, MUSCLERIG_OT_make_skin, MUSCLERIG_OT_rebuild_skin, MUSCLERIG_OT_add_body_primitives,
           MUSCLERIG_OT_add_primitive, MUSCLERIG_OT_set_primitive_reference, MUSCLERIG_OT_set_primitive_state)


def register():
    for c in CLASSES:
        bpy.utils.register_class(c)


def unregister():
    for c in reversed(CLASSES):
        bpy.utils.unregister_class(c)
