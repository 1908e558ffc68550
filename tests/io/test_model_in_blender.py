"""The .M model file in the real bpy: volume primitives, skin groups and the skin's settings imported
and exported with the rest of the model."""

import shutil

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="bpy (Blender as a module) is part of the dev environment; see make setup")

import musclerig_native as N  # noqa: E402
from mathutils import Quaternion, Vector  # noqa: E402

from blender_env import reset_scene  # noqa: E402
from conftest import SAMPLES  # noqa: E402


def world_shape(obj):
    """A primitive's surface in the world (metres): centre, rotation matrix, semi-axes."""
    from addon.skin import sources
    c, q, a = sources.element_shape(obj)
    mw = obj.matrix_world
    return (np.array(mw @ Vector(c)), np.array(mw.to_3x3().normalized() @ Quaternion(q).to_matrix()),
            np.array(a) * (sum(mw.to_scale()) / 3))


def state_world(obj, st):
    mw = obj.matrix_world
    return (np.array(mw @ Vector(st.centre)), np.array(mw.to_3x3().normalized() @ Quaternion(st.rotation).to_matrix()),
            np.array(st.axes))


def same_axes(R1, a1, R2, a2):
    """The same ellipsoid: axes' directions may flip sign (a quaternion's double cover does not, but be fair)."""
    return np.abs(np.abs(R1.T @ R2) - np.eye(3)).max() < 1e-4 and np.abs(a1 - a2).max() < 1e-4


def test_primitives_groups_and_skin_round_trip(addon, tmp_path):
    from addon.io import model_io
    from addon.skin import library
    ctx = bpy.context
    assert bpy.ops.musclerig.add_body_skeleton(total_height=1800.0) == {"FINISHED"}
    arm = ctx.active_object
    skin = library.make_skin(ctx, arm)
    s = skin.musclerig_skin
    s.rays, s.sections, s.ray_length, s.threshold, s.joint_zone = 20, 5, 0.3, 0.5, 0.3  # ray_length in metres
    prims = library.add_body_primitives(ctx, arm)
    ellipsoid = next(o for o in prims if o.name.endswith("_head"))
    ellipsoid.musclerig_primitive.kind = "ELLIPSOID"
    ellipsoid.data.elements[0].stiffness = 3.0
    # A deformable forearm: its states at the elbow's minimum, default and maximum angles.
    fore = next(o for o in prims if o.name.endswith("r_forearm"))
    library.set_reference_dof(fore, arm, "r_elbow_flexion")
    fp = fore.musclerig_primitive
    c, q, a = (np.array(x) for x in library.sources.element_shape(fore))
    turn = Quaternion((1, 0, 0), 0.2)
    for st, dc, k, rot in ((fp.at_min, (0, 0, 0.01), 0.9, Quaternion(q)), (fp.at_default, (0, 0, 0), 1.0, Quaternion(q)),
                           (fp.at_max, (0.01, 0, -0.02), 1.3, turn @ Quaternion(q))):
        st.centre, st.axes, st.rotation, st.is_set = tuple(c + dc), tuple(a * k), tuple(rot), True
    fp.angle_min, fp.angle_default, fp.angle_max = -0.4, 0.1, 2.2
    fp.deformable = True
    # Groups on a bone mesh and on a muscle.
    bpy.ops.mesh.primitive_cube_add(size=0.05)
    bone = ctx.active_object
    bone.name = "radius_bone"
    mwb = bone.matrix_world.copy()
    bone.parent, bone.parent_type, bone.parent_bone = arm, "BONE", "r_elbow"
    bone.matrix_world = mwb
    bone.musclerig_part.groups = {"RIGHT_LOWER_ARM", "ROOT"}
    ctx.view_layer.objects.active = arm
    assert bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone="r_shoulder", insertion_bone="r_elbow",
                                                  radius=0.02, name="biceps") == {"FINISHED"}
    muscle = bpy.data.objects["biceps"]
    muscle.musclerig_part.groups = {"RIGHT_UPPER_ARM", "RIGHT_SHOULDER"}
    ctx.view_layer.update()

    before = {o.name: (world_shape(o), o.musclerig_primitive.kind, set(o.musclerig_part.groups)) for o in prims}
    fore_states = [state_world(fore, st) for st in (fp.at_min, fp.at_default, fp.at_max)]
    settings = {r["name"]: getattr(s, r["name"]) for r in N.skin_parameters()}
    ellipsoid_name, fore_name = ellipsoid.name, fore.name
    path = tmp_path / "body.M"
    warnings = model_io.export_model(ctx, str(path))
    assert warnings == []
    text = path.read_text()
    assert "type ellipsoid" in text and "reference joint r_elbow_flexion" in text and "inst skin 1" in text
    assert "ray_length 300" in text  # mm in the file
    assert "group root right_lower_arm" in text and "group right_shoulder right_upper_arm" in text
    shutil.copy(SAMPLES / "newton.tpl", tmp_path / "newton.tpl")
    shutil.copy(SAMPLES / "newton.jts", tmp_path / "newton.jts")

    reset_scene()
    assert model_io.import_model(ctx, str(path)) == []
    metas = {o.name: o for o in bpy.data.objects if o.type == "META"}
    assert set(metas) == set(before)
    for name, ((c0, R0, a0), kind, groups) in before.items():
        o = metas[name]
        c1, R1, a1 = world_shape(o)
        assert np.abs(c1 - c0).max() < 1e-4, name
        assert same_axes(R0, a0, R1, a1), name
        assert o.musclerig_primitive.kind == kind and set(o.musclerig_part.groups) == groups, name
        assert o.musclerig_primitive.is_primitive and o.parent.type == "ARMATURE" and o.parent_type == "BONE"
    assert metas[ellipsoid_name].data.elements[0].stiffness == pytest.approx(3.0)
    fore2 = metas[fore_name]
    fp2 = fore2.musclerig_primitive
    assert fp2.deformable and fp2.reference_dof == "r_elbow_flexion" and fp2.reference_bone == "r_elbow"
    assert (fp2.angle_min, fp2.angle_default, fp2.angle_max) == pytest.approx((-0.4, 0.1, 2.2))
    for (c0, R0, a0), st in zip(fore_states, (fp2.at_min, fp2.at_default, fp2.at_max)):
        c1, R1, a1 = state_world(fore2, st)
        assert st.is_set and np.abs(c1 - c0).max() < 1e-4 and same_axes(R0, a0, R1, a1)
    skins = [o for o in bpy.data.objects if o.type == "MESH" and o.musclerig_skin.armature is not None]
    assert len(skins) == 1
    s2 = skins[0].musclerig_skin
    for name, value in settings.items():
        assert getattr(s2, name) == pytest.approx(value, rel=1e-6), name
    assert bpy.data.objects["radius_bone"].musclerig_part.groups == {"RIGHT_LOWER_ARM", "ROOT"}
    assert bpy.data.objects["biceps"].musclerig_part.groups == {"RIGHT_UPPER_ARM", "RIGHT_SHOULDER"}
    # The imported skin runs: its mesh has the settings' topology and the frame step has no error.
    bpy.context.scene.frame_set(1)
    assert s2.error == "" and len(skins[0].data.vertices) > 0


def test_import_places_primitives_through_their_dof_nodes(addon, tmp_path):
    """The default body's primitives written on their joints' first DOF nodes import where the
    default body puts them, and the file's skin settings make the skin; a bad group names its line."""
    from addon.io import model_io
    from musclerig import model, skin
    from musclerig.skeleton import load_skeleton
    sk = load_skeleton(str(SAMPLES / "newton.tpl")).skeleton
    state = sk.state()
    sk.forward(state)
    natives = skin.default_primitives(sk, state)
    instances = [model.make_instance("skeleton", 1, [model.make_field("template", model.Quoted("newton.tpl"))])]
    for k, p in enumerate(natives):
        d = sk.joint_dof_adr[p.frame]
        M = np.asarray(state.dof_frame[d]).T @ np.asarray(state.joint_frame[p.frame])
        shape = model.ShapeSpec(tuple(M @ p.shape.centre), tuple(p.shape.axes),
                                skin._matrix_quat(M @ skin._quat_matrix(p.shape.rotation)))
        spec = model.PrimitiveSpec(400 + k, p.name, p.kind, sk.dof_names[d], N.skin_groups_text(p.groups).split(", "),
                                   shape)
        instances.append(model.primitive_instance(spec))
    instances.append(model.skin_instance({"rays": 10, "ray_length": 250.0}))
    path = tmp_path / "body.M"
    path.write_text(model.model_file_text(str(path), instances))
    shutil.copy(SAMPLES / "newton.tpl", tmp_path / "newton.tpl")
    shutil.copy(SAMPLES / "newton.jts", tmp_path / "newton.jts")
    assert model_io.import_model(bpy.context, str(path)) == []
    arm = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    A = np.array(arm.matrix_world)
    O, R = skin.joint_frames(sk, state)
    for p in natives:
        o = bpy.data.objects[p.name]
        expected = A[:3, :3] @ ((O[p.frame] + R[p.frame] @ p.shape.centre) / 1000) + A[:3, 3]
        c, Rw, a = world_shape(o)
        assert np.abs(c - expected).max() < 1e-6, p.name
        assert same_axes(A[:3, :3] @ R[p.frame] @ skin._quat_matrix(p.shape.rotation), np.asarray(p.shape.axes) / 1000,
                         Rw, a), p.name
        assert o.parent_bone == sk.joint_names[p.frame]
    (sk_obj,) = [o for o in bpy.data.objects if o.type == "MESH" and o.musclerig_skin.armature == arm]
    assert sk_obj.musclerig_skin.rays == 10 and sk_obj.musclerig_skin.ray_length == pytest.approx(0.25)
    bpy.context.scene.frame_set(1)
    assert sk_obj.musclerig_skin.error == ""

    bad = tmp_path / "bad.M"
    bad.write_text('inst model 1 { name "p" , type metaball , parent joint r_elbow_flexion ,\n'
                   ' group r_forearm , origin 0 0 0 , axes 10 10 10 , } ;\n')
    with pytest.raises(RuntimeError, match=r"bad\.M:2: unknown skin group 'r_forearm'"):
        bpy.ops.musclerig.import_model(filepath=str(bad))
