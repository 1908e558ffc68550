"""Bake Shape Keys in the real bpy: a biceps on the BODY elbow sampled over elbow flexion and kept
as shape keys on a skinned `<muscle>.shapes` mesh, driven by the elbow bone's rotation.

Measured on the meshes while the whole rig walks 1 m and turns 90 degrees as the elbow flexes
0 -> 2 rad (frames 1-41; the five samples 0, 0.5, 1, 1.5, 2 rad fall on frames 1, 11, 21, 31, 41):
- at the sample angles the evaluated shapes mesh equals the quasi-static simulated muscle to
  2e-6 of the muscle's length (measured: at most 1.2e-6, 0.34 um: Blender's float32 skinning at
  the rig's 1.4 m from its origin);
- between samples, with the default fitted skinning and 5 samples over 115 degrees, within 1% of
  the muscle's length (measured: 1.5 mm on a 287 mm muscle, 0.52%), and never more than the gap
  the bake reports from its own midpoint solves by more than a tenth;
- a bound character mesh's baked push (up to 3.7 mm) equals its live push at the samples (measured
  0.12 um), and between them stays within the gap the bake reports (measured: 0.064 mm);
- a glTF export holds the morph targets and, baked from the drivers, their weights per frame.
"""

import json
import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="bpy (Blender as a module) is part of the dev environment; see make setup")

from muscle_scenes import body_arm, mesh_coords, rigify_biceps, sleeve, world_vertices  # noqa: E402
from addon import compat  # noqa: E402  (F-Curves of Blender 4.5 and 5.x alike)

SAMPLES = np.linspace(0.0, 2.0, 5)
SAMPLE_FRAMES = (1, 11, 21, 31, 41)
FLEX = [(1, 0.0), (41, 2.0)]            # 0.05 rad a frame
TRAVEL = (1, 41, 1.0, math.pi / 2)      # the rig walks 1 m and turns 90 degrees meanwhile


def evaluated_world(obj):
    """The depsgraph-evaluated mesh (modifiers, shape keys) in the world, metres, float64."""
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    me = ev.to_mesh()
    co = np.empty(3 * len(me.vertices), dtype=np.float32)
    me.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    m = np.array(ev.matrix_world)
    return co.reshape(-1, 3).astype(np.float64) @ m[:3, :3].T + m[:3, 3]


def length(points):
    """A muscle's length: its extent along its principal axis."""
    c = points - points.mean(axis=0)
    axis = np.linalg.svd(c, full_matrices=False)[2][0]
    return float(np.ptp(c @ axis))


def elbow(arm):
    item = arm.data.musclerig.dofs["r_elbow_flexion"]
    return arm.pose.bones[item.bone].rotation_euler[item.channel]


def bake(muscles, dofs="r_elbow_flexion", count=5, lo=0.0, hi=2.0, **kw):
    from addon.muscle import shape_keys
    return shape_keys.bake_shape_keys(bpy.context, muscles, shape_keys.parse_dof_list(dofs), count,
                                      [(lo, hi)], **kw)


def scrub(arm, muscle, shapes, frames):
    """Per frame the largest distance (m) between the shapes mesh and the muscle."""
    out = {}
    for f in frames:
        bpy.context.scene.frame_set(f)
        out[f] = float(np.linalg.norm(evaluated_world(shapes) - world_vertices(muscle), axis=1).max())
    return out


def test_shape_keys_replay_the_quasi_static_muscle_on_a_walking_rig(addon, tmp_path):
    from addon.muscle import shape_keys
    arm, muscle = body_arm(FLEX, frames=41, travel=TRAVEL, mode="DYNAMIC")
    scene = bpy.context.scene
    scene.frame_set(21)  # mid-shot: the rig moved, turned and bent its elbow
    before = mesh_coords(muscle).copy()
    angle = elbow(arm)
    result = bake([muscle])
    # The user's muscle, pose and frame are as they were.
    assert scene.frame_current == 21 and elbow(arm) == angle
    assert muscle.musclerig_muscle.mode == "DYNAMIC" and muscle.musclerig_muscle.error == ""
    assert np.array_equal(mesh_coords(muscle), before)
    assert not muscle.musclerig_muscle.baked
    shapes = bpy.data.objects[result.shapes[0].name]
    assert shapes.name == "biceps.shapes" and not shapes.musclerig_muscle.enabled
    keys = shapes.data.shape_keys.key_blocks
    assert [k.name for k in keys][1:] == [f"r_elbow_flexion {k} ({math.degrees(v):.1f} deg)"
                                         for k, v in enumerate(SAMPLES[1:], 1)]
    assert shapes.parent == arm and shapes.modifiers[0].type == "ARMATURE"
    assert {g.name for g in shapes.vertex_groups} == {"r_shoulder", "r_elbow"}
    for fc in shapes.data.shape_keys.animation_data.drivers:  # no expression: plays with scripts off
        assert fc.driver.type == "AVERAGE" and fc.driver.variables[0].type == "TRANSFORMS"

    # The reference: the same muscle solved quasi-statically by the frame pipeline.
    muscle.musclerig_muscle.mode = "QUASI_STATIC"
    size = length(world_vertices(muscle))
    gaps = scrub(arm, muscle, shapes, range(1, 42))
    assert muscle.musclerig_muscle.error == ""
    at_samples = max(gaps[f] for f in SAMPLE_FRAMES)
    between = max(g for f, g in gaps.items() if f not in SAMPLE_FRAMES)
    assert at_samples < 2e-6 * size, (at_samples, size)
    assert between < 0.01 * size, (between, size)
    reported = result.shapes[0].between_mm / 1000.0
    assert reported > 0.5 * between and between < 1.1 * reported, (between, reported)
    # The keys did the work: the skinning alone is millimetres off at full flexion.
    for k in keys:
        k.mute = True
    scene.frame_set(41)
    assert np.linalg.norm(evaluated_world(shapes) - world_vertices(muscle), axis=1).max() > 0.002
    for k in keys:
        k.mute = False

    # Saved (at frame 31) and reopened with scripts off (drivers without Python): the same shapes,
    # the keys following the elbow again when the frame changes.
    kept = {}
    for f in (16, 31):
        scene.frame_set(f)
        kept[f] = evaluated_world(shapes)
    path = tmp_path / "shapes.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path), use_scripts=False)
    shapes = bpy.data.objects["biceps.shapes"]
    for f in (16, 31):
        bpy.context.scene.frame_set(f)
        assert np.abs(evaluated_world(shapes) - kept[f]).max() < 1e-9, f
    assert np.abs(kept[16] - kept[31]).max() > 0.01
    assert shapes[shape_keys.SHAPES_TAG] == "biceps"


def test_two_muscles_baked_again_replaced_and_removed(addon):
    from addon.skeleton.armature import set_dofs
    arm, muscle = body_arm(FLEX, frames=41, mode="QUASI_STATIC")
    assert bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone="r_shoulder",
                                                  insertion_bone="r_elbow", radius=0.015, offset=0.03,
                                                  name="brachialis") == {"FINISHED"}
    other = bpy.data.objects["brachialis"]
    other.musclerig_muscle.mode = "QUASI_STATIC"
    scene = bpy.context.scene
    scene.frame_set(1)
    muscle.select_set(True)
    other.select_set(True)
    bpy.context.view_layer.objects.active = muscle
    # The operator's defaults: the DOF of the insertion's bone over the bone's limits, 5 samples.
    assert bpy.ops.musclerig.bake_shape_keys() == {"FINISHED"}
    first = bpy.data.objects["biceps.shapes"]
    assert [k.name for k in first.data.shape_keys.key_blocks][1:] == [
        "r_elbow_flexion 1 (14.3 deg)", "r_elbow_flexion 2 (57.3 deg)", "r_elbow_flexion 3 (100.3 deg)",
        "r_elbow_flexion 4 (143.2 deg)"]  # the BODY elbow's limits: -0.5 to 2.5 rad
    set_dofs(arm, {"r_elbow_flexion": 2.5})  # a sample: both shapes are their muscles
    bpy.context.view_layer.update()
    from addon import pipeline
    pipeline.evaluate(scene, bpy.context.evaluated_depsgraph_get())
    for m in (muscle, other):
        shapes = bpy.data.objects[f"{m.name}.shapes"]
        gap = np.linalg.norm(evaluated_world(shapes) - world_vertices(m), axis=1).max()
        assert gap < 2e-6 * length(world_vertices(m)), (m.name, gap)
    set_dofs(arm, {"r_elbow_flexion": 0.0})
    bake([muscle], count=4)
    assert [o.name for o in bpy.data.objects if o.name.startswith("biceps.shapes")] == ["biceps.shapes"]
    assert len(first.data.shape_keys.key_blocks) == 4 and "biceps.shapes" in bpy.data.meshes
    assert bpy.ops.musclerig.remove_shape_keys() == {"FINISHED"}  # the selected muscles' shapes
    assert not any(n in bpy.data.objects or n in bpy.data.meshes for n in ("biceps.shapes", "brachialis.shapes"))
    assert muscle.musclerig_muscle.enabled and other.musclerig_muscle.enabled


def test_a_bound_character_mesh_plays_its_push_from_the_keys(addon):
    arm, muscle = body_arm(FLEX, frames=41, travel=TRAVEL, radius=0.03, mode="QUASI_STATIC")
    scene = bpy.context.scene
    scene.frame_set(1)
    char = sleeve(arm, name="Character", radius=0.04, rings=16, around=32)
    # Bake Shape Keys bakes a bound mesh's radial push: it gives the binding no skinning, which Ride
    # (the default Mode since issue 20) needs, so the mesh is bound in Push mode, whose live key the
    # baked keys must reproduce.
    char.musclerig_bound.mode = 0
    bpy.context.view_layer.objects.active = char
    assert bpy.ops.musclerig.bind_to_muscles() == {"FINISHED"}
    result = bake([muscle])
    report = result.characters[0]
    reported = report.between_mm
    assert report.name == "Character" and report.keys == 5  # the push at the base pose, and one key per further sample
    kb = char.data.shape_keys.key_blocks
    bulge = kb[char.musclerig_bound.key_name]
    assert bulge.mute  # the live key is muted: the mesh plays the baked keys
    baked = [k for k in kb if k.name.startswith("MuscleRig ") and k != bulge]

    def show(live):
        bulge.mute = not live
        for k in baked:
            k.mute = live
        bpy.context.view_layer.update()
        return evaluated_world(char)

    pushes, gaps = [], {}
    for f in range(1, 42):
        scene.frame_set(f)  # the bound stage writes the live push into the (muted) bulge key
        live, played = show(True), show(False)
        for k in baked + [bulge]:
            k.mute = True
        bpy.context.view_layer.update()
        pushes.append(float(np.linalg.norm(live - evaluated_world(char), axis=1).max()))
        gaps[f] = float(np.linalg.norm(played - live, axis=1).max())
        show(False)
    assert max(pushes) > 0.001  # the biceps pushes the sleeve out by a millimetre or more
    assert max(gaps[f] for f in SAMPLE_FRAMES) < 1e-6
    assert max(gaps.values()) < 1.1 * reported / 1000.0 + 1e-6, (max(gaps.values()), reported)
    # Binding it again while it holds the baked push is refused by name (it would push twice).
    with pytest.raises(RuntimeError, match="'Character' holds muscle shape keys baked from its binding"):
        bpy.ops.musclerig.bind_to_muscles()
    # Removing the keys gives the mesh back its live push.
    bpy.context.view_layer.objects.active = char
    assert bpy.ops.musclerig.remove_shape_keys() == {"FINISHED"}
    kb = char.data.shape_keys.key_blocks
    assert not kb[char.musclerig_bound.key_name].mute
    assert [k.name for k in kb] == ["Basis", char.musclerig_bound.key_name]
    assert not char.data.shape_keys.animation_data or not len(char.data.shape_keys.animation_data.drivers)


def _accessor(doc, folder, index):
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    data = (folder / doc["buffers"][view["buffer"]]["uri"]).read_bytes()
    width = {"SCALAR": 1, "VEC3": 3}[acc["type"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    return np.frombuffer(data, dtype=np.float32, count=acc["count"] * width, offset=start).reshape(acc["count"], width)


def test_a_gltf_export_holds_the_morph_targets_with_their_weights_animated(addon, tmp_path):
    import addon_utils
    from addon.muscle import shape_keys
    addon_utils.enable("io_scene_gltf2", default_set=True)
    arm, muscle = body_arm(FLEX, frames=41, travel=TRAVEL, mode="QUASI_STATIC")
    scene = bpy.context.scene
    scene.frame_set(1)
    shapes = bpy.data.objects[bake([muscle]).shapes[0].name]
    names = [k.name for k in shapes.data.shape_keys.key_blocks][1:]
    for o in bpy.context.selected_objects:
        o.select_set(False)
    arm.select_set(True)
    shapes.select_set(True)
    path = tmp_path / "biceps.gltf"
    assert bpy.ops.export_scene.gltf(filepath=str(path), export_format="GLTF_SEPARATE", use_selection=True,
                                     export_animations=True, export_morph=True, export_morph_animation=True,
                                     export_skins=True) == {"FINISHED"}
    doc = json.loads(path.read_text())
    mesh = next(m for m in doc["meshes"] if m["name"] == "biceps.shapes")
    assert mesh["extras"]["targetNames"] == names
    assert all(len(p["targets"]) == len(names) for p in mesh["primitives"])
    # The targets are the keys' offsets (lengths per vertex do not depend on the axis conversion).
    keys = shapes.data.shape_keys.key_blocks
    basis = np.array([d.co[:] for d in keys[0].data])
    for j, name in enumerate(names):
        delta = np.array([d.co[:] for d in keys[name].data]) - basis
        target = _accessor(doc, tmp_path, mesh["primitives"][0]["targets"][j]["POSITION"])
        assert abs(np.linalg.norm(target, axis=1).max() - np.linalg.norm(delta, axis=1).max()) < 1e-6
    node = next(i for i, n in enumerate(doc["nodes"]) if n.get("mesh") == doc["meshes"].index(mesh))
    channels = [(a, c) for a in doc["animations"] for c in a["channels"]
                if c["target"].get("node") == node and c["target"]["path"] == "weights"]
    assert len(channels) == 1
    anim, channel = channels[0]
    sampler = anim["samplers"][channel["sampler"]]
    times = _accessor(doc, tmp_path, sampler["input"])[:, 0]
    weights = _accessor(doc, tmp_path, sampler["output"]).reshape(len(times), len(names))
    fps = scene.render.fps / scene.render.fps_base
    fc = compat.fcurve(arm, 'pose.bones["r_elbow"].rotation_euler', 2)
    assert len(times) == 41
    for t, w in zip(times, weights):
        value = fc.evaluate(t * fps + scene.frame_start - times[0] * fps)
        expected = shape_keys.tent_weights(SAMPLES, value)[1:]
        assert np.abs(w - expected).max() < 1e-4, (t, w, expected)
    assert weights.max() > 0.99  # the flexion reaches every key


def test_a_rigify_arm_by_bone_and_axis_along_the_line(addon):
    """A mapped rig's DOF is its bone and axis; the smooth skinning along the line is exact at the
    samples too (and said farther off between them than the fitted one)."""
    arm, muscle = rigify_biceps(frames=37, flex_end=37, mode="QUASI_STATIC")
    for fc in compat.fcurves(arm):
        for k in fc.keyframe_points:
            k.interpolation = "LINEAR"
    scene = bpy.context.scene
    scene.frame_set(1)
    lo, hi = 0.0, math.radians(120)
    line = bake([muscle], "forearm.R:X", 4, lo, hi, skinning="LINE").shapes[0]
    fitted = bake([muscle], "forearm.R:X", 4, lo, hi).shapes[0]
    assert fitted.between_mm < line.between_mm
    bake([muscle], "forearm.R:X", 4, lo, hi, skinning="LINE")
    shapes = bpy.data.objects["biceps.shapes"]
    size = length(world_vertices(muscle))
    gaps = scrub(arm, muscle, shapes, (1, 13, 25, 37))  # 0, 40, 80, 120 degrees: the samples
    assert max(gaps.values()) < 2e-6 * size, gaps


def test_what_cannot_be_baked_is_said_by_name(addon):
    from addon.muscle import shape_keys
    from addon.muscle.shape_keys import ShapeKeyError
    arm, muscle = body_arm(FLEX, frames=41, mode="QUASI_STATIC")
    bpy.context.scene.frame_set(1)
    cases = [
        (dict(dofs="r_knee_flexion"), "moves none of the bones muscle 'biceps' rides on"),
        (dict(dofs="r_shoulder_flexion"), "moves every bone muscle 'biceps' rides on together"),
        (dict(count=1), "1 sample(s): shape keys need at least 2 samples"),
        (dict(dofs="r_elbow_bend"), "armature 'BODY' has no BODY DOF or bone named 'r_elbow_bend'"),
        (dict(dofs="r_elbow"), "give bone 'r_elbow' its rotation axis"),
        (dict(hi=3.0), "bone 'r_elbow' does not reach DOF 'r_elbow_flexion' = 171.9 degrees"),
        (dict(lo=1.0, hi=1.0), "the range 57.3 to 57.3 degrees is empty"),
    ]
    for kw, message in cases:
        with pytest.raises(ShapeKeyError, match=message.replace("(", r"\(").replace(")", r"\)")):
            bake([muscle], **kw)
    # The operator says it too, and nothing was made by any of them.
    bpy.context.view_layer.objects.active = muscle
    with pytest.raises(RuntimeError, match="r_knee_flexion"):
        bpy.ops.musclerig.bake_shape_keys(dofs="r_knee_flexion")
    assert not any(o.get(shape_keys.SHAPES_TAG) for o in bpy.data.objects)
    # A muscle off its rig: its origin unparented from the bone.
    origin = muscle.musclerig_muscle.lines[0].points[0].target
    mw = origin.matrix_world.copy()
    origin.parent = None
    origin.matrix_world = mw
    with pytest.raises(ShapeKeyError, match="muscle 'biceps': its origin 'biceps.origin' is not on a bone"):
        bake([muscle])
    char = bpy.data.objects.new("NotAMuscle", bpy.data.meshes.new("NotAMuscle"))
    with pytest.raises(ShapeKeyError, match="'NotAMuscle' is not a muscle"):
        bake([char])
    assert elbow(arm) == 0.0  # a refused bake left the pose alone


def test_two_dofs_of_one_joint_are_exact_one_at_a_time(addon):
    """Keys of several DOFs add up: exact whenever one DOF at a time leaves its first sample."""
    from addon.muscle import shape_keys
    from addon.skeleton.armature import set_dofs
    arm, muscle = body_arm(FLEX, frames=41, mode="QUASI_STATIC")
    scene = bpy.context.scene
    scene.frame_set(1)
    twist = np.linspace(-0.6, 0.6, 3)
    result = shape_keys.bake_shape_keys(bpy.context, [muscle], shape_keys.parse_dof_list(
        "r_elbow_flexion, r_elbow_twisting"), 3, [(0.0, 2.0), (twist[0], twist[-1])])
    shapes = bpy.data.objects[result.shapes[0].name]
    assert len(shapes.data.shape_keys.key_blocks) == 1 + 2 + 2
    size = length(world_vertices(muscle))
    from addon import pipeline
    gaps = {}
    for flex, turn in [(0.0, twist[0]), (1.0, twist[0]), (2.0, twist[0]), (0.0, 0.0), (0.0, 0.6), (1.0, 0.0)]:
        set_dofs(arm, {"r_elbow_flexion": flex, "r_elbow_twisting": turn})
        bpy.context.view_layer.update()
        pipeline.evaluate(scene, bpy.context.evaluated_depsgraph_get())
        gaps[(flex, turn)] = float(np.linalg.norm(evaluated_world(shapes) - world_vertices(muscle), axis=1).max())
    assert max(g for k, g in gaps.items() if k != (1.0, 0.0)) < 2e-6 * size, gaps
    # Both off their first samples the keys only add up, and the bake says how far that is.
    combined = result.shapes[0].combined_mm
    assert abs(gaps[(1.0, 0.0)] * 1000 - combined) < 1e-3, (gaps, combined)
    assert any("at r_elbow_flexion 57.3 deg, r_elbow_twisting 0.0 deg they are" in w for w in result.warnings)


def test_the_panel_offers_it_and_its_dialog_draws(addon):
    from recording_layout import RecordingLayout, draw
    from addon.operators import shape_keys as ops
    from addon.ui import panels
    arm, muscle = body_arm(FLEX, frames=41, mode="QUASI_STATIC")
    bpy.context.view_layer.objects.active = muscle
    log = draw(panels.MUSCLERIG_PT_muscle)
    assert ("operator", "musclerig.bake_shape_keys") in log and ("operator", "musclerig.remove_shape_keys") in log
    assert ops.default_dof(muscle) == "r_elbow_flexion"
    dialog = []
    rna = bpy.ops.musclerig.bake_shape_keys.get_rna_type()
    fields = {p.identifier: getattr(p, "default", "") for p in rna.properties if p.identifier != "rna_type"}
    fake = type("Dialog", (), {"layout": RecordingLayout(dialog), "bl_rna": rna, **fields})()
    ops.MUSCLERIG_OT_bake_shape_keys.draw(fake, bpy.context)
    assert [name for kind, name in dialog if kind == "prop"] == ["dofs", "samples", "use_limits", "minimum",
                                                                  "maximum", "skinning", "characters"]
    assert not ops.MUSCLERIG_OT_remove_shape_keys.poll(bpy.context)  # nothing baked yet
