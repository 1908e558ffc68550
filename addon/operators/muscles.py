"""Creating, editing and baking muscles. Every operator reports problems with self.report."""

from __future__ import annotations

import numpy as np

import bpy
from bpy.props import EnumProperty, FloatProperty, IntProperty, StringProperty
from mathutils import Matrix, Vector

from .. import native, simulation, units


def _armature_items(self, context):
    return [(o.name, o.name, "") for o in context.scene.objects if o.type == "ARMATURE"] or [("", "(none)", "")]


def _mesh_world_mm(obj, mm: float):
    co = simulation.mesh_positions(obj.data)
    m = np.array(obj.matrix_world, dtype=np.float64)
    return (co.astype(np.float64) @ m[:3, :3].T + m[:3, 3]) * mm, co.ravel()


def _bone_error(arm, bone_name: str, arm_name: str = "") -> str:
    if arm is None or arm.type != "ARMATURE":
        if arm_name:
            return f"no armature object named '{arm_name}' (give the name of an armature in this file)"
        return "choose an armature: select one with the mesh, or give its name"
    if not bone_name:
        return f"name a bone of armature '{arm.name}'"
    if bone_name not in arm.data.bones:
        return f"armature '{arm.name}' has no bone '{bone_name}'"
    return ""


def _point_empty(context, name: str, arm, bone: str, world: Vector) -> bpy.types.Object:
    empty = bpy.data.objects.new(name, None)
    empty.empty_display_type = "SPHERE"
    empty.empty_display_size = 0.01
    empty[simulation.HELPER_TAG] = True
    context.collection.objects.link(empty)
    empty.parent = arm
    empty.parent_type = "BONE"
    empty.parent_bone = bone
    context.view_layer.update()
    empty.matrix_world = Matrix.Translation(world)
    return empty


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    d = b - a
    t = float(np.clip(np.dot(p - a, d) / max(float(np.dot(d, d)), 1e-18), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * d)))


def bone_segment(arm, bone: str) -> tuple[np.ndarray, np.ndarray]:
    """The bone's head and tail in the world, as posed now (Blender units)."""
    pb = arm.pose.bones[bone]
    mw = arm.matrix_world
    return np.array(mw @ pb.head), np.array(mw @ pb.tail)


def ends_by_bones(ends, arm, origin_bone: str, insertion_bone: str):
    """The two ends of a sculpt's axis ordered (origin, insertion): the pairing that puts each end
    nearest its own bone, so a sculpt laid either way round binds the same way."""
    a, b = (np.asarray(e, dtype=np.float64) for e in ends)
    o_seg, i_seg = bone_segment(arm, origin_bone), bone_segment(arm, insertion_bone)
    straight = _segment_distance(a, *o_seg) + _segment_distance(b, *i_seg)
    swapped = _segment_distance(b, *o_seg) + _segment_distance(a, *i_seg)
    return (a, b) if straight <= swapped else (b, a)


def helper_points(obj) -> list:
    """The empties MuscleRig made for this muscle's action lines and wraps."""
    out = []
    for line in obj.musclerig_muscle.lines:
        out += [p.target for p in line.points if p.target is not None and p.target.get(simulation.HELPER_TAG)]
        out += [w.target for w in line.wraps if w.target is not None and w.target.get(simulation.HELPER_TAG)]
    return out


def orphan_points(scene) -> list:
    """MuscleRig's action-line empties in `scene` that no muscle uses any more."""
    used = set()
    for o in scene.objects:
        if o.type == "MESH" and o.musclerig_muscle.bound_vertices:
            used.update(p.name for p in helper_points(o))
    return [o for o in scene.objects if o.type == "EMPTY" and o.get(simulation.HELPER_TAG) and o.name not in used]


def _remove_points(points) -> int:
    n = 0
    for p in points:
        if p is not None and p.name in bpy.data.objects:
            bpy.data.objects.remove(p)
            n += 1
    return n


def make_muscle(context, obj, arm, origin_bone: str, insertion_bone: str, origin=None, insertion=None,
                arm_name: str = ""):
    """Binds `obj`'s mesh as a muscle on the line origin -> insertion (world units; default: the
    mesh's principal axis end to end, its origin the end nearest the origin bone), its ends fixed
    to the two bones. The rig's current pose is the rest. Returns an error or ""."""
    for bone in (origin_bone, insertion_bone):
        err = _bone_error(arm, bone, arm_name)
        if err:
            return err
    if obj.data.shape_keys is not None:
        return f"'{obj.name}' has shape keys: MuscleRig writes the mesh's vertex positions; apply or remove them"
    mm = units.mm_per_unit(context.scene)
    try:
        simulation.check_object(obj)
    except simulation.MuscleError as exc:
        return str(exc)
    world_mm, co = _mesh_world_mm(obj, mm)
    try:
        faces = native.native.validate_closed_mesh(world_mm, simulation.mesh_triangles(obj.data),
                                                   f"the mesh of '{obj.name}'")
        if origin is None or insertion is None:
            ends = [np.asarray(e, dtype=np.float64).reshape(3) / mm for e in native.native.principal_axis(world_mm, faces)]
            a, b = ends_by_bones(ends, arm, origin_bone, insertion_bone)
            origin = Vector(a) if origin is None else origin
            insertion = Vector(b) if insertion is None else insertion
    except native.native.MuscleRigError as exc:
        return str(exc)
    settings = obj.musclerig_muscle
    _remove_points(helper_points(obj))  # a muscle made again: its old points go with its old lines
    if obj.parent is None:  # rides with its rig: the object moves with the armature
        mw = obj.matrix_world.copy()
        obj.parent = arm
        obj.matrix_world = mw
        context.view_layer.update()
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
    settings.rest_origin = tuple(np.asarray(origin) * mm)
    settings.rest_insertion = tuple(np.asarray(insertion) * mm)
    simulation.save_rest_frame(obj, arm, line.points[0].target)
    settings.error = ""
    settings.enabled = True
    # UI renders (F12) run in a job thread: keep the interface locked so handlers may write meshes.
    context.scene.render.use_lock_interface = True
    simulation.params_changed(obj)
    simulation.EDIT_SNAPSHOTS.pop(obj.name, None)
    return ""


def rebind(context, obj) -> str:
    """Makes the mesh as it is now the muscle's rest shape, on its lines as they are now (the rig's
    current pose becomes the rest). Returns an error or ""."""
    s = obj.musclerig_muscle
    if not len(s.lines) or len(s.lines[0].points) < 2 or None in (s.lines[0].points[0].target,
                                                                   s.lines[0].points[-1].target):
        return f"muscle '{obj.name}': its first action line lost its origin or insertion; make the muscle again"
    if s.armature is None:
        return f"muscle '{obj.name}': its armature was removed; make the muscle again"
    mm = units.mm_per_unit(context.scene)
    try:
        simulation.check_object(obj)
        world_mm, co = _mesh_world_mm(obj, mm)
        native.native.validate_closed_mesh(world_mm, simulation.mesh_triangles(obj.data), f"the mesh of '{obj.name}'")
    except (simulation.MuscleError, native.native.MuscleRigError) as exc:
        return str(exc)
    context.view_layer.update()
    attr = obj.data.attributes.get(simulation.REST_ATTRIBUTE) or obj.data.attributes.new(
        simulation.REST_ATTRIBUTE, "FLOAT_VECTOR", "POINT")
    if len(attr.data) != len(co) // 3:  # a changed vertex count: a new attribute of the new size
        obj.data.attributes.remove(attr)
        attr = obj.data.attributes.new(simulation.REST_ATTRIBUTE, "FLOAT_VECTOR", "POINT")
    attr.data.foreach_set("vector", co)
    s.bound_vertices = len(obj.data.vertices)
    s.rest_origin = tuple(np.array(s.lines[0].points[0].target.matrix_world.translation) * mm)
    s.rest_insertion = tuple(np.array(s.lines[0].points[-1].target.matrix_world.translation) * mm)
    for line in list(s.lines)[1:]:
        if len(line.points) >= 2 and None not in (line.points[0].target, line.points[-1].target):
            line.rest_origin = tuple(np.array(line.points[0].target.matrix_world.translation) * mm)
            line.rest_insertion = tuple(np.array(line.points[-1].target.matrix_world.translation) * mm)
    simulation.save_rest_frame(obj, s.armature, s.lines[0].points[0].target)
    s.error = ""
    s.baked = False
    simulation.params_changed(obj)
    simulation.EDIT_SNAPSHOTS.pop(obj.name, None)
    return ""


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
        return native.poll_object_mode(cls, context) and obj is not None and obj.type == "MESH"

    def _armature(self, context):
        if self.armature:
            return bpy.data.objects.get(self.armature)
        return next((o for o in context.selected_objects if o.type == "ARMATURE"), None)

    def execute(self, context):
        obj = context.active_object
        err = make_muscle(context, obj, self._armature(context), self.origin_bone, self.insertion_bone,
                          arm_name=self.armature)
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
        return native.available() and context.mode == "OBJECT"

    def execute(self, context):
        arm = bpy.data.objects.get(self.armature) if self.armature else next(
            (o for o in context.selected_objects if o.type == "ARMATURE"), None)
        for bone in (self.origin_bone, self.insertion_bone):
            err = _bone_error(arm, bone, self.armature)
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
        mm = units.mm_per_unit(context.scene)
        V, F = native.native.ellipsoid(self.radius * mm, self.radius * mm, 0.5 * length * mm, 16, 24)
        mesh = bpy.data.meshes.new(self.name)
        mesh.from_pydata((V / mm).tolist(), [], F.tolist())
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
    """True if op.line (counted from 1, as messages count) names one of the muscle's action lines."""
    if not 1 <= op.line <= len(settings.lines):
        op.report({"ERROR"}, f"the muscle has {len(settings.lines)} action line(s); there is no line {op.line}")
        return False
    return True


class MUSCLERIG_OT_add_control_point(MuscleOperator, bpy.types.Operator):
    """Add a control point to one of the active muscle's action lines, fixed to a bone, before the insertion"""

    bl_idname = "musclerig.add_control_point"
    bl_label = "Add Control Point"
    bl_options = {"REGISTER", "UNDO"}

    bone: StringProperty(name="Bone", description="Bone the control point is fixed to")
    line: IntProperty(name="Action Line", default=1, min=1, description="1: the first line, 2: the second head, ...")
    location: bpy.props.FloatVectorProperty(name="Location", size=3, subtype="TRANSLATION",
                                            description="World position (default: midway along the line)")
    use_location: bpy.props.BoolProperty(name="Use Location", default=False,
                                         description="Place it at Location instead of midway")

    def execute(self, context):
        obj = context.active_object
        s = obj.musclerig_muscle
        if not _bone_ok(self, s) or not _line_ok(self, s):
            return {"CANCELLED"}
        line = s.lines[self.line - 1]
        pts = [p.target.matrix_world.translation for p in line.points if p.target is not None]
        if not self.use_location and len(pts) < 2:
            self.report({"ERROR"}, f"action line {self.line} lost a point; give the control point a location")
            return {"CANCELLED"}
        where = Vector(self.location) if self.use_location else (pts[-2] + pts[-1]) / 2
        p = line.points.add()
        name = f"{obj.name}{_line_tag(self.line - 1)}.control{len(line.points) - 2}"
        p.target = _point_empty(context, name, s.armature, self.bone, where)
        line.points.move(len(line.points) - 1, len(line.points) - 2)  # keep the insertion last
        simulation.params_changed(obj)
        return {"FINISHED"}


class MUSCLERIG_OT_add_wrap_surface(MuscleOperator, bpy.types.Operator):
    """Add a wrap surface (an empty on a bone) that one of the active muscle's action lines wraps around"""

    bl_idname = "musclerig.add_wrap_surface"
    bl_label = "Add Wrap Surface"
    bl_options = {"REGISTER", "UNDO"}

    bone: StringProperty(name="Bone", description="Bone the surface is fixed to")
    kind: EnumProperty(name="Kind", items=[("CYLINDER", "Cylinder", "Around its local Z axis"),
                                           ("SPHERE", "Sphere", "")])
    radius: FloatProperty(name="Radius", default=0.015, min=1e-6, soft_max=1.0, unit="LENGTH",
                          description="Radius of the cylinder or sphere")
    location: bpy.props.FloatVectorProperty(name="Location", size=3, subtype="TRANSLATION",
                                            description="World position of the centre")
    axis: bpy.props.FloatVectorProperty(name="Axis", size=3, default=(1.0, 0.0, 0.0),
                                        description="World direction of a cylinder's axis")
    line: IntProperty(name="Action Line", default=1, min=1, description="1: the first line, 2: the second head, ...")

    def execute(self, context):
        obj = context.active_object
        s = obj.musclerig_muscle
        if not _bone_ok(self, s) or not _line_ok(self, s):
            return {"CANCELLED"}
        if Vector(self.axis).length < 1e-9:
            self.report({"ERROR"}, "the wrap axis must not be zero")
            return {"CANCELLED"}
        line = s.lines[self.line - 1]
        name = f"{obj.name}{_line_tag(self.line - 1)}.wrap{len(line.wraps) + 1}"
        empty = _point_empty(context, name, s.armature, self.bone, Vector(self.location))
        empty.empty_display_type = "CIRCLE" if self.kind == "CYLINDER" else "SPHERE"
        empty.empty_display_size = self.radius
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
        mm = units.mm_per_unit(context.scene)
        line.rest_origin = tuple(np.asarray(where[0]) * mm)
        line.rest_insertion = tuple(np.asarray(where[1]) * mm)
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
        simulation.apply_params(obj.musclerig_muscle, p, units.mm_per_unit(context.scene))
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
        p = simulation.native_params(obj.musclerig_muscle, units.mm_per_unit(context.scene))
        p.mesh_file = bpy.path.clean_name(obj.name) + ".obj"
        try:
            with open(bpy.path.abspath(self.filepath), "w", encoding="utf-8") as f:
                f.write(p.to_text())
        except OSError as exc:
            self.report({"ERROR"}, f"{self.filepath}: {exc.strerror}")
            return {"CANCELLED"}
        return {"FINISHED"}


class MUSCLERIG_OT_rebind(MuscleOperator, bpy.types.Operator):
    """Make the mesh as it is now the muscle's rest shape, with the rig's current pose as the rest
    (after editing the sculpt, or moving the muscle)"""

    bl_idname = "musclerig.rebind"
    bl_label = "Rebind"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        obj = active_muscle(context)
        err = rebind(context, obj)
        if err:
            self.report({"ERROR"}, err)
            return {"CANCELLED"}
        self.report({"INFO"}, f"'{obj.name}' rebound: its current shape is its rest shape")
        return {"FINISHED"}


class MUSCLERIG_OT_delete_muscle(MuscleOperator, bpy.types.Operator):
    """Delete the active muscle object with the action-line points and wrap surfaces MuscleRig made for it"""

    bl_idname = "musclerig.delete_muscle"
    bl_label = "Delete Muscle"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        obj = active_muscle(context)
        name = obj.name
        points = helper_points(obj)
        simulation.free_bake(obj)
        simulation.RUNTIME.pop(name, None)
        bpy.data.objects.remove(obj)
        n = _remove_points(points)
        self.report({"INFO"}, f"deleted muscle '{name}' and its {n} point(s)")
        return {"FINISHED"}


class MUSCLERIG_OT_remove_orphan_points(bpy.types.Operator):
    """Remove the action-line points and wrap surfaces of muscles that were deleted or made again"""

    bl_idname = "musclerig.remove_orphan_points"
    bl_label = "Remove Orphan Points"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return context.mode == "OBJECT"

    def execute(self, context):
        n = _remove_points(orphan_points(context.scene))
        self.report({"INFO"}, f"removed {n} point(s) that belonged to no muscle")
        return {"FINISHED"}


CLASSES = (MUSCLERIG_OT_make_muscle, MUSCLERIG_OT_add_ellipsoid_muscle, MUSCLERIG_OT_add_control_point,
           MUSCLERIG_OT_add_wrap_surface, MUSCLERIG_OT_add_head, MUSCLERIG_OT_bake, MUSCLERIG_OT_free_bake,
           MUSCLERIG_OT_retry, MUSCLERIG_OT_restore_rest, MUSCLERIG_OT_load_mms, MUSCLERIG_OT_save_mms,
           MUSCLERIG_OT_rebind, MUSCLERIG_OT_delete_muscle, MUSCLERIG_OT_remove_orphan_points)

register, unregister = bpy.utils.register_classes_factory(CLASSES)
