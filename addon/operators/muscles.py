"""Creating, editing and baking muscles. Every operator reports problems with self.report."""

from __future__ import annotations

import numpy as np

import bpy
from bpy.props import EnumProperty, FloatProperty, IntProperty, StringProperty
from mathutils import Matrix, Vector

from .. import native, simulation

MM = simulation.MM


def _armature_items(self, context):
    return [(o.name, o.name, "") for o in context.scene.objects if o.type == "ARMATURE"] or [("", "(none)", "")]


def _mesh_world_mm(obj):
    n = len(obj.data.vertices)
    co = np.empty(3 * n, dtype=np.float32)
    obj.data.vertices.foreach_get("co", co)
    m = np.array(obj.matrix_world, dtype=np.float64)
    local = co.reshape(n, 3).astype(np.float64)
    return (local @ m[:3, :3].T + m[:3, 3]) * MM, co


def _bone_error(arm, bone_name: str) -> str:
    if arm is None or arm.type != "ARMATURE":
        return "choose an armature"
    if bone_name not in arm.data.bones:
        return f"armature '{arm.name}' has no bone '{bone_name}'"
    return ""


def _point_empty(context, name: str, arm, bone: str, world: Vector) -> bpy.types.Object:
    empty = bpy.data.objects.new(name, None)
    empty.empty_display_type = "SPHERE"
    empty.empty_display_size = 0.01
    context.collection.objects.link(empty)
    empty.parent = arm
    empty.parent_type = "BONE"
    empty.parent_bone = bone
    context.view_layer.update()
    empty.matrix_world = Matrix.Translation(world)
    return empty


def make_muscle(context, obj, arm, origin_bone: str, insertion_bone: str, origin=None, insertion=None):
    """Binds `obj`'s mesh as a muscle on the line origin -> insertion (world metres; default: the
    mesh's principal axis end to end), its ends fixed to the two bones. Returns an error or ""."""
    for bone in (origin_bone, insertion_bone):
        err = _bone_error(arm, bone)
        if err:
            return err
    if obj.data.shape_keys is not None:
        return f"'{obj.name}' has shape keys: MuscleRig writes the mesh's vertex positions; apply or remove them"
    world_mm, co = _mesh_world_mm(obj)
    obj.data.calc_loop_triangles()
    tris = np.empty(3 * len(obj.data.loop_triangles), dtype=np.int32)
    obj.data.loop_triangles.foreach_get("vertices", tris)
    try:
        faces = native.native.validate_closed_mesh(world_mm, tris.reshape(-1, 3), f"mesh of '{obj.name}'")
        if origin is None or insertion is None:
            o, i = native.native.principal_axis(world_mm, faces)
            origin = Vector(o.reshape(3) / MM) if origin is None else origin
            insertion = Vector(i.reshape(3) / MM) if insertion is None else insertion
    except native.native.MuscleRigError as exc:
        return str(exc)
    settings = obj.musclerig_muscle
    attr = obj.data.attributes.get(simulation.REST_ATTRIBUTE)
    if attr is None:
        attr = obj.data.attributes.new(simulation.REST_ATTRIBUTE, "FLOAT_VECTOR", "POINT")
    attr.data.foreach_set("vector", co)
    settings.bound_vertices = len(obj.data.vertices)
    settings.armature = arm
    settings.lines.clear()
    line = settings.lines.add()
    for label, bone, where in (("origin", origin_bone, origin), ("insertion", insertion_bone, insertion)):
        p = line.points.add()
        p.target = _point_empty(context, f"{obj.name}.{label}", arm, bone, Vector(where))
    settings.rest_origin = tuple(np.asarray(origin) * MM)
    settings.rest_insertion = tuple(np.asarray(insertion) * MM)
    settings.error = ""
    settings.enabled = True
    # UI renders (F12) run in a job thread: keep the interface locked so handlers may write meshes.
    context.scene.render.use_lock_interface = True
    simulation.params_changed(obj)
    return ""


class MUSCLERIG_OT_make_muscle(bpy.types.Operator):
    """Make the active mesh a simulated muscle whose ends follow two bones of an armature"""

    bl_idname = "musclerig.make_muscle"
    bl_label = "Make Muscle"
    bl_options = {"REGISTER", "UNDO"}

    armature: StringProperty(name="Armature", description="Armature object (empty: the first selected armature)")
    origin_bone: StringProperty(name="Origin Bone")
    insertion_bone: StringProperty(name="Insertion Bone")

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return native.poll_object_mode(cls, context) and obj is not None and obj.type == "MESH"

    def _armature(self, context):
        if self.armature:
            return bpy.data.objects.get(self.armature)
        return next((o for o in context.selected_objects if o.type == "ARMATURE"), None)

    def execute(self, context):
        obj = context.active_object
        err = make_muscle(context, obj, self._armature(context), self.origin_bone, self.insertion_bone)
        if err:
            self.report({"ERROR"}, err)
            return {"CANCELLED"}
        self.report({"INFO"}, f"'{obj.name}' is a muscle from '{self.origin_bone}' to '{self.insertion_bone}'")
        return {"FINISHED"}


class MUSCLERIG_OT_add_ellipsoid_muscle(bpy.types.Operator):
    """Add an ellipsoid muscle (thesis 4.4.2) from one bone to another, ready to simulate"""

    bl_idname = "musclerig.add_ellipsoid_muscle"
    bl_label = "Add Ellipsoid Muscle"
    bl_options = {"REGISTER", "UNDO"}

    armature: StringProperty(name="Armature")
    origin_bone: StringProperty(name="Origin Bone")
    insertion_bone: StringProperty(name="Insertion Bone")
    origin_along: FloatProperty(name="Origin Along Bone", default=0.15, min=0.0, max=1.0)
    insertion_along: FloatProperty(name="Insertion Along Bone", default=0.2, min=0.0, max=1.0)
    radius: FloatProperty(name="Radius", default=0.025, min=0.001, max=1.0, unit="LENGTH")
    offset: FloatProperty(name="Offset", default=0.0, min=-1.0, max=1.0, unit="LENGTH",
                          description="Moves the muscle off the bones, along the origin bone's Z axis")
    name: StringProperty(name="Name", default="Muscle")

    @classmethod
    def poll(cls, context):
        return native.available() and context.mode == "OBJECT"

    def execute(self, context):
        arm = bpy.data.objects.get(self.armature) or next(
            (o for o in context.selected_objects if o.type == "ARMATURE"), None)
        for bone in (self.origin_bone, self.insertion_bone):
            err = _bone_error(arm, bone)
            if err:
                self.report({"ERROR"}, err)
                return {"CANCELLED"}
        context.view_layer.update()
        pose = arm.pose.bones
        mw = arm.matrix_world
        ob, ib = pose[self.origin_bone], pose[self.insertion_bone]
        side = (mw.to_3x3() @ (ob.matrix.to_3x3() @ Vector((0, 0, 1)))).normalized() * self.offset
        a = mw @ ob.head.lerp(ob.tail, self.origin_along) + side
        b = mw @ ib.head.lerp(ib.tail, self.insertion_along) + side
        length = (b - a).length
        if length < 1e-4:
            self.report({"ERROR"}, "the two attachment points coincide")
            return {"CANCELLED"}
        V, F = native.native.ellipsoid(self.radius * MM, self.radius * MM, 0.5 * length * MM, 16, 24)
        mesh = bpy.data.meshes.new(self.name)
        mesh.from_pydata((V / MM).tolist(), [], F.tolist())
        mesh.update()
        obj = bpy.data.objects.new(self.name, mesh)
        context.collection.objects.link(obj)
        axis = (b - a).normalized()
        rot = Vector((0, 0, 1)).rotation_difference(axis).to_matrix().to_4x4()
        obj.matrix_world = Matrix.Translation((a + b) / 2) @ rot
        context.view_layer.update()
        err = make_muscle(context, obj, arm, self.origin_bone, self.insertion_bone, a, b)
        if err:
            bpy.data.objects.remove(obj)
            self.report({"ERROR"}, err)
            return {"CANCELLED"}
        for o in context.selected_objects:
            o.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        return {"FINISHED"}


def _bone_ok(op, settings) -> bool:
    """True if op.bone is a bone of the muscle's armature; else reports why."""
    err = _bone_error(settings.armature, op.bone)
    if err:
        op.report({"ERROR"}, err)
    return not err


def active_muscle(context):
    obj = context.active_object
    return obj if obj is not None and obj.type == "MESH" and obj.musclerig_muscle.bound_vertices else None


class MuscleOperator:
    """Operators on the active muscle: available when it is one and the native core is loaded."""

    @classmethod
    def poll(cls, context):
        return native.available() and active_muscle(context) is not None


def _line_tag(index: int) -> str:
    """The name part of a line's empties: none for the first line, ".headN" for the others."""
    return "" if index == 0 else f".head{index + 1}"


def _line_ok(op, settings) -> bool:
    """True if op.line names one of the muscle's action lines; else reports why."""
    if not 0 <= op.line < len(settings.lines):
        op.report({"ERROR"}, f"the muscle has {len(settings.lines)} action line(s); there is no line {op.line + 1}")
        return False
    return True


class MUSCLERIG_OT_add_control_point(MuscleOperator, bpy.types.Operator):
    """Add a control point to one of the active muscle's action lines, fixed to a bone, before the insertion"""

    bl_idname = "musclerig.add_control_point"
    bl_label = "Add Control Point"
    bl_options = {"REGISTER", "UNDO"}

    bone: StringProperty(name="Bone")
    line: IntProperty(name="Action Line", default=0, min=0, description="0: the first line, 1: the second head, ...")
    location: bpy.props.FloatVectorProperty(name="Location", size=3, subtype="TRANSLATION",
                                            description="World position (default: midway along the line)")
    use_location: bpy.props.BoolProperty(name="Use Location", default=False)

    def execute(self, context):
        obj = context.active_object
        s = obj.musclerig_muscle
        if not _bone_ok(self, s) or not _line_ok(self, s):
            return {"CANCELLED"}
        line = s.lines[self.line]
        pts = [p.target.matrix_world.translation for p in line.points if p.target is not None]
        if not self.use_location and len(pts) < 2:
            self.report({"ERROR"}, f"action line {self.line + 1} lost a point; give the control point a location")
            return {"CANCELLED"}
        where = Vector(self.location) if self.use_location else (pts[-2] + pts[-1]) / 2
        p = line.points.add()
        name = f"{obj.name}{_line_tag(self.line)}.control{len(line.points) - 2}"
        p.target = _point_empty(context, name, s.armature, self.bone, where)
        line.points.move(len(line.points) - 1, len(line.points) - 2)  # keep the insertion last
        simulation.params_changed(obj)
        return {"FINISHED"}


class MUSCLERIG_OT_add_wrap_surface(MuscleOperator, bpy.types.Operator):
    """Add a wrap surface (an empty on a bone) that one of the active muscle's action lines wraps around"""

    bl_idname = "musclerig.add_wrap_surface"
    bl_label = "Add Wrap Surface"
    bl_options = {"REGISTER", "UNDO"}

    bone: StringProperty(name="Bone")
    kind: EnumProperty(name="Kind", items=[("CYLINDER", "Cylinder", ""), ("SPHERE", "Sphere", "")])
    radius: FloatProperty(name="Radius (mm)", default=15.0, min=0.01, max=10000.0)
    location: bpy.props.FloatVectorProperty(name="Location", size=3, subtype="TRANSLATION")
    axis: bpy.props.FloatVectorProperty(name="Axis", size=3, default=(1.0, 0.0, 0.0))
    line: IntProperty(name="Action Line", default=0, min=0, description="0: the first line, 1: the second head, ...")

    def execute(self, context):
        obj = context.active_object
        s = obj.musclerig_muscle
        if not _bone_ok(self, s) or not _line_ok(self, s):
            return {"CANCELLED"}
        if Vector(self.axis).length < 1e-9:
            self.report({"ERROR"}, "the wrap axis must not be zero")
            return {"CANCELLED"}
        line = s.lines[self.line]
        name = f"{obj.name}{_line_tag(self.line)}.wrap{len(line.wraps) + 1}"
        empty = _point_empty(context, name, s.armature, self.bone, Vector(self.location))
        empty.empty_display_type = "CIRCLE" if self.kind == "CYLINDER" else "SPHERE"
        empty.empty_display_size = self.radius / MM
        rot = Vector((0, 0, 1)).rotation_difference(Vector(self.axis).normalized()).to_matrix().to_4x4()
        empty.matrix_world = Matrix.Translation(Vector(self.location)) @ rot
        w = line.wraps.add()
        w.target, w.kind, w.radius = empty, self.kind, self.radius
        simulation.params_changed(obj)
        return {"FINISHED"}


class MUSCLERIG_OT_add_head(MuscleOperator, bpy.types.Operator):
    """Add a head: another action line from a bone to a bone. With Moves the Shape, the belly follows
    the mean of the heads. Add heads with the rig in its rest pose (their rest is where they are made)"""

    bl_idname = "musclerig.add_head"
    bl_label = "Add Head"
    bl_options = {"REGISTER", "UNDO"}

    origin_bone: StringProperty(name="Origin Bone", description="Default: the first line's origin bone")
    insertion_bone: StringProperty(name="Insertion Bone", description="Default: the first line's insertion bone")
    origin: bpy.props.FloatVectorProperty(name="Origin", size=3, subtype="TRANSLATION",
                                          description="World position (default: the first line's origin)")
    insertion: bpy.props.FloatVectorProperty(name="Insertion", size=3, subtype="TRANSLATION",
                                             description="World position (default: the first line's insertion)")
    use_location: bpy.props.BoolProperty(name="Use Locations", default=False)
    drives_shape: bpy.props.BoolProperty(name="Moves the Shape", default=True)

    def execute(self, context):
        obj = context.active_object
        s = obj.musclerig_muscle
        first = s.lines[0] if len(s.lines) else None
        ends = [first.points[0].target, first.points[-1].target] if first is not None and len(first.points) >= 2 else []
        if len(ends) < 2 or None in ends:
            self.report({"ERROR"}, f"muscle '{obj.name}': its first action line lost its origin or insertion")
            return {"CANCELLED"}
        bones = [self.origin_bone or ends[0].parent_bone, self.insertion_bone or ends[1].parent_bone]
        for bone in bones:
            err = _bone_error(s.armature, bone)
            if err:
                self.report({"ERROR"}, err)
                return {"CANCELLED"}
        where = ([Vector(self.origin), Vector(self.insertion)] if self.use_location
                 else [e.matrix_world.translation.copy() for e in ends])
        if (where[1] - where[0]).length < 1e-6:
            self.report({"ERROR"}, "the head's origin and insertion must not coincide")
            return {"CANCELLED"}
        line = s.lines.add()
        tag = _line_tag(len(s.lines) - 1)
        for label, bone, w in zip(("origin", "insertion"), bones, where):
            p = line.points.add()
            p.target = _point_empty(context, f"{obj.name}{tag}.{label}", s.armature, bone, w)
        line.rest_origin = tuple(np.asarray(where[0]) * MM)
        line.rest_insertion = tuple(np.asarray(where[1]) * MM)
        line.drives_shape = self.drives_shape
        simulation.params_changed(obj)
        return {"FINISHED"}


class MUSCLERIG_OT_bake(MuscleOperator, bpy.types.Operator):
    """Simulate the frame range outside any handler and store it next to the .blend; renders use it"""

    bl_idname = "musclerig.bake"
    bl_label = "Bake Muscle"

    frame_start: IntProperty(name="Start", default=-1, description="-1: the scene's start")
    frame_end: IntProperty(name="End", default=-1, description="-1: the scene's end")

    def execute(self, context):
        scene = context.scene
        start = scene.frame_start if self.frame_start < 0 else self.frame_start
        end = scene.frame_end if self.frame_end < 0 else self.frame_end
        current = scene.frame_current
        baked = []
        wm = context.window_manager
        targets = [o for o in simulation.muscle_objects(scene) if o.select_get() or o == context.active_object]
        wm.progress_begin(0, max(1, len(targets) * (end - start + 1)))
        try:
            for k, obj in enumerate(targets):
                offset = k * (end - start + 1)
                path = simulation.bake(obj, scene, start, end, progress=lambda i, n: wm.progress_update(offset + i))
                baked.append(path)
        except simulation.MuscleError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        except native.native.MuscleRigError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        finally:
            wm.progress_end()
            scene.frame_set(current)
        self.report({"INFO"}, f"baked {len(baked)} muscle(s), frames {start}-{end}")
        return {"FINISHED"}


class MUSCLERIG_OT_free_bake(MuscleOperator, bpy.types.Operator):
    """Delete the active muscle's bake"""

    bl_idname = "musclerig.free_bake"
    bl_label = "Free Bake"

    def execute(self, context):
        simulation.free_bake(active_muscle(context))
        return {"FINISHED"}


class MUSCLERIG_OT_retry(MuscleOperator, bpy.types.Operator):
    """Clear the muscle's error and simulate again"""

    bl_idname = "musclerig.retry"
    bl_label = "Retry"

    def execute(self, context):
        obj = active_muscle(context)
        obj.musclerig_muscle.error = ""
        simulation.params_changed(obj)
        return {"FINISHED"}


class MUSCLERIG_OT_restore_rest(MuscleOperator, bpy.types.Operator):
    """Write the bound rest shape (the sculpt) back into the mesh"""

    bl_idname = "musclerig.restore_rest"
    bl_label = "Restore Rest Shape"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        obj = active_muscle(context)
        try:
            simulation.restore_rest(obj)
        except simulation.MuscleError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        return {"FINISHED"}


class MUSCLERIG_OT_load_mms(MuscleOperator, bpy.types.Operator):
    """Load the muscle's parameters from a .mms file"""

    bl_idname = "musclerig.load_mms"
    bl_label = "Load .mms"
    bl_options = {"REGISTER", "UNDO"}

    filepath: StringProperty(subtype="FILE_PATH")
    filter_glob: StringProperty(default="*.mms", options={"HIDDEN"})

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        obj = active_muscle(context)
        try:
            p = native.native.read_mms(bpy.path.abspath(self.filepath))
        except native.native.MuscleRigError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        s = obj.musclerig_muscle
        for key in ("time_step", "points", "slices", "elasticity_h", "elasticity_v", "curvature_h", "curvature_v",
                    "total_mass", "damping", "length_stepsize", "activation", "max_contraction", "substeps",
                    "fiber_stiffness"):
            setattr(s, key, getattr(p, key))
        s.integrator = "RK4" if p.integrator == native.native.Integrator.RK4 else "IMPLICIT"
        s.volume = "EXACT" if p.volume == native.native.VolumeMode.EXACT else "APPROX"
        return {"FINISHED"}


class MUSCLERIG_OT_save_mms(MuscleOperator, bpy.types.Operator):
    """Save the muscle's parameters as a .mms file"""

    bl_idname = "musclerig.save_mms"
    bl_label = "Save .mms"

    filepath: StringProperty(subtype="FILE_PATH")
    filter_glob: StringProperty(default="*.mms", options={"HIDDEN"})

    def invoke(self, context, event):
        self.filepath = bpy.path.clean_name(active_muscle(context).name) + ".mms"
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        obj = active_muscle(context)
        p = simulation.native_params(obj.musclerig_muscle)
        p.mesh_file = bpy.path.clean_name(obj.name) + ".obj"
        try:
            with open(bpy.path.abspath(self.filepath), "w", encoding="utf-8") as f:
                f.write(p.to_text())
        except OSError as exc:
            self.report({"ERROR"}, f"{self.filepath}: {exc.strerror}")
            return {"CANCELLED"}
        return {"FINISHED"}


CLASSES = (MUSCLERIG_OT_make_muscle, MUSCLERIG_OT_add_ellipsoid_muscle, MUSCLERIG_OT_add_control_point,
           MUSCLERIG_OT_add_wrap_surface, MUSCLERIG_OT_add_head, MUSCLERIG_OT_bake, MUSCLERIG_OT_free_bake,
           MUSCLERIG_OT_retry, MUSCLERIG_OT_restore_rest, MUSCLERIG_OT_load_mms, MUSCLERIG_OT_save_mms)

register, unregister = bpy.utils.register_classes_factory(CLASSES)
