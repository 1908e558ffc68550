"""Importing a `.M` model file into a scene and exporting a scene back (thesis 5.3-5.4). bpy side;
what the file says is read and written by musclerig.model (no bpy).

Conventions (the printed extracts leave them open): bone meshes are in their DOF node's frame (mm),
as the thesis defines bones "locally in relation to their parent joint"; muscle shape files (the
mms `file`) are in the BODY frame of the skeleton at its zero pose (mm, z = 0 at the floor).
Files are relative to the .M file. Exported meshes are written as OBJ beside it. Volume
primitives become metaball objects on their joint's bone (placed through their DOF node's frame
at the armature's pose), skin groups go to `musclerig_part.groups`, and an `inst skin` makes a
skin with those settings.
"""

from __future__ import annotations

import math
import os

import bpy
import numpy as np
from mathutils import Matrix, Quaternion, Vector

from musclerig import model as model_file
from musclerig import naming
from musclerig.model import ModelFileError, Quoted, make_field, make_instance

from .. import native, units
from ..muscle import binding, params, runtime
from ..muscle.runtime import MuscleError
from ..paths import bundled
from ..skeleton.armature import create_body_armature
from ..skin import library as skin_library
from ..skin import params as skin_params
from ..skin import sources as skin_sources
from ..skin.properties import group_names


class ModelImportError(Exception):
    pass


def _loaded_skeleton(arm):
    """The armature's BODY skeleton, loaded from its template as it was built (one read)."""
    s = arm.data.musclerig
    return native.skeleton_loader.load_skeleton(s.template_path, s.joint_limits_path or None,
                                                total_height=s.total_height, frontal_ratio=s.frontal_ratio,
                                                high_lateral_scale=s.high_lateral_scale,
                                                low_lateral_scale=s.low_lateral_scale, spine_ratio=s.spine_ratio)


def _skeleton_state(arm, mm: float, loaded):
    """The native skeleton and its state at the armature's current pose (read back through the DOF channels)."""
    sk = loaded.skeleton
    state = sk.state()
    for item in arm.data.musclerig.dofs:
        pb = arm.pose.bones.get(item.bone)
        if pb is None:
            continue
        if item.translation:  # bone location (Blender units) -> DOF value (mm)
            value = pb.location[item.channel] * mm / item.sign
        else:
            value = pb.rotation_euler[item.channel] / item.sign
        sk.set_dof(state, item.name, value)
    sk.forward(state)
    return sk, state


def _attach_world(arm, sk, state, attach, mm: float) -> Vector:
    d = sk.dof_index(attach.dof)
    j = sk.dof_joint[d]
    p = state.joint_origin[j] + state.dof_frame[d] @ np.asarray(attach.position, dtype=np.float64)
    return arm.matrix_world @ Vector(p / mm)


def _mesh_object(name, world_vertices, faces, collection, warnings: list, who: str):
    """A mesh object from checked arrays (check_mesh: ValueError naming the row of a face that names
    no vertex; triangles that repeat a corner or another triangle, which draw nothing, left out);
    anything Blender's validation still changes is said in `warnings` under `who` and the object's
    name."""
    V = np.ascontiguousarray(world_vertices, dtype=np.float64)
    F = native.native.check_mesh(V, np.ascontiguousarray(faces, dtype=np.int32), name)
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(V.tolist(), [], F.tolist())
    before = len(mesh.polygons)
    if mesh.validate(verbose=False, clean_customdata=False):
        warnings.append(f"{who}: Blender's mesh validation changed it (object '{name}': {before} faces, "
                        f"{len(mesh.polygons)} kept)")
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    collection.objects.link(obj)
    return obj


def _set_groups(obj, groups) -> None:
    """Canonical group names (musclerig.model) as the object's skin groups (none: from its bones)."""
    obj.musclerig_part.groups = {g.upper() for g in groups}


def _checked_params(path: str, mms):
    """An `inst mms` instance's parameters as native MuscleParams, checked by the native rules
    (errors name the file, the instance and the .mms key). Keys the instance does not give take the
    thesis's values, as in .mms files. Raises MuscleRigError."""
    p = native.native.thesis_params()
    for key, value in mms.params.items():
        row = params.row(key)
        if row["kind"] != "real":
            if value != math.floor(value) or abs(value) > 2**31 - 1:  # the native ranges check the rest
                raise native.native.ValidationError(f"{path}: mms {mms.id}: {row['mms_key']} = {value:g} is not a "
                                                    f"whole number")
            value = int(value)
        if row["kind"] == "enum":
            value = params.enum_value(row, value)
        setattr(p, key, value)
    p.validate(f"{path}: mms {mms.id}")
    return p


def _quat_matrix(q) -> np.ndarray:
    return np.array(Quaternion(q).normalized().to_matrix())


def _import_skin(context, path, arm, spec, mm, warnings):
    """The file's `inst skin`: a skin over the armature with its settings (lengths to scene units)."""
    try:
        p = model_file.skin_params(spec.skin)
        obj = skin_library.make_skin(context, arm)
    except native.native.MuscleRigError as exc:
        warnings.append(f"{path}: skin {spec.skin.id}: {exc}; no skin made")
        return None
    except skin_library.SkinSetupError as exc:
        warnings.append(f"{path}: skin {spec.skin.id}: {exc}; no skin made")
        return None
    skin_params.from_native(obj.musclerig_skin, p, mm)
    try:
        skin_library.rebuild_mesh(obj, context.scene)
    except skin_library.SkinSetupError as exc:
        warnings.append(f"{path}: skin {spec.skin.id}: {exc}")
    return obj


def _import_primitives(context, path, arm, sk, state, spec, mm, warnings) -> list:
    """The file's volume primitives as metaball objects on their joints' bones."""
    if not spec.primitives:
        return []
    M = np.array(arm.matrix_world)
    arm_rot = np.array(arm.matrix_world.to_3x3().normalized())
    arm_scale = sum(arm.matrix_world.to_scale()) / 3.0
    coll = skin_library._collection(context, f"{arm.name} Primitives")
    made = []
    for p in spec.primitives:
        d = sk.dof_index(p.dof)
        j = sk.dof_joint[d]
        D = np.asarray(state.dof_frame[d], dtype=np.float64)
        o = np.asarray(state.joint_origin[j], dtype=np.float64)

        def world(shape):
            c = (o + D @ np.asarray(shape.centre, dtype=np.float64)) / mm
            c = M[:3, :3] @ c + M[:3, 3]
            R = arm_rot @ D @ _quat_matrix(shape.rotation)
            return Vector(c), Matrix(R.tolist()).to_quaternion(), [a / mm * arm_scale for a in shape.axes]

        centre, rotation, axes = world(p.shape)
        obj = skin_library._metaball(context, p.name, arm, sk.joint_names[j], centre, rotation, axes,
                                     p.kind.upper(), p.groups, coll)
        if p.stiffness != obj.data.elements[0].stiffness:  # the element shows the same surface
            shown = skin_sources.element_shape(obj)
            obj.data.elements[0].stiffness = p.stiffness
            skin_sources.set_element_shape(obj, *shown)
        if p.deformable:
            try:
                skin_library.set_reference_dof(obj, arm, p.reference)
            except skin_library.SkinSetupError as exc:
                warnings.append(f"{path}: primitive '{p.name}': {exc}; imported with its default shape only")
                made.append(obj)
                continue
            s = obj.musclerig_primitive
            inv = obj.matrix_world.inverted()
            inv3 = obj.matrix_world.to_3x3().inverted()
            obj_scale = sum(obj.matrix_world.to_scale()) / 3.0
            for which, shape in (("at_min", p.at_min), ("at_default", p.shape), ("at_max", p.at_max)):
                c, q, a = world(shape or p.shape)
                st = getattr(s, which)
                st.centre = tuple(inv @ c)
                st.rotation = tuple((inv3 @ q.to_matrix()).to_quaternion().normalized())
                st.axes = tuple(x / obj_scale for x in a)
                st.is_set = True
            s.angle_min, s.angle_default, s.angle_max = p.angle_min, p.angle_default, p.angle_max
            s.deformable = True
        made.append(obj)
    return made


def _part_name(m, k: int, mms) -> str:
    """A part of a muscle with several shaped lines: named after its shape file, else MUSCLE.N
    (N its action line's number)."""
    stem = os.path.splitext(os.path.basename(mms.file))[0] if mms.file else ""
    return stem or f"{m.name}.{k + 1}"


def import_model(context, path: str) -> list[str]:
    """Builds the model in the scene; returns warnings. Raises ModelImportError with the reason."""
    try:
        m = model_file.load_model(path, fallback_template=bundled("newton.tpl"))
    except (native.native.MuscleRigError, ModelFileError, OSError) as exc:
        raise ModelImportError(str(exc)) from None
    base, spec, loaded = m.base, m.spec, m.loaded
    warnings = list(m.warnings) + [f"{path}: instance {i} is not imported" for i in spec.ignored]
    name = os.path.splitext(os.path.basename(path))[0]
    arm = create_body_armature(context, loaded, name)
    for other in context.selected_objects:
        other.select_set(False)
    arm.select_set(True)
    context.view_layer.objects.active = arm
    mm = units.mm_per_unit(context.scene)
    sk, state = _skeleton_state(arm, mm, loaded)
    collection = context.collection
    mw = np.array(arm.matrix_world)

    def body_to_world(points_mm):
        p = np.asarray(points_mm, dtype=np.float64) / mm
        return p @ mw[:3, :3].T + mw[:3, 3]

    def joint_bone(dof):
        return sk.joint_names[sk.dof_joint[sk.dof_index(dof)]]

    for b in spec.bones:
        try:
            file = model_file.resolve(base, b.file, f"bone '{b.name}' file", path)
            V, F = native.native.read_mesh(file)
        except (native.native.MuscleRigError, ModelFileError) as exc:
            warnings.append(f"bone '{b.name}': {exc}")
            continue
        d = sk.dof_index(b.dof)
        body = state.joint_origin[sk.dof_joint[d]] + V.astype(np.float64) @ state.dof_frame[d].T
        obj = _mesh_object(b.name, body_to_world(body), F, collection, warnings, f"bone '{b.name}'")
        mwo = obj.matrix_world.copy()
        obj.parent, obj.parent_type, obj.parent_bone = arm, "BONE", joint_bone(b.dof)
        obj.matrix_world = mwo
        _set_groups(obj, b.groups)
        obj.musclerig_collider.enabled = True  # muscles with Contact Thickness slide over it (muscle/contact.py)

    for m in spec.muscles:
        shaped = [line for line in m.lines if line.mms >= 0]
        made = {}  # action line index -> the part made for it
        for k, line in enumerate(m.lines):
            if line.mms < 0:
                continue
            mms = spec.mms[line.mms]
            try:
                mms_params = _checked_params(path, mms)
            except native.native.MuscleRigError as exc:
                warnings.append(f"muscle '{m.name}': {exc}; not imported")
                continue
            obj_name = m.name if len(shaped) == 1 else _part_name(m, k, mms)
            o_world = _attach_world(arm, sk, state, line.origin, mm)
            i_world = _attach_world(arm, sk, state, line.insertion, mm)
            try:
                file = model_file.resolve(base, mms.file, f"mms {mms.id} file", path) if mms.file else ""
                V, F = native.native.read_mesh(file)
                world = body_to_world(V.astype(np.float64))
            except (native.native.MuscleRigError, ModelFileError) as exc:
                warnings.append(f"muscle '{m.name}': {exc}; an ellipsoid stands in for its shape")
                length = (i_world - o_world).length * mm
                V, F = native.native.ellipsoid(0.12 * length, 0.12 * length, 0.5 * length, 16, 24)
                axis = (i_world - o_world).normalized()
                rot = np.array(Vector((0, 0, 1)).rotation_difference(axis).to_matrix())
                world = (V.astype(np.float64) / mm) @ rot.T + np.array((o_world + i_world) / 2)
            obj = _mesh_object(obj_name, world, F, collection, warnings, f"muscle '{m.name}'")
            s = obj.musclerig_muscle
            s.lines.clear()
            try:
                binding.make_muscle(context, obj, arm, joint_bone(line.origin.dof), joint_bone(line.insertion.dof),
                                    o_world, i_world)
            except MuscleError as err:
                warnings.append(f"muscle '{m.name}': {err}")
                bpy.data.objects.remove(obj)
                continue
            params.from_native(s, mms_params, mm, skip=())
            s.lines[0].tendon_origin = line.tendon_origin / mm
            s.lines[0].tendon_insertion = line.tendon_insertion / mm
            s.lines[0].rotation = line.rotation
            for c in line.controls:
                p = s.lines[0].points.add()
                p.target = binding.point_empty(context, f"{obj.name}.control{len(s.lines[0].points) - 2}", arm,
                                               joint_bone(c.dof), _attach_world(arm, sk, state, c, mm))
                runtime.keep_rest_place(p, p.target.matrix_world.translation, mm)
                s.lines[0].points.move(len(s.lines[0].points) - 1, len(s.lines[0].points) - 2)
            _set_groups(obj, m.groups)
            obj["musclerig_model_id"] = m.id
            made[k] = obj
        first_obj = next(iter(made.values()), None)
        for k, line in enumerate(m.lines):  # action lines without a shape: mechanical only
            if line.mms >= 0:
                continue
            if first_obj is None:
                warnings.append(f"muscle '{m.name}': action line {k + 1} has no shape and no shaped line to join")
                continue
            # It joins the part it follows in the file (the first part if it comes before them all).
            before = [j for j in range(k) if m.lines[j].mms >= 0]
            owner = made.get(before[-1]) if before else first_obj
            if owner is None:
                warnings.append(f"muscle '{m.name}': action line {k + 1} belongs to the part of line {before[-1] + 1}, "
                                f"which was not imported; not imported either")
                continue
            extra = owner.musclerig_muscle.lines.add()
            extra.tendon_origin, extra.tendon_insertion, extra.rotation = (line.tendon_origin / mm,
                                                                           line.tendon_insertion / mm, line.rotation)
            ends = [("origin", line.origin)] + [(f"control{i + 1}", c) for i, c in enumerate(line.controls)] + \
                [("insertion", line.insertion)]
            for label, a in ends:
                p = extra.points.add()
                where = _attach_world(arm, sk, state, a, mm)
                p.target = binding.point_empty(context, f"{owner.name}.line{k + 1}.{label}", arm,
                                               joint_bone(a.dof), where)
                runtime.keep_rest_place(p, where, mm)
            extra.drives_shape = False  # as in the thesis: a line without a shape only pulls
    if spec.skin is not None:  # before the primitives: they show alone as this skin's threshold makes them
        _import_skin(context, path, arm, spec, mm, warnings)
    if spec.primitives:
        _import_primitives(context, path, arm, sk, state, spec, mm, warnings)
        from ..skin import runtime as skin_runtime
        skin_runtime.changed()
    return warnings


def _last_node(sk, j: int) -> int:
    """The DOF node a joint's frame is (its last DOF's; a joint without DOFs rides on its parent's)."""
    while sk.joint_dof_num[j] == 0 and sk.joint_parent[j] >= 0:
        j = sk.joint_parent[j]
    return sk.joint_dof_adr[j] + sk.joint_dof_num[j] - 1


def _bone_of(obj) -> str:
    """The bone an object rides on: its parent bone, or its parent's."""
    while obj is not None:
        if obj.parent_type == "BONE" and obj.parent_bone:
            return obj.parent_bone
        obj = obj.parent
    return ""


def export_model(context, path: str) -> list[str]:
    """Writes the scene's BODY skeleton, its bones, muscles, volume primitives and skin settings as
    a .M file (meshes as OBJ beside it)."""
    warnings = []
    base = os.path.dirname(os.path.abspath(path))
    arms = [o for o in context.scene.objects if o.type == "ARMATURE" and o.data.musclerig.is_body_skeleton]
    if not arms:
        raise ModelImportError("no BODY skeleton in the scene: a .M file is built on one")
    arm = arms[0]
    mm = units.mm_per_unit(context.scene)
    sk, state = _skeleton_state(arm, mm, _loaded_skeleton(arm))
    inv = np.linalg.inv(np.array(arm.matrix_world))
    N = native.native
    field, inst = make_field, make_instance

    def attach(obj_point):
        bone = obj_point.parent_bone
        j = sk.joint_names.index(bone)
        d = _last_node(sk, j)
        p = (inv @ np.append(np.array(obj_point.matrix_world.translation), 1.0))[:3] * mm
        local = state.dof_frame[d].T @ (p - state.joint_origin[sk.dof_joint[d]])
        return ("joint", sk.dof_names[d], "position", *[round(float(c), 6) for c in local])

    def world_mm_to_body(points):
        h = np.c_[points / mm, np.ones(len(points))]
        return (h @ inv.T)[:, :3] * mm

    def groups_field(obj):
        g = group_names(obj.musclerig_part.groups)
        return [field("group", *g)] if g else []

    s = arm.data.musclerig
    instances = [inst("skeleton", 1, [field("high", s.total_height), field("spine_ratio", s.spine_ratio),
                                       field("high_lateral_scale", s.high_lateral_scale),
                                       field("low_lateral_scale", s.low_lateral_scale),
                                       field("frontal_ratio", s.frontal_ratio),
                                       field("template", Quoted(bpy.path.basename(s.template_path)))])]
    muscles = [o for o in context.scene.objects if o.type == "MESH" and o.musclerig_muscle.bound_vertices
               and o.musclerig_muscle.armature == arm]
    bones = [o for o in context.scene.objects if o.type == "MESH" and o.parent == arm and o.parent_type == "BONE"
             and not o.musclerig_muscle.bound_vertices]
    # one file per object, one to one (bpy.path.clean_name made 'biceps.R' and 'biceps_R' one file)
    files = naming.unique_files([o.name for o in bones + muscles], ".obj")
    for k, b in enumerate(bones):
        j = sk.joint_names.index(b.parent_bone) if b.parent_bone in sk.joint_names else -1
        if j < 0:
            warnings.append(f"bone mesh '{b.name}': its parent bone '{b.parent_bone}' is not a BODY joint; skipped")
            continue
        d = _last_node(sk, j)
        n = len(b.data.vertices)
        co = np.empty(3 * n, dtype=np.float32)
        b.data.vertices.foreach_get("co", co)
        mwb = np.array(b.matrix_world)
        world = (co.reshape(n, 3) @ mwb[:3, :3].T + mwb[:3, 3]) * mm
        local = (world_mm_to_body(world) - state.joint_origin[sk.dof_joint[d]]) @ state.dof_frame[d]
        b.data.calc_loop_triangles()
        tris = np.empty(3 * len(b.data.loop_triangles), dtype=np.int32)
        b.data.loop_triangles.foreach_get("vertices", tris)
        file = files[b.name]
        N.write_obj(os.path.join(base, file), local, tris.reshape(-1, 3))
        instances.append(inst("bone", 100 + k, [field("name", Quoted(b.name)), field("parent", "joint", sk.dof_names[d]),
                                                field("file", Quoted(file)), *groups_field(b)]))
    for k, m in enumerate(muscles):
        ms = m.musclerig_muscle
        rest = runtime.rest_local(m).astype(np.float64)  # the sculpt where the muscle object is now
        mwm = np.array(m.matrix_world)
        world = (rest @ mwm[:3, :3].T + mwm[:3, 3]) * mm
        m.data.calc_loop_triangles()
        tris = np.empty(3 * len(m.data.loop_triangles), dtype=np.int32)
        m.data.loop_triangles.foreach_get("vertices", tris)
        file = files[m.name]
        N.write_obj(os.path.join(base, file), world_mm_to_body(world), tris.reshape(-1, 3))
        mms_id = k + 1
        fields = [field("name", Quoted(m.name)), field("type", "muscle"), *groups_field(m)]
        for li, line in enumerate(ms.lines):
            pts = [p.target for p in line.points]
            if any(p is None or p.parent_type != "BONE" for p in pts):
                warnings.append(f"muscle '{m.name}': action line {li + 1} has a point not on a bone; skipped")
                continue
            fields.append(field("origin", *attach(pts[0])))
            for c in pts[1:-1]:
                fields.append(field("control", *attach(c)))
            fields.append(field("insertion", *attach(pts[-1])))
            fields += [field("tendon_origin", line.tendon_origin * mm),
                       field("tendon_insertion", line.tendon_insertion * mm),
                       field("mms", mms_id if li == 0 else -1), field("rotation", math.degrees(line.rotation))]
        instances.append(inst("model", 200 + k, fields))
        # One field per row of the parameter table: Figure 4.19's always, MuscleRig's where they
        # differ from the thesis's model (what a missing key means when the file is read back).
        p = params.to_native(ms, mm)
        fields = [field("file", Quoted(file))]
        for row in params.table():
            value = getattr(p, row["name"])
            if row["kind"] == "enum":
                value = int(value)
            if not params.flag(row, "figure") and float(value) == row["thesis"]:
                continue
            fields.append(field(row["model_key"], row["choices"][value] if row["kind"] == "enum" else value))
        instances.append(inst("mms", mms_id, fields))
    instances += _export_primitives(context, arm, sk, state, mm, 200 + len(muscles), warnings)
    skins = [o for o in context.scene.objects if o.type == "MESH" and o.musclerig_skin.armature == arm]
    skins.sort(key=lambda o: (not o.musclerig_skin.enabled, o.name))
    if skins:
        if len(skins) > 1:
            warnings.append(f"armature '{arm.name}' has {len(skins)} skins; the settings of '{skins[0].name}' "
                            f"are written")
        p = skin_params.to_native(skins[0].musclerig_skin, mm)
        instances.append(model_file.skin_instance(model_file.skin_settings(p), 1))
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(model_file.model_file_text(path, instances))
    return warnings


def _export_primitives(context, arm, sk, state, mm, first_id, warnings) -> list:
    """Every primitive (a metaball object marked as one) riding on the armature, in its bone's
    joint's last DOF node's frame (mm) at the armature's pose."""
    prims = sorted((o for o in context.scene.objects if o.type == "META" and o.musclerig_primitive.is_primitive
                    and skin_sources.rides_on(o, arm)), key=lambda o: o.name)
    inv = np.linalg.inv(np.array(arm.matrix_world))
    arm_rot = np.array(arm.matrix_world.to_3x3().normalized())
    arm_scale = sum(arm.matrix_world.to_scale()) / 3.0
    out = []
    for k, o in enumerate(prims):
        bone = _bone_of(o)
        if bone not in sk.joint_names:
            warnings.append(f"primitive '{o.name}': its bone '{bone}' is not a BODY joint; skipped")
            continue
        s = o.musclerig_primitive
        d = _last_node(sk, sk.joint_names.index(bone))
        D = np.asarray(state.dof_frame[d], dtype=np.float64)
        origin = np.asarray(state.joint_origin[sk.dof_joint[d]], dtype=np.float64)
        mw = o.matrix_world
        rot3 = mw.to_3x3().normalized()
        obj_scale = sum(mw.to_scale()) / 3.0

        def local(centre, rotation, axes):  # the object's space (scene units) -> the DOF node's frame (mm)
            c = np.array(mw @ Vector(centre))
            body = (inv @ np.append(c, 1.0))[:3] * mm
            R = D.T @ arm_rot.T @ np.array(rot3 @ Quaternion(rotation).normalized().to_matrix())
            q = Matrix(R.tolist()).to_quaternion().normalized()
            return model_file.ShapeSpec(tuple(D.T @ (body - origin)), tuple(a * obj_scale / arm_scale * mm for a in axes),
                                        tuple(q))

        try:
            shown = skin_sources.element_shape(o)
            stiffness = o.data.elements[0].stiffness
        except skin_sources.SourceError as exc:
            warnings.append(f"{exc}; skipped")
            continue
        deformable = s.deformable and all(st.is_set for st in (s.at_min, s.at_default, s.at_max))
        if deformable and s.reference_dof not in sk.dof_names:
            warnings.append(f"primitive '{o.name}': its reference DOF '{s.reference_dof}' is not a BODY DOF; "
                            f"written with its default shape only")
            deformable = False
        if deformable:
            shapes = [local(st.centre, st.rotation, st.axes) for st in (s.at_min, s.at_default, s.at_max)]
        else:
            shapes = [None, local(*shown), None]
        spec = model_file.PrimitiveSpec(
            first_id + k, o.name, "ellipsoid" if s.kind == "ELLIPSOID" else "metaball", sk.dof_names[d],
            group_names(o.musclerig_part.groups), shapes[1], stiffness=stiffness,
            reference=s.reference_dof if deformable else "", angle_min=s.angle_min, angle_default=s.angle_default,
            angle_max=s.angle_max, at_min=shapes[0], at_max=shapes[2])
        out.append(model_file.primitive_instance(spec))
    return out
