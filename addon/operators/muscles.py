"""Muscle operators: thin wrappers over muscle/binding.py and muscle/bake.py. Every operator
reports problems with self.report (scripts see them as RuntimeError from bpy.ops)."""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, IntProperty, StringProperty
from mathutils import Vector

from musclerig.naming import file_stem

from .. import native, units
from ..muscle import bake, binding, mirror, params, runtime
from ..muscle.runtime import MuscleError


def active_muscle(context):
    obj = context.active_object
    return obj if obj is not None and obj.type == "MESH" and obj.musclerig_muscle.bound_vertices else None


class MuscleOperator:
    """Operators on the active muscle: available when it is one and the native core is loaded
    (a disabled button says which is missing)."""

    @classmethod
    def poll(cls, context):
        if not native.poll_object_mode(cls, context):
            if native.available():
                cls.poll_message_set("Works in Object Mode")
            return False
        if active_muscle(context) is None:
            cls.poll_message_set("Select a muscle: a mesh bound with Make Muscle or Add Ellipsoid Muscle")
            return False
        return True


def _scene_length(op, name: str, context, metres: float) -> float:
    """A length property's value, or when the caller left it unset its default for this scene's
    unit scale (the default `metres` in Blender units at 1 unit = 1 m)."""
    if op.properties.is_property_set(name):
        return getattr(op, name)
    return metres * 1000.0 / units.mm_per_unit(context.scene)


def _guess_armature(context, name: str):
    if name:
        return bpy.data.objects.get(name)
    return next((o for o in context.selected_objects if o.type == "ARMATURE"), None)


def _draw_bones(layout, op, context, arm, *names):
    """The operator's bone fields, searched in the armature's bones."""
    for n in names:
        if arm is not None and arm.type == "ARMATURE":
            layout.prop_search(op, n, arm.data, "bones")
        else:
            layout.prop(op, n)


def _first_bone(obj, line: int) -> str:
    """The bone a line's origin rides on: the default for points added to it."""
    s = obj.musclerig_muscle if obj is not None else None
    if s is None or not 1 <= line <= len(s.lines) or not len(s.lines[line - 1].points):
        return ""
    target = s.lines[line - 1].points[0].target
    return target.parent_bone if target is not None and target.parent_type == "BONE" else ""


def _run(op, fn, *args, **kwargs):
    """Runs a library call; reports its MuscleError (or a native error) and cancels on failure."""
    try:
        return fn(*args, **kwargs), True
    except (MuscleError, native.native.MuscleRigError) as exc:
        op.report({"ERROR"}, str(exc))
        return None, False


class MUSCLERIG_OT_make_muscle(bpy.types.Operator):
    """Make the active mesh a simulated muscle whose ends follow two bones of an armature"""

    bl_idname = "musclerig.make_muscle"
    bl_label = "Make Muscle"
    bl_options = {"REGISTER", "UNDO"}

    armature: StringProperty(name="Armature", description="Armature object (empty: the first selected armature)")
    origin_bone: StringProperty(name="Origin Bone", description="Bone the muscle's origin end is fixed to")
    insertion_bone: StringProperty(name="Insertion Bone", description="Bone the muscle's insertion end is fixed to")

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if not native.poll_object_mode(cls, context):
            return False
        if obj is None or obj.type != "MESH":
            cls.poll_message_set("Select the closed mesh to make a muscle of")
            return False
        return True

    def invoke(self, context, event):
        arm = _guess_armature(context, self.armature)
        if arm is not None and not self.armature:
            self.armature = arm.name
        return context.window_manager.invoke_props_dialog(self)

    def draw(self, context):
        self.layout.prop_search(self, "armature", context.scene, "objects")
        _draw_bones(self.layout, self, context, bpy.data.objects.get(self.armature), "origin_bone", "insertion_bone")

    def execute(self, context):
        obj = context.active_object
        arm, ok = _run(self, binding.find_armature, context, self.armature)
        if ok:
            _, ok = _run(self, binding.make_muscle, context, obj, arm, self.origin_bone, self.insertion_bone)
        if not ok:
            return {"CANCELLED"}
        self.report({"INFO"}, f"'{obj.name}' is a muscle from '{self.origin_bone}' to '{self.insertion_bone}'")
        return {"FINISHED"}


class MUSCLERIG_OT_add_ellipsoid_muscle(bpy.types.Operator):
    """Add an ellipsoid muscle (thesis 4.4.2) from one bone to another, ready to simulate"""

    bl_idname = "musclerig.add_ellipsoid_muscle"
    bl_label = "Add Ellipsoid Muscle"
    bl_options = {"REGISTER", "UNDO"}

    armature: StringProperty(name="Armature", description="Armature object (empty: the first selected armature)")
    origin_bone: StringProperty(name="Origin Bone", description="Bone the origin end is fixed to")
    insertion_bone: StringProperty(name="Insertion Bone", description="Bone the insertion end is fixed to")
    origin_along: FloatProperty(name="Origin Along Bone", default=0.15, min=0.0, max=1.0,
                                description="Where on the origin bone the muscle starts (0 head, 1 tail)")
    insertion_along: FloatProperty(name="Insertion Along Bone", default=0.2, min=0.0, max=1.0,
                                   description="Where on the insertion bone the muscle ends (0 head, 1 tail)")
    radius: FloatProperty(name="Radius", default=0.025, min=1e-4, soft_max=1.0, unit="LENGTH",
                          description="Radius of the ellipsoid's belly")
    offset: FloatProperty(name="Offset", default=0.0, soft_min=-1.0, soft_max=1.0, unit="LENGTH",
                          description="Moves the muscle off the bones, along the origin bone's Z axis")
    name: StringProperty(name="Name", default="Muscle", description="Name of the new muscle object")

    @classmethod
    def poll(cls, context):
        return native.poll_object_mode(cls, context)

    def invoke(self, context, event):
        arm = _guess_armature(context, self.armature)
        if arm is not None and not self.armature:
            self.armature = arm.name
        if not self.properties.is_property_set("radius"):
            self.radius = _scene_length(self, "radius", context, 0.025)
        return context.window_manager.invoke_props_dialog(self)

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "name")
        layout.prop_search(self, "armature", context.scene, "objects")
        _draw_bones(layout, self, context, bpy.data.objects.get(self.armature), "origin_bone", "insertion_bone")
        for n in ("origin_along", "insertion_along", "radius", "offset"):
            layout.prop(self, n)

    def execute(self, context):
        arm, ok = _run(self, binding.find_armature, context, self.armature)
        if ok:
            obj, ok = _run(self, binding.add_ellipsoid_muscle, context, arm, self.origin_bone, self.insertion_bone,
                           _scene_length(self, "radius", context, 0.025), self.origin_along, self.insertion_along,
                           self.offset, self.name, posed=True)  # evaluated before execute (bpy.ops, the UI)
        if not ok:
            return {"CANCELLED"}
        for o in context.selected_objects:
            o.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        return {"FINISHED"}


class MUSCLERIG_OT_add_control_point(MuscleOperator, bpy.types.Operator):
    """Add a control point to one of the active muscle's action lines, fixed to a bone, before the insertion"""

    bl_idname = "musclerig.add_control_point"
    bl_label = "Add Control Point"
    bl_options = {"REGISTER", "UNDO"}

    bone: StringProperty(name="Bone", description="Bone the control point is fixed to")
    line: IntProperty(name="Action Line", default=1, min=1, description="1: the first line, 2: the second head, ...")
    location: FloatVectorProperty(name="Location", size=3, subtype="TRANSLATION",
                                  description="World position (default: midway along the line)")
    use_location: BoolProperty(name="Use Location", default=False, description="Place it at Location instead of midway")

    def invoke(self, context, event):
        if not self.bone:
            self.bone = _first_bone(context.active_object, self.line)
        return context.window_manager.invoke_props_dialog(self)

    def draw(self, context):
        _draw_bones(self.layout, self, context, context.active_object.musclerig_muscle.armature, "bone")
        for n in ("line", "use_location", "location"):
            self.layout.prop(self, n)

    def execute(self, context):
        _, ok = _run(self, binding.add_control_point, context, context.active_object, self.bone, self.line,
                     Vector(self.location) if self.use_location else None)
        return {"FINISHED"} if ok else {"CANCELLED"}


class MUSCLERIG_OT_add_wrap_surface(MuscleOperator, bpy.types.Operator):
    """Add a wrap surface (an empty on a bone) that one of the active muscle's action lines wraps around"""

    bl_idname = "musclerig.add_wrap_surface"
    bl_label = "Add Wrap Surface"
    bl_options = {"REGISTER", "UNDO"}

    bone: StringProperty(name="Bone", description="Bone the surface is fixed to")
    kind: EnumProperty(name="Kind", items=[("CYLINDER", "Cylinder", "Around its local Z axis"),
                                           ("SPHERE", "Sphere", "")], description="The surface's shape")
    radius: FloatProperty(name="Radius", default=0.015, min=1e-6, soft_max=1.0, unit="LENGTH",
                          description="Radius of the cylinder or sphere")
    location: FloatVectorProperty(name="Location", size=3, subtype="TRANSLATION",
                                  description="World position of the centre (default: midway along the line)")
    use_location: BoolProperty(name="Use Location", default=False,
                               description="Place it at Location instead of midway along the line")
    axis: FloatVectorProperty(name="Axis", size=3, default=(1.0, 0.0, 0.0),
                              description="World direction of a cylinder's axis")
    line: IntProperty(name="Action Line", default=1, min=1, description="1: the first line, 2: the second head, ...")

    def invoke(self, context, event):
        if not self.bone:
            self.bone = _first_bone(context.active_object, self.line)
        if not self.properties.is_property_set("radius"):
            self.radius = _scene_length(self, "radius", context, 0.015)
        return context.window_manager.invoke_props_dialog(self)

    def draw(self, context):
        _draw_bones(self.layout, self, context, context.active_object.musclerig_muscle.armature, "bone")
        for n in ("kind", "radius", "line", "use_location", "location", "axis"):
            self.layout.prop(self, n)

    def execute(self, context):
        obj = context.active_object
        where = Vector(self.location) if self.use_location or self.properties.is_property_set("location") else None
        _, ok = _run(self, binding.add_wrap_surface, context, obj, self.bone, self.kind,
                     _scene_length(self, "radius", context, 0.015), where, self.axis, self.line)
        return {"FINISHED"} if ok else {"CANCELLED"}


class MUSCLERIG_OT_add_head(MuscleOperator, bpy.types.Operator):
    """Add a head: another action line from a bone to a bone. With Moves the Shape, the belly follows
    the mean of the heads. Add heads with the rig in its rest pose (their rest is where they are made)"""

    bl_idname = "musclerig.add_head"
    bl_label = "Add Head"
    bl_options = {"REGISTER", "UNDO"}

    origin_bone: StringProperty(name="Origin Bone", description="Default: the first line's origin bone")
    insertion_bone: StringProperty(name="Insertion Bone", description="Default: the first line's insertion bone")
    origin: FloatVectorProperty(name="Origin", size=3, subtype="TRANSLATION",
                                description="World position (default: the first line's origin)")
    insertion: FloatVectorProperty(name="Insertion", size=3, subtype="TRANSLATION",
                                   description="World position (default: the first line's insertion)")
    use_location: BoolProperty(name="Use Locations", default=False, description="Place the head at Origin and Insertion")
    drives_shape: BoolProperty(name="Moves the Shape", default=True,
                               description="The belly follows the mean of this head and the others that move it")

    def execute(self, context):
        where = (self.origin, self.insertion) if self.use_location else (None, None)
        _, ok = _run(self, binding.add_head, context, context.active_object, self.origin_bone, self.insertion_bone,
                     *where, self.drives_shape)
        return {"FINISHED"} if ok else {"CANCELLED"}


class MUSCLERIG_OT_bake(MuscleOperator, bpy.types.Operator):
    """Simulate the frame range for the selected muscles and store it next to the .blend; renders use it"""

    bl_idname = "musclerig.bake"
    bl_label = "Bake Muscle"

    frame_start: IntProperty(name="Start", default=-1, description="-1: the scene's start")
    frame_end: IntProperty(name="End", default=-1, description="-1: the scene's end")

    def execute(self, context):
        scene = context.scene
        start = scene.frame_start if self.frame_start < 0 else self.frame_start
        end = scene.frame_end if self.frame_end < 0 else self.frame_end
        current = scene.frame_current
        wm = context.window_manager
        targets = [o for o in runtime.muscle_objects(scene) if o.select_get() or o == context.active_object]
        wm.progress_begin(0, max(1, end - start + 1))
        try:
            result, ok = _run(self, bake.bake, targets, scene, start, end,
                              progress=lambda i, n: wm.progress_update(i))
        finally:
            wm.progress_end()
            scene.frame_set(current)
        if not ok:
            return {"CANCELLED"}
        written, failed = result
        for name, message in failed.items():
            self.report({"ERROR"}, message)
        self.report({"INFO"}, f"baked {len(written)} muscle(s), frames {start}-{end}")
        return {"FINISHED"} if not failed else {"CANCELLED"}


class MUSCLERIG_OT_free_bake(MuscleOperator, bpy.types.Operator):
    """Free the active muscle's bake: it is simulated live again (asks first; Undo brings the bake back)"""

    bl_idname = "musclerig.free_bake"
    bl_label = "Free Bake"
    bl_options = {"REGISTER", "UNDO"}

    def invoke(self, context, event):
        obj = active_muscle(context)
        return context.window_manager.invoke_confirm(
            self, event, title="Free Bake",
            message=f"Free the bake of '{obj.name}'? It is simulated live again; Undo brings the bake back",
            confirm_text="Free Bake", icon="WARNING")

    def execute(self, context):
        obj = active_muscle(context)
        bake.free_bake(obj)  # sets the file aside where Undo finds it again (muscle/bake.py)
        self.report({"INFO"}, f"freed the bake of '{obj.name}': it is simulated live; Undo brings the bake back")
        return {"FINISHED"}


class MUSCLERIG_OT_retry(MuscleOperator, bpy.types.Operator):
    """Clear the muscle's error and simulate again"""

    bl_idname = "musclerig.retry"
    bl_label = "Retry"

    def execute(self, context):
        obj = active_muscle(context)
        obj.musclerig_muscle.error = ""
        runtime.params_changed(obj)
        return {"FINISHED"}


class MUSCLERIG_OT_restore_rest(MuscleOperator, bpy.types.Operator):
    """Write the bound rest shape (the sculpt) back into the mesh"""

    bl_idname = "musclerig.restore_rest"
    bl_label = "Restore Rest Shape"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        _, ok = _run(self, runtime.restore_rest, active_muscle(context))
        return {"FINISHED"} if ok else {"CANCELLED"}


class MUSCLERIG_OT_load_mms(MuscleOperator, bpy.types.Operator):
    """Load the muscle's parameters from a .mms file"""

    bl_idname = "musclerig.load_mms"
    bl_label = "Load .mms"
    bl_options = {"REGISTER", "UNDO"}

    filepath: StringProperty(subtype="FILE_PATH", description="The .mms file")
    filter_glob: StringProperty(default="*.mms", options={"HIDDEN"})

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        p, ok = _run(self, native.native.read_mms, bpy.path.abspath(self.filepath))
        if ok:
            params.from_native(active_muscle(context).musclerig_muscle, p, units.mm_per_unit(context.scene), skip=())
        return {"FINISHED"} if ok else {"CANCELLED"}


class MUSCLERIG_OT_save_mms(MuscleOperator, bpy.types.Operator):
    """Save the muscle's parameters as a .mms file"""

    bl_idname = "musclerig.save_mms"
    bl_label = "Save .mms"

    filepath: StringProperty(subtype="FILE_PATH", description="Where to write the .mms file")
    filter_glob: StringProperty(default="*.mms", options={"HIDDEN"})

    def invoke(self, context, event):
        self.filepath = file_stem(active_muscle(context).name) + ".mms"
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        obj = active_muscle(context)
        p = params.to_native(obj.musclerig_muscle, units.mm_per_unit(context.scene))
        p.mesh_file = file_stem(obj.name) + ".obj"  # one to one: 'biceps.R' and 'biceps_R' differ
        try:
            with open(bpy.path.abspath(self.filepath), "w", encoding="utf-8") as f:
                f.write(p.to_text())
        except OSError as exc:
            self.report({"ERROR"}, f"{self.filepath}: {exc.strerror}")
            return {"CANCELLED"}
        return {"FINISHED"}


class MUSCLERIG_OT_remove_from_line(MuscleOperator, bpy.types.Operator):
    """Remove a control point, a wrap surface or a head (with the empties MuscleRig made for it)"""

    bl_idname = "musclerig.remove_from_line"
    bl_label = "Remove"
    bl_options = {"REGISTER", "UNDO"}

    item: EnumProperty(name="Item", items=[("CONTROL", "Control Point", ""), ("WRAP", "Wrap Surface", ""),
                                           ("HEAD", "Head", "The whole action line")],
                       description="What to remove")
    line: IntProperty(name="Action Line", default=1, min=1, description="1: the first line, 2: the second head, ...")
    index: IntProperty(name="Index", default=1, min=1, description="Which control point or wrap surface, from 1")

    def execute(self, context):
        obj = active_muscle(context)
        fn = {"CONTROL": lambda: binding.remove_control_point(obj, self.line, self.index),
              "WRAP": lambda: binding.remove_wrap_surface(obj, self.line, self.index),
              "HEAD": lambda: binding.remove_head(obj, self.line)}[self.item]
        _, ok = _run(self, fn)
        return {"FINISHED"} if ok else {"CANCELLED"}


class MUSCLERIG_OT_rebind(MuscleOperator, bpy.types.Operator):
    """Make the mesh as it is now the muscle's rest shape, with the rig's current pose as the rest
    (after editing the sculpt, or moving the muscle)"""

    bl_idname = "musclerig.rebind"
    bl_label = "Rebind"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        obj = active_muscle(context)
        _, ok = _run(self, binding.rebind, context, obj)
        if ok:
            self.report({"INFO"}, f"'{obj.name}' rebound: its rest shape on its lines as they are now")
        return {"FINISHED"} if ok else {"CANCELLED"}


class MUSCLERIG_OT_delete_muscle(MuscleOperator, bpy.types.Operator):
    """Delete the active muscle object with the action-line points and wrap surfaces MuscleRig made for it"""

    bl_idname = "musclerig.delete_muscle"
    bl_label = "Delete Muscle"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        obj = active_muscle(context)
        name = obj.name
        n = binding.delete_muscle(obj)
        self.report({"INFO"}, f"deleted muscle '{name}' and its {n} point(s)")
        return {"FINISHED"}


class MUSCLERIG_OT_remove_orphan_points(bpy.types.Operator):
    """Remove the action-line points and wrap surfaces of muscles that were deleted or made again"""

    bl_idname = "musclerig.remove_orphan_points"
    bl_label = "Remove Orphan Points"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if context.mode != "OBJECT":
            cls.poll_message_set("Works in Object Mode")
            return False
        return True

    def execute(self, context):
        n = binding.remove_points(binding.orphan_points(context.scene))
        self.report({"INFO"}, f"removed {n} point(s) that belonged to no muscle")
        return {"FINISHED"}


class MUSCLERIG_OT_mirror_muscle(MuscleOperator, bpy.types.Operator):
    """Make each selected muscle's twin on the rig's other side: its points, heads, control points
    and wraps mirrored onto the mirrored bones, its shape mirrored, its settings copied (rig in its
    rest pose)"""

    bl_idname = "musclerig.mirror_muscle"
    bl_label = "Mirror Muscle"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        targets = [o for o in context.selected_objects if o.type == "MESH" and o.musclerig_muscle.enabled]
        active = active_muscle(context)
        if active is not None and active not in targets:
            targets.append(active)
        made = []
        before = mirror.snapshot()
        for obj in targets:
            try:
                made.append(mirror.mirror_muscle(context, obj).name)
            except MuscleError as exc:
                mirror.roll_back(before)  # the twins already made go too: all or nothing
                self.report({"ERROR"}, str(exc) + (f" (nothing was mirrored: {', '.join(made)} removed again)"
                                                   if made else ""))
                return {"CANCELLED"}
        self.report({"INFO"}, f"mirrored {len(made)} muscle(s): {', '.join(made)}")
        return {"FINISHED"}


CLASSES = (MUSCLERIG_OT_mirror_muscle, MUSCLERIG_OT_make_muscle, MUSCLERIG_OT_add_ellipsoid_muscle, MUSCLERIG_OT_add_control_point,
           MUSCLERIG_OT_add_wrap_surface, MUSCLERIG_OT_add_head, MUSCLERIG_OT_bake, MUSCLERIG_OT_free_bake,
           MUSCLERIG_OT_retry, MUSCLERIG_OT_restore_rest, MUSCLERIG_OT_load_mms, MUSCLERIG_OT_save_mms,
           MUSCLERIG_OT_rebind, MUSCLERIG_OT_delete_muscle, MUSCLERIG_OT_remove_orphan_points,
           MUSCLERIG_OT_remove_from_line)

register, unregister = bpy.utils.register_classes_factory(CLASSES)
