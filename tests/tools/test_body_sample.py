"""The full-body sample (samples/body): the thesis's counts (section 5.5: 33 muscles as 105 fusiform
parts on 186 action lines) read back from body.M, every part in a skin group on its own side, the
generator reproducing the committed files byte for byte, parts not crossing through each other, and
the model in the real bpy: every muscle running without error at rest and in a walk, under a skin
that is closed."""

import math

import numpy as np
import pytest

import musclerig_native as N
from musclerig import model

from conftest import SAMPLES

BODY = SAMPLES / "body"
MODEL = BODY / "body.M"


@pytest.fixture(scope="module")
def loaded():
    return model.load_model(str(MODEL))


def shaped(m):
    return [line for line in m.lines if line.mms >= 0]


def test_the_thesis_counts_are_read_back_from_the_model_file(loaded):
    spec = loaded.spec
    assert loaded.warnings == [] and spec.ignored == []
    assert len(spec.muscles) == 33
    assert sum(len(shaped(m)) for m in spec.muscles) == 105
    assert sum(len(m.lines) for m in spec.muscles) == 186
    assert spec.skin is not None and spec.primitives
    # Every part has its shape file, a closed mesh.
    files = {spec.mms[line.mms].file for m in spec.muscles for line in shaped(m)}
    assert len(files) == 105
    for f in files:
        V, F = N.read_mesh(str(BODY / f))
        N.validate_closed_mesh(np.asarray(V, dtype=np.float64), F, f)


def test_every_part_is_in_skin_groups_of_its_own_side(loaded):
    names = set(N.skin_group_names())
    sides = {"right": "left_", "left": "right_"}
    by_name = {m.name: m for m in loaded.spec.muscles}
    for m in loaded.spec.muscles:
        assert m.groups and set(m.groups) <= names, m.name
        side = m.name.split("_")[0]
        if side in sides:  # a paired muscle: its twin has the mirrored groups, and none of its own
            assert not any(g.startswith(sides[side]) for g in m.groups), (m.name, m.groups)
            twin = by_name[m.name.replace(side, "left" if side == "right" else "right", 1)]
            assert sorted(g.replace("right_", "left_") for g in m.groups) == \
                sorted(g.replace("right_", "left_") for g in twin.groups)
        else:
            assert not any(g.startswith(("left_", "right_")) for g in m.groups), (m.name, m.groups)
    for p in loaded.spec.primitives:
        assert p.groups and set(p.groups) <= names, p.name


def test_the_generator_reproduces_the_committed_files():
    from tools import make_body_sample
    written = make_body_sample.build()
    assert (written.muscles, written.parts, written.lines) == (33, 105, 186)
    committed = {str(p.relative_to(BODY)) for p in BODY.rglob("*") if p.is_file()}
    assert committed == set(written.files)
    for rel, text in written.files.items():
        assert (BODY / rel).read_text(encoding="utf-8") == text, rel


def test_parts_do_not_cross_through_each_other():
    from tools import make_body_sample
    shapes = make_body_sample.shapes()
    muscle = {}
    for side, m in make_body_sample.sided_muscles():
        for part in m.parts:
            muscle[f"{make_body_sample.muscle_name(side, m)}_{part.name}"] = m.name
    assert len(shapes) == 105
    for frac, a, b in make_body_sample.overlaps(shapes, 0.0):
        # Heads of one muscle merge (as the triceps' do); parts of different muscles only touch.
        limit = 0.4 if muscle[a] == muscle[b] else 0.1
        assert frac < limit, f"{frac:.0%} of '{a}' lies inside '{b}'"


def _faces(obj):
    F = np.empty(3 * len(obj.data.polygons), dtype=np.int32)
    obj.data.polygons.foreach_get("vertices", F)
    return F.reshape(-1, 3)


def test_the_model_runs_in_blender_at_rest_and_walking_under_a_closed_skin(addon):
    import bpy
    from addon import status
    from addon.muscle import runtime
    from addon.skeleton.armature import key_dofs
    from muscle_scenes import in_frame_of, world_vertices
    from tools import demo_body
    assert bpy.ops.musclerig.import_model(filepath=str(MODEL)) == {"FINISHED"}
    scene = bpy.context.scene
    arm = next(o for o in scene.objects if o.type == "ARMATURE")
    muscles = runtime.muscle_objects(scene)
    assert len(muscles) == 105 and sum(len(o.musclerig_muscle.lines) for o in muscles) == 186
    assert len({o["musclerig_model_id"] for o in muscles}) == 33
    # Each part is named after its shape file (a muscle of one part after the muscle) and carries
    # its own action lines: its shaped line, then the extra lines that follow it in the file, each
    # with its control points.
    from tools import make_body_sample
    table = {}
    for side, m in make_body_sample.sided_muscles():
        name = make_body_sample.muscle_name(side, m)
        for part in m.parts:
            table[name if len(m.parts) == 1 else f"{name}_{part.name}"] = [len(line.points) for line in part.lines]
    assert {o.name: [len(line.points) for line in o.musclerig_muscle.lines] for o in muscles} == table
    assert all(not line.drives_shape for o in muscles for line in o.musclerig_muscle.lines[1:])
    (skin,) = [o for o in scene.objects if o.type == "MESH" and o.musclerig_skin.enabled]
    F = _faces(skin)
    assert N.mesh_edge_report(F)["closed"]
    scene.frame_start, scene.frame_end = 1, 3
    key_dofs(arm, {name: 0.0 for name in demo_body.walk_pose(0.0)}, 1)
    strides = {2: demo_body.walk_pose(math.pi / 2), 3: demo_body.walk_pose(-math.pi / 4)}
    for frame, pose in strides.items():
        key_dofs(arm, pose, frame)
    rest = {}
    for frame in (1, 2, 3):
        scene.frame_set(frame)
        failed = {o.name: o.musclerig_muscle.error for o in muscles if o.musclerig_muscle.error}
        assert failed == {} and not status.ERRORS, (failed, status.ERRORS)
        # body.M makes every part quasi-static (each of its 105 mms says `mode quasi-static`): each frame,
        # met for the first time, is solved on its own line.
        assert MODEL.read_text().count("mode quasi-static ,") == len(muscles)
        assert {o.musclerig_muscle.mode for o in muscles} == {"QUASI_STATIC"}
        assert {runtime.RUNTIME[o.name].last_decision for o in muscles} == {"static"}, frame
        assert skin.musclerig_skin.error == "" and "Skin" not in status.WARNINGS, status.WARNINGS.get("Skin")
        V = world_vertices(skin)
        assert np.isfinite(V).all()
        # Closed and outward: tens of litres (m^3), every face kept.
        vol = float(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6)
        assert 0.04 < vol < 0.12, (frame, vol)
        # Uncut standing; in a stride a few small pairs where a leg's junction creases in front of
        # the hip and in the crotch (docs/skin.md, known limitations).
        cuts = N.mesh_self_intersections(V * 1000, F, 50)
        assert len(cuts) <= (0 if frame == 1 else 10), (frame, len(cuts))
        # Each part seen from its origin's bone (which carries it rigidly at any pose).
        shapes = {o.name: in_frame_of(o, o.musclerig_muscle.lines[0].points[0].target) for o in muscles}
        if frame == 1:
            rest = shapes
            continue
        # The parts spanning the swinging hips, knees, shoulders and elbows follow the bones they
        # insert on, and change shape doing so; those of the trunk, which only the pelvis's and
        # the chest's small turns move, by millimetres.
        change = {n: float(np.abs(shapes[n] - rest[n]).max()) for n in rest}  # mm
        changed = {n for n, c in change.items() if c > 3.0}
        for limb in ("quadriceps_femoris", "biceps_femoris", "triceps_surae", "gluteus_maximus",
                     "biceps_brachii", "triceps_brachii", "deltoid"):
            parts = [n for n in rest if limb in n]
            assert sum(n in changed for n in parts) >= len(parts) // 2, (frame, limb, sorted(changed & set(parts)))
        trunk = [n for n in rest if "rectus_abdominis" in n or "trapezius" in n]
        assert max(change[n] for n in trunk) < 20.0, {n: round(change[n], 1) for n in trunk}
