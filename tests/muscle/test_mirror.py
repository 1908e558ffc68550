"""Mirror Muscle in the real bpy: on the BODY skeleton and on a Rigify rig the twin's points,
control points and wrap sit at the mirror images of the original's (within 0.01 mm), on the
mirrored bones, named in the rig's convention; the rest shapes mirror within 0.01 mm. At a mirrored
pose the twin's bound mesh carried on the mirror image of the original's grid is the mirror image of
the original's mesh within 1 micron (float32 rounding a metre and a half from the origin, and the
rest grids' own 0.2 microns): the mesh follows its grid by bilinear quads in frames that do not
depend on which way the grid's rays turn. The shapes shown mirror as closely as the two grids do
(the quasi-static solves stop within a few microns of equilibrium): within 10 microns."""

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="bpy (Blender as a module) is part of the dev environment; see make setup")

from muscle_scenes import world_vertices  # noqa: E402


def reflect(arm, P):
    """The armature's mirror (its plane x = 0) of world points [n, 3]."""
    M = np.array(arm.matrix_world) @ np.diag([-1.0, 1, 1, 1]) @ np.linalg.inv(np.array(arm.matrix_world))
    return np.asarray(P) @ M[:3, :3].T + M[:3, 3]


def mirror_pose(arm, bone, other):
    """Poses `other` as the armature's mirror image of `bone`'s pose (its turn from rest, reflected,
    applied to its own rest)."""
    from mathutils import Matrix
    S = Matrix.Diagonal((-1.0, 1.0, 1.0, 1.0))
    a, b = arm.pose.bones[bone], arm.pose.bones[other]
    turn = a.matrix @ a.bone.matrix_local.inverted()
    b.matrix = S @ turn @ S @ b.bone.matrix_local
    bpy.context.view_layer.update()


def mirrored_nodes(arm, grid, nodes_mm, mm=1000.0):
    """The mirror image (world mm, `mm` a scene unit) of grid nodes [n, 3], renumbered as the twin's
    grid numbers them: its ray 0 is the image of ray 0 and its rays turn the other way round the axis."""
    S, P = grid.slices, grid.points
    X = np.asarray(nodes_mm, dtype=np.float64)
    rings = X[1:-1].reshape(S, P, 3)[:, (-np.arange(P)) % P]
    Y = np.concatenate([X[:1], rings.reshape(-1, 3), X[-1:]])
    return reflect(arm, Y / mm) * mm


def line_points(obj):
    return [(p.target.parent_bone, np.array(p.target.matrix_world.translation)) for line in obj.musclerig_muscle.lines
            for p in line.points]


def check_mirror(arm, original, twin):
    assert twin.musclerig_muscle.error == "" and twin.musclerig_muscle.enabled
    a, b = line_points(original), line_points(twin)
    assert len(a) == len(b)
    from musclerig.naming import mirror_name
    for (bone_a, pa), (bone_b, pb) in zip(a, b):
        assert bone_b == (mirror_name(bone_a) or bone_a)
        assert np.abs(reflect(arm, [pa])[0] - pb).max() < 1e-5  # 0.01 mm
    wa = [w.target for line in original.musclerig_muscle.lines for w in line.wraps]
    wb = [w.target for line in twin.musclerig_muscle.lines for w in line.wraps]
    for x, y in zip(wa, wb):
        assert np.abs(reflect(arm, [np.array(x.matrix_world.translation)])[0] -
                      np.array(y.matrix_world.translation)).max() < 1e-5


def test_mirror_on_the_body_skeleton(addon):
    assert bpy.ops.musclerig.add_body_skeleton() == {"FINISHED"}
    arm = bpy.context.active_object
    bpy.context.scene.frame_set(1)
    assert bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone="r_shoulder",
                                                  insertion_bone="r_elbow", radius=0.025, offset=0.01,
                                                  name="r_biceps") == {"FINISHED"}
    biceps = bpy.data.objects["r_biceps"]
    biceps.musclerig_muscle.mode = "QUASI_STATIC"
    bpy.context.view_layer.objects.active = biceps
    assert bpy.ops.musclerig.add_control_point(bone="r_shoulder") == {"FINISHED"}
    biceps.select_set(True)
    assert bpy.ops.musclerig.mirror_muscle() == {"FINISHED"}
    twin = bpy.data.objects["l_biceps"]
    check_mirror(arm, biceps, twin)
    # Rest shapes mirror each other, and so do the shapes at a mirrored pose.
    bpy.context.scene.frame_set(2)
    assert np.abs(reflect(arm, world_vertices(biceps)) - world_vertices(twin)).max() < 1e-5
    # (BODY's left and right DOF axes are not exact mirrors in newton.tpl, so the mirrored-pose
    # check runs on the symmetric Rigify rig below.)


def test_mirror_on_a_rigify_rig_and_what_cannot_be_mirrored(addon):
    from muscle_scenes import rigify_biceps
    arm, biceps = rigify_biceps(frames=10)
    bpy.context.view_layer.objects.active = biceps
    assert bpy.ops.musclerig.add_wrap_surface(bone="upper_arm.R", kind="CYLINDER", radius=0.01,
                                              axis=(1.0, 0.0, 0.0)) == {"FINISHED"}
    arm.animation_data_clear()  # this test poses the rig by hand
    for pb in arm.pose.bones:  # the rest pose
        pb.matrix_basis.identity()
    bpy.context.scene.frame_set(1)
    biceps.select_set(True)
    assert bpy.ops.musclerig.mirror_muscle() == {"FINISHED"}
    twin = bpy.data.objects["biceps.mirrored"]  # no side in the name: a plain suffix
    check_mirror(arm, biceps, twin)
    assert twin.musclerig_muscle.lines[0].points[0].target.parent_bone == "upper_arm.L"
    for obj in (biceps, twin):
        obj.musclerig_muscle.mode = "QUASI_STATIC"
    bpy.context.scene.frame_set(2)
    assert np.abs(reflect(arm, world_vertices(biceps)) - world_vertices(twin)).max() < 1e-5  # the rest shapes
    # A mirrored pose (the left forearm turned as the mirror of the right) gives mirrored shapes.
    rest = world_vertices(biceps)
    arm.pose.bones["forearm.R"].rotation_mode = "XYZ"
    arm.pose.bones["forearm.R"].rotation_euler = (1.1, 0.0, 0.0)
    bpy.context.view_layer.update()
    mirror_pose(arm, "forearm.R", "forearm.L")
    bpy.context.scene.frame_set(3)
    assert np.abs(world_vertices(biceps) - rest).max() > 0.005  # it bent
    for (_, pa), (_, pb) in zip(line_points(biceps), line_points(twin)):
        assert np.abs(reflect(arm, [pa])[0] - pb).max() < 1e-5
    # The twin's binding (made as its runtime makes it) carries the mirror image of the original's
    # grid to the mirror image of the original's mesh, to rounding, though the twin's rays turn the
    # other way round its axis; 0.24 microns here.
    from addon.muscle import runtime
    import musclerig_native as N
    ra, rb = runtime.RUNTIME[biceps.name], runtime.RUNTIME[twin.name]
    meshes = []
    twin_nodes = mirrored_nodes(arm, ra.grid, ra.shown_nodes, ra.mm)
    for obj, rt, nodes in ((biceps, ra, ra.shown_nodes), (twin, rb, twin_nodes)):
        out = np.empty((len(obj.data.vertices), 3), dtype=np.float32)
        N.bind_surface(rt.grid, runtime.rest_world_mm(obj, rt.mm)).deform_nodes_into(rt.grid, nodes, out)
        meshes.append(out.astype(np.float64) / rt.mm)  # scene units
    exact = np.abs(reflect(arm, meshes[0]) - meshes[1]).max()
    assert exact < 1e-6, f"the binding on mirrored grids: {exact} m"
    # The shapes shown mirror to rounding (float32 world coordinates 1.5 m from the origin): the
    # volume is kept over both triangulations of every quad, so its projection is mirror-symmetric.
    grids = np.abs(twin_nodes - rb.shown_nodes).max() / ra.mm
    worst = np.abs(reflect(arm, world_vertices(biceps)) - world_vertices(twin)).max()
    assert grids < 1e-6 and worst < 1e-6, f"mirrored pose, mirrored shape: {worst} m, grids {grids} m"
    for pb in arm.pose.bones:
        pb.matrix_basis.identity()
    # A posed rig is refused, naming the bone.
    arm.pose.bones["forearm.R"].rotation_euler.x = 0.5
    with pytest.raises(RuntimeError, match="bone 'forearm.R' is posed"):
        bpy.ops.musclerig.mirror_muscle()


def test_mirror_the_sample_arms_biceps_on_the_body_skeleton(addon):
    """The bundled arm sample's biceps (samples/arm/arm.M: two heads, the long one over a control
    point) mirrored onto the left arm: every point at the mirror of the original's within 0.01 mm,
    on the mirrored bones, named in BODY's convention, and the rest shapes mirrored."""
    from conftest import SAMPLES
    assert bpy.ops.musclerig.import_model(filepath=str(SAMPLES / "arm" / "arm.M")) == {"FINISHED"}
    arm = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    bpy.context.scene.frame_set(1)
    heads = [bpy.data.objects[n] for n in ("r_biceps_long_head", "r_biceps_short_head")]
    assert sum(len(line.points) for h in heads for line in h.musclerig_muscle.lines) > 4  # a control point
    bpy.ops.object.select_all(action="DESELECT")
    for h in heads:
        h.select_set(True)
    bpy.context.view_layer.objects.active = heads[0]
    assert bpy.ops.musclerig.mirror_muscle() == {"FINISHED"}
    for h in heads:
        twin = bpy.data.objects[h.name.replace("r_", "l_", 1)]
        check_mirror(arm, h, twin)
        assert all(p.target.parent_bone.startswith("l_") for line in twin.musclerig_muscle.lines for p in line.points)
    bpy.context.scene.frame_set(2)
    for h in heads:
        twin = bpy.data.objects[h.name.replace("r_", "l_", 1)]
        assert np.abs(reflect(arm, world_vertices(h)) - world_vertices(twin)).max() < 1e-5


def rigify_pair(wrap: bool):
    """Rigify's biceps (over a cylinder wrap on the upper arm with `wrap`) and its mirrored twin,
    made with the rig in its rest pose and its animation cleared (the tests pose it by hand)."""
    from muscle_scenes import rigify_biceps
    arm, biceps = rigify_biceps(frames=10)
    if wrap:
        bpy.context.view_layer.objects.active = biceps
        assert bpy.ops.musclerig.add_wrap_surface(bone="upper_arm.R", kind="CYLINDER", radius=0.01,
                                                  axis=(1.0, 0.0, 0.0)) == {"FINISHED"}
    arm.animation_data_clear()
    for pb in arm.pose.bones:
        pb.matrix_basis.identity()
    bpy.context.scene.frame_set(1)
    biceps.select_set(True)
    assert bpy.ops.musclerig.mirror_muscle() == {"FINISHED"}
    return arm, biceps, bpy.data.objects["biceps.mirrored"]


def test_without_wraps_a_mirrored_pose_gives_the_mirrored_shape_to_rounding(addon):
    """Rigify's biceps and its twin, quasi-static, no wrap surface: at mirrored elbow angles the
    meshes mirror within 1e-6 m (measured 0.1 to 0.7 um: float32 world coordinates 1.5 m from the
    origin)."""
    arm, biceps, twin = rigify_pair(wrap=False)
    for obj in (biceps, twin):
        obj.musclerig_muscle.mode = "QUASI_STATIC"
    rest = None
    for k, angle in enumerate((0.0, 0.5, 1.1, 1.6)):
        arm.pose.bones["forearm.R"].rotation_mode = "XYZ"
        arm.pose.bones["forearm.R"].rotation_euler = (angle, 0.0, 0.0)
        bpy.context.view_layer.update()
        mirror_pose(arm, "forearm.R", "forearm.L")
        bpy.context.scene.frame_set(2 + k)
        shape = world_vertices(biceps)
        rest = shape if rest is None else rest
        worst = np.abs(reflect(arm, shape) - world_vertices(twin)).max()
        assert worst < 1e-6, (angle, worst)
    assert np.abs(shape - rest).max() > 0.005  # it bent


def test_a_dynamic_mirrored_pair_stays_mirrored_through_time(addon):
    """Dynamic, jiggle 1, over a cylinder wrap: the right elbow keyed 0 to 1.35 rad over 10 frames and
    the left one keyed as its mirror; played from the start frame, every frame's meshes mirror within
    1e-6 m (measured at most 0.28 um)."""
    arm, biceps, twin = rigify_pair(wrap=True)
    for obj in (biceps, twin):
        obj.musclerig_muscle.mode = "DYNAMIC"
        obj.musclerig_muscle.jiggle = 1.0
    right, left = arm.pose.bones["forearm.R"], arm.pose.bones["forearm.L"]
    right.rotation_mode, left.rotation_mode = "XYZ", "QUATERNION"
    for f in range(1, 11):
        right.rotation_euler = (0.15 * (f - 1), 0.0, 0.0)
        bpy.context.view_layer.update()
        mirror_pose(arm, "forearm.R", "forearm.L")
        right.keyframe_insert("rotation_euler", frame=f)
        left.keyframe_insert("rotation_quaternion", frame=f)
    first = None
    for f in range(1, 11):
        bpy.context.scene.frame_set(f)
        shape = world_vertices(biceps)
        first = shape if first is None else first
        worst = np.abs(reflect(arm, shape) - world_vertices(twin)).max()
        assert worst < 1e-6, (f, worst)
    assert np.abs(shape - first).max() > 0.005  # it moved
