"""Export Bake and Swap to Cache in the real bpy: a walking, turning BODY rig with a baked dynamic
biceps and a character sleeve bound to it (with a Subdivision Surface after its Armature modifier),
written as Alembic and USD by Blender's exporters, read back by Blender's Mesh Sequence Cache and
measured frame by frame in the world against the live frames; the swapped copy rendered in a fresh
bpy process without MuscleRig; and the exports that would be wrong, refused by name."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="bpy (Blender as a module) is part of the dev environment; see make setup")

from musclerig import cache_paths  # noqa: E402

from muscle_scenes import body_arm, mesh_coords, sleeve, stage_render, world_vertices  # noqa: E402
from addon import compat  # noqa: E402  (F-Curves of Blender 4.5 and 5.x alike)

FRAMES = 20
FLEX = [(1, 0.0), (16, 2.0)]          # the elbow bends 0 -> 2 rad, then holds
TRAVEL = (1, 16, 1.5, math.pi / 2)    # meanwhile the armature object walks 1.5 m and turns 90 degrees


def walking_shot(tmp_path, bound=True):
    """The BODY rig walking and turning while its elbow bends, a dynamic jiggling biceps baked over
    the range, and (bound) a sleeve bound to it with a Subdivision Surface after its Armature
    modifier; saved as shot.blend."""
    arm, biceps = body_arm(FLEX, frames=FRAMES, travel=TRAVEL, mode="DYNAMIC", jiggle=1.0)
    scene = bpy.context.scene
    char = None
    if bound:
        char = sleeve(arm)
        bpy.context.view_layer.objects.active = char
        assert bpy.ops.musclerig.bind_to_muscles() == {"FINISHED"}
        sub = char.modifiers.new("Subdivision", "SUBSURF")
        sub.levels = sub.render_levels = 1
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot.blend"))
    bpy.context.view_layer.objects.active = biceps
    biceps.select_set(True)
    assert bpy.ops.musclerig.bake() == {"FINISHED"}
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot.blend"))
    scene.frame_set(1)
    return arm, biceps, char


def evaluated_local(obj):
    """The evaluated mesh's vertices, object space, float32 [n, 3]."""
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    co = np.empty(3 * len(ev.data.vertices), dtype=np.float32)
    ev.data.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def evaluated_world(obj):
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    m = np.array(ev.matrix_world)
    return evaluated_local(obj).astype(np.float64) @ m[:3, :3].T + m[:3, 3]


def size(points) -> float:
    return float(np.ptp(points, axis=0).max())


def play(scene, fn):
    out = {}
    for f in range(1, FRAMES + 1):
        scene.frame_set(f)
        out[f] = fn()
    return out


# ---- names as the exporters write them -----------------------------------------------------------------

def test_an_objects_mesh_is_found_under_the_names_each_exporter_writes(tmp_path):
    from blender_env import reset_scene
    reset_scene()
    scene = bpy.context.scene
    names = [("A.1", "A.1 mesh"), ("B:x", "Mé.sh"), ("2nd-one", "2 nd")]
    for obj_name, mesh_name in names:
        me = bpy.data.meshes.new(mesh_name)
        me.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [(0, 1, 2)])
        obj = bpy.data.objects.new(obj_name, me)
        scene.collection.objects.link(obj)
    bpy.data.objects["B:x"].parent = bpy.data.objects["A.1"]
    bpy.ops.wm.alembic_export(filepath=str(tmp_path / "n.abc"))
    bpy.ops.wm.usd_export(filepath=str(tmp_path / "n.usd"), export_materials=False)
    holder = bpy.data.objects.new("holder", bpy.data.meshes.new("holder"))
    scene.collection.objects.link(holder)
    for fmt, path in (("ABC", "n.abc"), ("USD", "n.usd")):
        assert bpy.ops.cachefile.open(filepath=str(tmp_path / path)) == {"FINISHED"}
        mod = holder.modifiers.new("read", "MESH_SEQUENCE_CACHE")
        mod.cache_file = next(c for c in bpy.data.cache_files if c.filepath.endswith(path))
        bpy.context.evaluated_depsgraph_get().update()
        paths = [p.path for p in mod.cache_file.object_paths]
        for obj_name, mesh_name in names:
            found = cache_paths.mesh_path(paths, obj_name, mesh_name, fmt, compat.USD_UNICODE_NAMES)
            assert found is not None and found in paths, (fmt, obj_name, paths)
        assert cache_paths.mesh_path(paths, "nothing", "here", fmt) is None
        holder.modifiers.remove(mod)
    assert cache_paths.safe_name("2 é", "USD") == "_2" + "_" + "__"   # a leading digit, a space, two UTF-8 bytes
    assert cache_paths.safe_name("a b.c:d-é", "ABC") == "a_b_c_d-é"
    assert cache_paths.safe_name("2 é.x", "USD", unicode_usd=True) == "_2_é_x"  # Blender 5.2's USD keeps 'é'


def test_the_bake_box_and_the_export_menu_offer_them(addon):
    from addon.operators import pipeline
    from addon.ui import panels
    from recording_layout import RecordingLayout, draw
    assert not bpy.ops.musclerig.export_bake.poll()  # no muscle yet
    arm, biceps = body_arm(FLEX, frames=FRAMES)
    bpy.context.view_layer.objects.active = biceps
    log = draw(panels.MUSCLERIG_PT_muscle)
    assert ("operator", "musclerig.export_bake") in log and ("operator", "musclerig.swap_to_cache") in log
    assert bpy.ops.musclerig.export_bake.poll()
    assert not bpy.ops.musclerig.swap_to_cache.poll()  # the shot is not saved: its copy has nowhere to go
    log = []
    pipeline.menu_export(type("Menu", (), {"layout": RecordingLayout(log)})(), bpy.context)
    assert ("operator", "musclerig.export_bake") in log


# ---- export, read back ----------------------------------------------------------------------------------

def _read_back(path, importer, names, **options):
    """Imports a cache into an empty scene (its meshes read by Mesh Sequence Cache modifiers) and
    plays it: {name: {frame: world vertices}}."""
    from blender_env import reset_scene
    reset_scene()
    getattr(bpy.ops.wm, importer)(filepath=str(path), **options)
    scene = bpy.context.scene
    for name in names:
        obj = bpy.data.objects[name]
        assert [m.type for m in obj.modifiers] == ["MESH_SEQUENCE_CACHE"], (path, name, [m.type for m in obj.modifiers])
    return {name: play(scene, lambda n=name: evaluated_world(bpy.data.objects[n])) for name in names}


def test_alembic_and_usd_read_back_give_every_baked_frame(addon, tmp_path):
    from addon.io import cache_export
    arm, biceps, char = walking_shot(tmp_path)
    scene = bpy.context.scene
    sub = char.modifiers["Subdivision"]
    # The live frames, in the world: the biceps as the bake gives it, the sleeve as pushed and
    # carried by its Armature modifier (without its final Subdivision, which the caches leave out).
    sub.show_viewport = False
    live = {"biceps": play(scene, lambda: world_vertices(biceps)), "Sleeve": play(scene, lambda: evaluated_world(char))}
    sub.show_viewport = True
    from addon.muscle import runtime
    assert runtime.RUNTIME["biceps"].last_decision == "baked"
    tol = {n: 1e-5 * size(live[n][1]) for n in live}
    assert np.abs(live["biceps"][FRAMES].mean(axis=0) - live["biceps"][1].mean(axis=0)).max() > 1.0  # it walked
    # The user's selection, active object and frame, which the export must give back.
    for o in bpy.context.view_layer.objects:
        o.select_set(o == arm)
    bpy.context.view_layer.objects.active = arm
    scene.frame_set(7)
    char.hide_set(True)  # hidden with the eye: still cached, and hidden again after
    before = (mesh_coords(biceps).copy(), [(m.name, m.show_viewport, m.show_render) for m in char.modifiers])
    objects = cache_export.cache_objects(scene)
    assert [o.name for o in objects] == ["Sleeve", "biceps"]
    abc = cache_export.export_cache(scene, objects, str(tmp_path / "shot.abc"), "ABC")
    assert bpy.ops.musclerig.export_bake(filepath=str(tmp_path / "shot.usd"), format="USD") == {"FINISHED"}
    abc2 = cache_export.export_cache(scene, objects, str(tmp_path / "double.abc"), "ABC", scale=2.0)
    usd2 = cache_export.export_cache(scene, objects, str(tmp_path / "double.usda"), "USD", scale=2.0)
    assert scene.frame_current == 7 and (scene.frame_start, scene.frame_end) == (1, FRAMES)
    assert [o.name for o in bpy.context.selected_objects] == [arm.name] and bpy.context.view_layer.objects.active == arm
    assert np.array_equal(mesh_coords(biceps), before[0])
    assert [(m.name, m.show_viewport, m.show_render) for m in char.modifiers] == before[1]
    assert [m.name for m in biceps.modifiers] == [] and char.hide_get()
    names, cage = ("biceps", "Sleeve"), len(char.data.vertices)
    for path, importer, options, factor in ((abc, "alembic_import", {}, 1.0),
                                            (tmp_path / "shot.usd", "usd_import", {}, 1.0),
                                            (abc2, "alembic_import", {"scale": 0.5}, 1.0),
                                            (usd2, "usd_import", {}, 1.0),
                                            (abc2, "alembic_import", {}, 2.0)):
        got = _read_back(path, importer, names, **options)
        for name in names:
            worst = max(float(np.abs(got[name][f] - factor * live[name][f]).max()) for f in range(1, FRAMES + 1))
            assert worst < factor * tol[name], f"{os.path.basename(path)} {options}: {name} off by {worst:.3g} m"
        # the caches hold the sleeve's cage: its last Subdivision Surface is left to the .blend
        assert len(got["Sleeve"][1]) == cage
    # USD: Blender's exporter scales the root by 2 and records 0.5 m per unit (it takes a Blender
    # unit for a metre), which its importer undoes above.
    text = open(usd2).read()
    assert "metersPerUnit = 0.5\n" in text and 'def Xform "root"' in text
    root = text.split('def Xform "root"', 1)[1].split("def ", 1)[0]
    assert "xformOp:scale = (2, 2, 2)" in root


# ---- refused ------------------------------------------------------------------------------------------

def test_exports_that_would_be_wrong_are_refused_by_name_and_leave_no_file(addon, tmp_path):
    from addon import pipeline
    from addon.io import cache_export
    from addon.muscle import bake, runtime
    from addon.muscle.runtime import MuscleError
    arm, biceps = body_arm(FLEX, frames=FRAMES, travel=TRAVEL, mode="DYNAMIC")
    scene = bpy.context.scene
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot.blend"))
    path = tmp_path / "m.abc"

    def refused(pattern, fmt="ABC", **kw):
        where = path if fmt == "ABC" else path.with_suffix(".usd")
        with pytest.raises(MuscleError, match=pattern):
            cache_export.export_cache(scene, [biceps], str(where), fmt, **kw)
        assert not where.exists()

    refused(r"muscle 'biceps' is dynamic and not baked.*bake it")
    with pytest.raises(RuntimeError, match="muscle 'biceps' is dynamic and not baked"):  # the user sees it
        bpy.ops.musclerig.export_bake(filepath=str(path))
    bake.bake([biceps], scene, 1, 10)
    refused(r"muscle 'biceps' is baked for frames 1-10 only; the cache runs 1-20")
    for fmt, where in (("ABC", path), ("USD", path.with_suffix(".usd"))):  # the range baked is fine
        assert cache_export.export_cache(scene, [biceps], str(where), fmt, 1, 10) == str(where) and where.exists()
        where.unlink()
    assert (scene.frame_start, scene.frame_end) == (1, FRAMES)  # USD's range, set for the export, given back
    bake.bake([biceps], scene, 1, FRAMES)
    biceps.musclerig_muscle.damping *= 2.0  # a parameter changed after the bake
    refused(r"muscle 'biceps': its bake is stale")
    bake.bake([biceps], scene, 1, FRAMES)
    # The rig's animation changed after the bake: only the frames tell (watched as the exporter plays them).
    fc = next(fc for fc in compat.fcurves(arm) if fc.data_path == "location" and fc.array_index == 0)
    fc.keyframe_points[-1].co.y += 0.5
    fc.update()
    for fmt in ("ABC", "USD"):
        runtime.drop(biceps.name)  # as in a file just opened: nothing known of the frames yet
        refused(r"muscle 'biceps' at frame \d+: its bake is stale there; bake it again", fmt)
    fc.keyframe_points[-1].co.y -= 0.5
    fc.update()
    scene.frame_set(3)
    assert cache_export.export_cache(scene, [biceps], str(path), "ABC")
    path.unlink()
    # A stopped muscle is left out of the scene's cache, and refused when named.
    pipeline.stop(biceps, "muscle 'biceps': a test stop")
    assert cache_export.cache_objects(scene) == []
    refused(r"'biceps' stopped \(muscle 'biceps': a test stop\)")
    with pytest.raises(MuscleError, match=r"'biceps' stopped"):
        cache_export.swap_to_cache(scene, str(tmp_path / "copy.blend"))
    with pytest.raises(MuscleError, match="is the open shot itself"):
        cache_export.swap_to_cache(scene, bpy.data.filepath)
    with pytest.raises(MuscleError, match="cache format 'OBJ'"):
        cache_export.export_cache(scene, [biceps], str(path), "OBJ")


# ---- swap to cache, rendered without MuscleRig --------------------------------------------------------------

RENDER_WITHOUT_MUSCLERIG = r'''
import importlib.util, os, sys
def main():
    import bpy, numpy as np
    # addon/compat.py alone (not the add-on package, which must stay unimported), by its path
    spec = importlib.util.spec_from_file_location("musclerig_compat", os.environ["MUSCLERIG_COMPAT"])
    compat = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(compat)
    out, names, blends = sys.argv[1], sys.argv[2].split(","), sys.argv[3:]
    saved = {}
    for k, blend in enumerate(blends):
        bpy.ops.wm.open_mainfile(filepath=blend)
        assert "addon" not in sys.modules and not hasattr(bpy.types.Object, "musclerig_muscle")
        scene = bpy.context.scene
        scene.render.filepath = os.path.join(os.path.dirname(blend), f"render{k}_")
        got, rendered = {}, []
        def record(scene, depsgraph=None):  # the frame as the render's depsgraph evaluated it
            for n in names:
                ev = bpy.data.objects[n].evaluated_get(depsgraph)
                co = np.empty(3 * len(ev.data.vertices), dtype=np.float32)
                ev.data.vertices.foreach_get("co", co)
                got[(n, scene.frame_current)] = co.reshape(-1, 3).copy()
        def done(scene, *args):
            rendered.append(scene.frame_current)
        bpy.app.handlers.frame_change_post.append(record)
        bpy.app.handlers.render_post.append(done)
        bpy.ops.render.render(animation=True)
        bpy.app.handlers.frame_change_post.remove(record)
        bpy.app.handlers.render_post.remove(done)
        for (n, f), co in got.items():
            if f in rendered:
                saved[f"{k}/{n}/{f}"] = co
        saved[f"{k}/rendered"] = np.array(sorted(set(rendered)))
        saved[f"{k}/images"] = np.array(sum(os.path.exists(f"{scene.render.filepath}{f:04d}.png") for f in rendered))
        props = {n: compat.stored_properties(bpy.data.objects[n]) for n in names}
        saved[f"{k}/stages"] = np.array([int(props[n][g]["enabled"]) for n in names
                                         for g in ("musclerig_muscle", "musclerig_bound") if g in props[n]
                                         and "enabled" in props[n][g]])
        saved[f"{k}/cache_paths"] = np.array([c.filepath for c in bpy.data.cache_files])
        saved[f"{k}/modifiers"] = np.array([f"{n}:{m.type}:{int(m.show_render)}" for n in names
                                            for m in bpy.data.objects[n].modifiers])
    np.savez(out, **saved)
code = 1
try:
    main()
    code = 0
finally:
    sys.stdout.flush()
    os._exit(code)
'''


def test_a_swapped_shot_renders_without_musclerig_as_baked(addon, tmp_path):
    from addon.io import cache_export
    arm, biceps, char = walking_shot(tmp_path)
    scene = bpy.context.scene
    stage_render(scene, tmp_path)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot.blend"))
    # What the add-on shows from the bake at each frame: the biceps' mesh as written, the sleeve
    # evaluated (pushed, carried by its armature, subdivided).
    live = play(scene, lambda: (mesh_coords(biceps).copy(), evaluated_local(char).copy()))
    assert np.abs(live[FRAMES][0] - live[1][0]).max() > 0.02   # the biceps bends with the elbow
    assert np.abs(live[FRAMES][1] - live[1][1]).max() > 0.001  # the sleeve bulges over it (in its own space)
    scene.frame_set(5)
    shot = (tmp_path / "shot.blend").read_bytes()
    state = lambda: ([(o.name, [(m.name, m.type, m.show_viewport, m.show_render) for m in o.modifiers],
                       o.musclerig_muscle.enabled, o.musclerig_bound.enabled) for o in (biceps, char)],
                     len(bpy.data.cache_files), scene.frame_current)
    before = state()
    farm = tmp_path / "farm"
    farm.mkdir()
    copies = [cache_export.swap_to_cache(scene, str(farm / "shot_abc.blend"), "ABC"), str(farm / "shot_usd.blend")]
    assert bpy.ops.musclerig.swap_to_cache(filepath=copies[1], format="USD") == {"FINISHED"}
    assert state() == before                                  # the open shot is as it was ...
    assert (tmp_path / "shot.blend").read_bytes() == shot      # ... and not saved over
    assert (farm / "shot_abc.abc").exists() and (farm / "shot_usd.usd").exists()
    moved = tmp_path / "elsewhere"
    farm.rename(moved)  # the copies find their caches relative to themselves
    out = tmp_path / "rendered.npz"
    script = tmp_path / "render_without_musclerig.py"
    script.write_text(RENDER_WITHOUT_MUSCLERIG)
    blends = [str(moved / os.path.basename(c)) for c in copies]
    proc = subprocess.run([sys.executable, str(script), str(out), "biceps,Sleeve"] + blends, capture_output=True,
                          text=True, timeout=600, env=dict(os.environ, MUSCLERIG_COMPAT=compat.__file__))
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    data = np.load(out)
    tol = {"Sleeve": 1e-5 * size(live[1][1])}
    for k, cache in enumerate(("//shot_abc.abc", "//shot_usd.usd")):
        assert list(data[f"{k}/cache_paths"]) == [cache]
        assert list(data[f"{k}/rendered"]) == list(range(1, FRAMES + 1)) and int(data[f"{k}/images"]) == FRAMES
        assert len(data[f"{k}/stages"]) >= 2 and not data[f"{k}/stages"].any()  # MuscleRig's stages off in the copy
        assert list(data[f"{k}/modifiers"]) == ["biceps:MESH_SEQUENCE_CACHE:1", "Sleeve:MESH_SEQUENCE_CACHE:1",
                                                "Sleeve:ARMATURE:0", "Sleeve:SUBSURF:1"]
        for f in range(1, FRAMES + 1):
            for i, name in enumerate(("biceps", "Sleeve")):
                got = data[f"{k}/{name}/{f}"]
                assert got.shape == live[f][i].shape, (cache, name, f)
                if name == "biceps":  # the muscle: its vertices are the bake's, to the bit
                    assert np.array_equal(got, live[f][i]), f"{cache}: the biceps at frame {f} differs from the bake"
                else:  # subdivided after the cache, in another process: to float rounding of the subdivision
                    worst = float(np.abs(got - live[f][i]).max())
                    assert worst < tol[name], f"{cache}: the sleeve at frame {f} differs by {worst:.3g} m"


def test_a_swapped_opensim_shot_keeps_its_bones_moving_without_musclerig(addon, tmp_path):
    """An OpenSim armature is posed by MuscleRig from its coordinates; the swapped copy carries that
    pose as keys, so without MuscleRig its bones (and the meshes on them) move as in the shot."""
    import subprocess
    import sys
    from addon.io import cache_export, osim_import
    from conftest import ROOT
    arm, _ = osim_import.import_model(bpy.context, str(ROOT / "tests" / "data" / "opensim" / "small" /
                                                      "wrap_sphere.osim"), meshes=False, muscles=True)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 8
    coordinate = arm.musclerig_osim.coordinates["theta"]
    for f, value in ((1, -1.2), (8, 0.6)):
        coordinate.value = value
        coordinate.keyframe_insert("value", frame=f)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot.blend"))
    shown = play_range(scene, 1, 8, lambda: {pb.name: np.array(pb.matrix) for pb in arm.pose.bones})
    moving = [n for n in shown[1] if np.abs(shown[8][n] - shown[1][n]).max() > 0.01]
    assert moving  # the coordinate turns a bone
    copy = cache_export.swap_to_cache(scene, str(tmp_path / "farm" / "shot_cached.blend"), "ABC")
    assert arm.animation_data.action.name != f"{arm.name} pose (cached)"  # the open shot is as it was
    script = (f"import bpy, json, os, sys\nbpy.ops.wm.open_mainfile(filepath={copy!r})\n"
              f"arm = bpy.data.objects[{arm.name!r}]\nout = {{}}\n"
              "for f in range(1, 9):\n    bpy.context.scene.frame_set(f)\n"
              "    out[f] = {pb.name: [list(r) for r in pb.matrix] for pb in arm.pose.bones}\n"
              "print('POSES', json.dumps(out))\nsys.stdout.flush()\nos._exit(0)\n")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("POSES "))
    import json
    poses = json.loads(line[6:])
    for f in range(1, 9):
        for name in shown[f]:
            assert np.abs(np.array(poses[str(f)][name]) - shown[f][name]).max() < 1e-5, (f, name)


def play_range(scene, start, end, fn):
    out = {}
    for f in range(start, end + 1):
        scene.frame_set(f)
        out[f] = fn()
    return out


def test_a_skin_and_a_render_hidden_bound_mesh_are_cached_frame_by_frame(addon, tmp_path):
    """The skin (over the biceps, the default body's primitives and its bones) and a bound sleeve
    hidden in renders, on the walking rig, exported as Alembic and read back: every frame's vertices
    in the world equal the live frames' within 1e-5 of each object's size. (An exporter's depsgraph
    evaluates the objects it writes; the skin's primitives are placed through their bones, and a
    render-hidden mesh is shown for the export.)"""
    from addon.io import cache_export
    arm, biceps, char = walking_shot(tmp_path)
    char.modifiers.remove(char.modifiers["Subdivision"])  # so the cache holds the whole evaluated mesh
    char.hide_render = True
    bpy.context.view_layer.objects.active = arm
    assert bpy.ops.musclerig.add_body_primitives() == {"FINISHED"}
    assert bpy.ops.musclerig.make_skin() == {"FINISHED"}
    skin = next(o for o in bpy.data.objects if o.type == "MESH" and o.musclerig_skin.enabled)
    scene = bpy.context.scene
    names = [biceps.name, skin.name, char.name]
    live = play(scene, lambda: {n: evaluated_world(bpy.data.objects[n]) for n in names})
    scene.frame_set(FRAMES)  # the originals left at another frame than the exporter starts from
    path = cache_export.export_cache(scene, [bpy.data.objects[n] for n in names], str(tmp_path / "skin.abc"), "ABC")
    assert char.hide_render  # hidden again
    back = _read_back(path, "alembic_import", names)
    for n in names:
        limit = 1e-5 * size(live[1][n])
        worst = max(float(np.abs(back[n][f] - live[f][n]).max()) for f in range(1, FRAMES + 1))
        assert worst < limit, (n, worst, limit)
