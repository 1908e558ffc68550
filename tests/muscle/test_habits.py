"""Habits of riggers that used to break silently (issue 18, parts 5 and 8): each works, or says once
what is wrong by name and what to do; a failed operator leaves nothing half-made; the sculpt is never
replaced by a simulated shape."""

import math
import os
import subprocess
import sys
from types import SimpleNamespace

import bpy
import numpy as np
import pytest

from muscle_scenes import body_arm, mesh_coords, rigify_biceps, sleeve, world_vertices

FLEX = [(1, 0.0), (36, math.radians(120))]


def _sculpt(obj):
    from addon.muscle import runtime
    return runtime.rest_local(obj).copy()


# ---- part 5: the sculpt is never replaced by a simulated shape ------------------------------------------

@pytest.mark.parametrize("op", ["rebind", "make_muscle"])
def test_binding_again_at_a_posed_frame_is_refused_naming_the_frame_and_keeps_the_sculpt(addon, op):
    arm, obj = body_arm(FLEX, frames=48, mode="QUASI_STATIC")
    scene = bpy.context.scene
    scene.frame_set(1)
    sculpt = _sculpt(obj)
    scene.frame_set(36)  # the elbow at 120 degrees: the mesh shows the simulated, shortened belly
    assert np.abs(mesh_coords(obj) - sculpt).max() > 0.05
    bpy.context.view_layer.objects.active = obj
    with pytest.raises(RuntimeError) as refused:
        if op == "rebind":
            bpy.ops.musclerig.rebind()
        else:
            bpy.ops.musclerig.make_muscle(armature=arm.name, origin_bone="r_shoulder", insertion_bone="r_elbow")
    msg = str(refused.value)
    assert "'biceps'" in msg and "at frame 36" in msg and "(frame 1)" in msg and "Restore Rest Shape" in msg, msg
    assert np.array_equal(_sculpt(obj), sculpt)  # the sculpt is kept...
    assert bpy.ops.musclerig.restore_rest() == {"FINISHED"}
    assert np.array_equal(mesh_coords(obj), sculpt)  # ...and Restore Rest Shape brings back the sculpt


def test_rebinding_at_the_bind_frame_binds_the_stored_sculpt_not_the_simulated_copy(addon):
    """A dynamic muscle back at its rest pose still moves (jiggle): Rebind there binds the stored
    sculpt, never the shape the simulation wrote."""
    arm, obj = body_arm([(1, 0.0), (12, math.radians(90)), (20, 0.0)], frames=30, mode="DYNAMIC", jiggle=1.0)
    scene = bpy.context.scene
    sculpt = _sculpt(obj)
    for f in range(1, 24):
        scene.frame_set(f)
    assert np.abs(mesh_coords(obj) - sculpt).max() > 1e-5  # still ringing at the rest pose
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.musclerig.rebind() == {"FINISHED"}
    assert np.array_equal(_sculpt(obj), sculpt)
    assert np.array_equal(mesh_coords(obj), sculpt)  # and the mesh shows it


def test_edits_on_a_simulated_shape_are_not_bound_as_the_sculpt(addon):
    import bmesh
    arm, obj = body_arm(FLEX, frames=48, mode="QUASI_STATIC")
    scene = bpy.context.scene
    sculpt = _sculpt(obj)
    scene.frame_set(30)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    scene.frame_set(30)  # the stage sees it in Edit Mode
    bm = bmesh.from_edit_mesh(obj.data)
    for v in bm.verts[:5]:
        v.co.x += 0.004
    bmesh.update_edit_mesh(obj.data)
    bpy.ops.object.mode_set(mode="OBJECT")
    scene.frame_set(30)
    assert "moved in Edit Mode" in obj.musclerig_muscle.error
    scene.frame_set(1)  # even at the rest pose: the edits were made on frame 30's simulated shape
    with pytest.raises(RuntimeError, match="simulated shape of frame 30") as refused:
        bpy.ops.musclerig.rebind()
    assert "'biceps'" in str(refused.value)
    assert np.array_equal(_sculpt(obj), sculpt)


def test_free_bake_asks_and_is_undone_with_a_working_bake(addon, tmp_path):
    from addon.muscle import runtime
    from addon.operators.muscles import MUSCLERIG_OT_free_bake
    assert "UNDO" in MUSCLERIG_OT_free_bake.bl_options
    arm, obj = rigify_biceps(frames=10)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot.blend"))
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.musclerig.bake() == {"FINISHED"}
    bpy.context.scene.frame_set(6)
    baked = mesh_coords(obj).copy()
    assert runtime.RUNTIME["biceps"].last_decision == "baked"
    # Invoked from the UI, it asks first.
    asked = []
    wm = SimpleNamespace(invoke_confirm=lambda op, event, **kw: asked.append(kw) or {"RUNNING_MODAL"})
    assert MUSCLERIG_OT_free_bake.invoke(None, SimpleNamespace(window_manager=wm, active_object=obj), None) \
        == {"RUNNING_MODAL"}
    assert asked and "'biceps'" in asked[0]["message"]
    bpy.ops.ed.undo_push(message="before free")
    assert bpy.ops.musclerig.free_bake() == {"FINISHED"}
    assert not obj.musclerig_muscle.baked
    bpy.ops.ed.undo_push(message="Free Bake")  # what the UNDO option pushes when run from the UI
    bpy.ops.ed.undo()
    obj = bpy.data.objects["biceps"]
    assert obj.musclerig_muscle.baked
    bpy.context.scene.frame_set(5)
    bpy.context.scene.frame_set(6)
    assert obj.musclerig_muscle.error == ""
    assert runtime.RUNTIME["biceps"].last_decision == "baked"
    assert np.array_equal(mesh_coords(obj), baked)


# ---- part 8: habits ---------------------------------------------------------------------------------------

def _more_muscles(arm, count):
    for i in range(count):
        assert bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone="r_shoulder",
                                                      insertion_bone="r_elbow", radius=0.01,
                                                      offset=0.01 * (i + 1), name=f"extra{i}") == {"FINISHED"}
    return [bpy.data.objects[f"extra{i}"] for i in range(count)]


def test_a_non_uniform_scale_is_said_once_per_armature_not_per_muscle(addon, capsys):
    arm, obj = body_arm(FLEX, frames=12, mode="QUASI_STATIC")
    muscles = [obj] + _more_muscles(arm, 4)
    bpy.context.scene.frame_set(2)
    assert all(m.musclerig_muscle.error == "" for m in muscles)
    capsys.readouterr()
    arm.scale = (1.0, 1.0, 1.5)
    bpy.context.scene.frame_set(3)
    out = capsys.readouterr().out
    assert out.count("non-uniform scale") == 1, out
    assert "armature 'BODY'" in out and "same scale on X, Y and Z" in out
    assert all("non-uniform scale" in m.musclerig_muscle.error for m in muscles)  # each panel says why
    bpy.context.scene.frame_set(4)
    assert capsys.readouterr().out.count("non-uniform scale") == 0  # and not again every frame


@pytest.mark.parametrize("missing", ["forearm.L", "shoulder.L"])
def test_a_failed_mirror_leaves_nothing_half_made_and_the_next_mirror_works(addon, missing):
    """The insertion's mirror bone missing (found before anything is made) or a control point's
    (found after the twin, its empties and its lines are made): nothing of the twin stays."""
    arm, obj = rigify_biceps(frames=10, name="biceps.R")
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.musclerig.add_control_point(bone="shoulder.R") == {"FINISHED"}
    objects, meshes = set(bpy.data.objects.keys()), set(bpy.data.meshes.keys())
    arm.data.bones[missing].name = "spare"
    for o in bpy.context.selected_objects:
        o.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    with pytest.raises(RuntimeError, match=f"'{missing}'"):
        bpy.ops.musclerig.mirror_muscle()
    assert set(bpy.data.objects.keys()) == objects  # no biceps.L, no empties
    assert set(bpy.data.meshes.keys()) == meshes
    arm.data.bones["spare"].name = missing
    assert bpy.ops.musclerig.mirror_muscle() == {"FINISHED"}
    twin = bpy.data.objects["biceps.L"]
    bpy.context.scene.frame_set(2)
    assert twin.musclerig_muscle.error == ""


def _bulge(obj):
    key = obj.data.shape_keys.key_blocks[obj.musclerig_bound.key_name]
    co = np.empty(3 * len(key.data), dtype=np.float32)
    key.data.foreach_get("co", co)
    return co


def _bound_sleeve(frames=30):
    arm, biceps = body_arm(FLEX, frames=frames, radius=0.03, mode="QUASI_STATIC")
    bpy.context.scene.frame_set(1)
    char = sleeve(arm)
    bpy.context.view_layer.objects.active = char
    assert bpy.ops.musclerig.bind_to_muscles() == {"FINISHED"}
    return arm, biceps, char


def test_topology_parameters_cannot_be_keyframed_and_a_resampled_muscle_is_named_on_its_bound_mesh(addon, capsys):
    from addon import status
    arm, biceps, char = _bound_sleeve()
    s = biceps.musclerig_muscle
    for name in ("slices", "points"):
        assert not s.bl_rna.properties[name].is_animatable, name
        with pytest.raises(TypeError):
            s.keyframe_insert(name, frame=1)
    assert s.bl_rna.properties["activation"].is_animatable  # the one parameter read every frame
    scene = bpy.context.scene
    scene.frame_set(10)
    capsys.readouterr()
    s.slices = 6  # mid-animation: the muscle is resampled, the sleeve was bound to its old grid
    for f in (11, 12, 13):
        scene.frame_set(f)
    out = capsys.readouterr().out
    assert char.musclerig_bound.error == ""  # the sleeve is not stopped...
    note = status.WARNINGS.get("Sleeve", "")
    assert "'Sleeve'" in note and "'biceps'" in note and "Slices or Points" in note and "Bind to Muscles" in note, note
    assert out.count("resampled since binding") == 1, out  # ...and it is said once
    bpy.context.view_layer.objects.active = char
    assert bpy.ops.musclerig.bind_to_muscles() == {"FINISHED"}  # the remedy it names
    scene.frame_set(14)
    assert "Sleeve" not in status.WARNINGS and char.musclerig_bound.error == ""


def test_a_deleted_armature_modifier_on_a_bound_mesh_is_said_and_the_bulge_waits(addon, capsys):
    from addon import status
    arm, biceps, char = _bound_sleeve()
    scene = bpy.context.scene
    scene.frame_set(5)
    char.modifiers.remove(char.modifiers["Armature"])
    capsys.readouterr()
    scene.frame_set(20)
    held = _bulge(char).copy()
    scene.frame_set(30)
    out = capsys.readouterr().out
    note = status.WARNINGS.get("Sleeve", "")
    assert "'Sleeve'" in note and "Armature modifier" in note and "armature 'BODY'" in note, note
    assert out.count("Armature modifier was removed") == 1, out
    assert np.array_equal(_bulge(char), held)  # no longer written
    char.modifiers.new("Armature", "ARMATURE").object = arm
    scene.frame_set(29)
    assert "Sleeve" not in status.WARNINGS
    assert not np.array_equal(_bulge(char), held)  # follows the muscles again


def test_apply_scale_on_the_armature_keeps_its_muscles_on_their_bones(addon, capsys):
    """A rig scaled as a whole and then Object > Apply > Scale: the same rig in the world, its bones
    longer in its own space. The muscles stay exactly where they were, frame by frame."""
    from addon.skeleton.armature import set_dofs
    assert bpy.ops.musclerig.add_body_skeleton() == {"FINISHED"}
    arm = bpy.context.active_object
    arm.scale = (1.28, 1.28, 1.28)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 20
    item = arm.data.musclerig.dofs["r_elbow_flexion"]
    for f, v in ((1, 0.0), (20, 1.5)):
        set_dofs(arm, {"r_elbow_flexion": v})
        arm.pose.bones[item.bone].keyframe_insert("rotation_euler", index=item.channel, frame=f)
    scene.frame_set(1)
    assert bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone="r_shoulder",
                                                  insertion_bone="r_elbow", radius=0.02, name="biceps") == {"FINISHED"}
    obj = bpy.data.objects["biceps"]
    obj.musclerig_muscle.mode = "QUASI_STATIC"
    before = {}
    for f in (1, 10, 20):
        scene.frame_set(f)
        before[f] = world_vertices(obj).copy()
    for o in bpy.context.selected_objects:
        o.select_set(False)
    arm.select_set(True)
    bpy.context.view_layer.objects.active = arm
    capsys.readouterr()
    assert bpy.ops.object.transform_apply(location=False, rotation=False, scale=True) == {"FINISHED"}
    assert tuple(arm.scale) == pytest.approx((1.0, 1.0, 1.0))
    out = capsys.readouterr().out
    assert out.count("its scale was applied") == 1 and "armature 'BODY'" in out and "biceps" in out, out
    from addon import status
    for f in (20, 1, 10):
        scene.frame_set(f)
        assert obj.musclerig_muscle.error == "" and "biceps" not in status.WARNINGS, status.WARNINGS
        assert np.abs(world_vertices(obj) - before[f]).max() < 1e-5, f  # metres: where it was, at its size


def test_the_body_joint_map_and_dof_channels_follow_a_renamed_bone(addon, capsys):
    from addon.skin import rig
    from muscle_scenes import enable_rigify
    enable_rigify()
    bpy.ops.object.armature_human_metarig_add()
    arm = bpy.context.active_object
    assert bpy.ops.musclerig.map_armature() == {"FINISHED"}
    s = arm.data.musclerig
    assert s.joint_bone("r_elbow") == "forearm.R"
    bpy.context.view_layer.update()
    capsys.readouterr()
    arm.data.bones["forearm.R"].name = "lowerarm.R"  # as a rigger does, in the Bone tab or the Outliner
    bpy.context.view_layer.update()
    assert s.joint_bone("r_elbow") == "lowerarm.R"
    assert rig.joint_bones(arm)["r_elbow"] == "lowerarm.R"  # the skin sees it mapped
    assert "r_elbow" not in s.unmapped() and not s.lost()
    assert "'forearm.R' -> 'lowerarm.R'" in capsys.readouterr().out
    # The BODY skeleton's own DOF channels follow too.
    from addon.skeleton.armature import set_dofs
    assert bpy.ops.musclerig.add_body_skeleton() == {"FINISHED"}
    body = bpy.context.active_object
    bpy.context.view_layer.update()
    item = body.data.musclerig.dofs["r_elbow_flexion"]
    old = item.bone
    body.data.bones[old].name = old + "_renamed"
    bpy.context.view_layer.update()
    assert item.bone == old + "_renamed"
    set_dofs(body, {"r_elbow_flexion": 0.5})  # and drives the renamed bone
    assert body.pose.bones[old + "_renamed"].rotation_euler[item.channel] == pytest.approx(0.5 * item.sign)


def test_a_joint_mapped_to_a_bone_renamed_unseen_is_named_in_the_mapping_panel(addon):
    from muscle_scenes import enable_rigify
    enable_rigify()
    bpy.ops.object.armature_human_metarig_add()
    arm = bpy.context.active_object
    assert bpy.ops.musclerig.map_armature() == {"FINISHED"}
    from addon.skeleton import properties
    properties.BONE_NAMES.clear()  # renamed where MuscleRig did not see it (another session without it)
    arm.data.bones["forearm.R"].name = "lowerarm.R"
    properties.BONE_NAMES.clear()
    bpy.context.view_layer.update()
    assert arm.data.musclerig.lost() == [("r_elbow", "forearm.R")]
    from addon.ui import panels
    assert "forearm.R" in panels.lost_bones_text(arm) and "r_elbow" in panels.lost_bones_text(arm)


_OPEN_AND_RENDER = """
import os, sys
sys.path[:0] = [{root!r}, {python!r}]
import bpy
if {with_addon!r}:
    import addon
    addon.register()
bpy.context.preferences.filepaths.use_scripts_auto_execute = {autoexec!r}
bpy.ops.wm.open_mainfile(filepath={blend!r})
print("TEXTS", sorted(bpy.data.texts.keys()))
scene = bpy.context.scene
scene.render.engine = "CYCLES"
scene.cycles.samples = 1
scene.cycles.device = "CPU"
scene.render.resolution_x = scene.render.resolution_y = 16
cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
scene.collection.objects.link(cam)
scene.camera = cam
scene.frame_set(30)
scene.render.filepath = {still!r}
bpy.ops.render.render(write_still=True)
print("RENDERED")
sys.stdout.flush()
if {with_addon!r}:
    os._exit(0)
# Without MuscleRig the script ends by itself: the text's render handler does not hold Blender open.
"""


def _open_and_render(blend, tmp_path, with_addon, autoexec=True):
    from conftest import ROOT
    script = _OPEN_AND_RENDER.format(root=str(ROOT), python=str(ROOT / "python"), with_addon=with_addon,
                                     autoexec=autoexec, blend=str(blend), still=str(tmp_path / "still.png"))
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert "RENDERED" in proc.stdout and proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return proc.stdout


def test_a_file_rendered_where_muscle_rig_is_not_running_says_its_muscles_are_frozen(addon, tmp_path):
    arm, obj = body_arm(FLEX, frames=48, mode="QUASI_STATIC")
    bpy.context.scene.frame_set(20)
    blend = tmp_path / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    text = bpy.data.texts["MuscleRig README"]
    assert text.use_module and "biceps" in text.as_string() and "Swap to Cache" in text.as_string()
    # A farm's process without MuscleRig (blender -b -y): said on loading and in the render's log.
    out = _open_and_render(blend, tmp_path, with_addon=False)
    lines = [line for line in out.splitlines() if "MuscleRig is not running" in line or "not running here" in line]
    assert len(lines) == 2 and "muscles: biceps" in lines[0] and "frame 20" in lines[0], out[-3000:]
    render_part = out[out.index("TEXTS"):]
    assert "not running here" in render_part  # the render's own log says it
    # Where Python may not run, the file still carries the text (Text Editor, Outliner > Blender File).
    out = _open_and_render(blend, tmp_path, with_addon=False, autoexec=False)
    assert "'MuscleRig README'" in out and "not running here" not in out
    # Where MuscleRig runs, nothing is said.
    out = _open_and_render(blend, tmp_path, with_addon=True)
    assert "not running here" not in out, out[-3000:]


def test_disabling_muscle_rig_with_live_muscles_marks_the_file(addon, capsys):
    arm, obj = body_arm(FLEX, frames=48, mode="QUASI_STATIC")
    bpy.context.scene.frame_set(12)
    assert "MuscleRig README" not in bpy.data.texts
    capsys.readouterr()
    addon.unregister()
    try:
        out = capsys.readouterr().out
        assert out.count("not running here") == 1 and "muscles: biceps" in out and "frame 12" in out, out
        assert "MuscleRig README" in bpy.data.texts
        handlers = [h.__name__ for h in bpy.app.handlers.render_init]
        assert "musclerig_readme_render_init" in handlers  # renders from now on say it too
    finally:
        addon.register()


def test_keys_on_set_up_parameters_from_older_files_are_said_once_on_loading(addon, tmp_path, capsys):
    """A file from a version that let Slices be keyframed: the keys do nothing now, and loading says so."""
    arm, obj = body_arm(FLEX, frames=12, mode="QUASI_STATIC")
    action = bpy.data.actions.new("biceps keys")
    obj.animation_data_create()
    obj.animation_data.action = action
    fc = action.fcurve_ensure_for_datablock(obj, "musclerig_muscle.slices")
    fc.keyframe_points.insert(1, 12)
    fc.keyframe_points.insert(10, 6)
    blend = tmp_path / "old.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    capsys.readouterr()
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    out = capsys.readouterr().out
    assert out.count("keyframed") == 1 and "muscle 'biceps'" in out and "Slices (Y)" in out, out
    bpy.context.scene.frame_set(10)
    obj = bpy.data.objects["biceps"]
    assert obj.musclerig_muscle.slices == 12 and obj.musclerig_muscle.error == ""  # the keys do nothing


def test_a_muscle_refused_on_a_non_uniform_rig_leaves_nothing_behind(addon):
    assert bpy.ops.musclerig.add_body_skeleton() == {"FINISHED"}
    arm = bpy.context.active_object
    arm.scale = (1.0, 1.0, 1.5)
    before = set(bpy.data.objects.keys())
    with pytest.raises(RuntimeError, match="armature 'BODY' has a non-uniform scale"):
        bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone="r_shoulder", insertion_bone="r_elbow",
                                               radius=0.02, name="biceps")
    assert set(bpy.data.objects.keys()) == before  # no muscle, and none of its empties
