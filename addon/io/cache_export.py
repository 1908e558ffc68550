"""Caches for other applications and farms: the baked muscles, and what the later stages make of
them (skins, character meshes bound to the muscles), written as Alembic or USD by Blender's own
exporters; and a copy of the shot that reads the cache instead of running MuscleRig.

The exporters step the frames themselves and run the frame handlers at each one, so the file
holds exactly what the pipeline writes at that frame. Two things make that exact:
- a dynamic muscle must be baked over the whole range, and its bake current: otherwise a frame's
  shape would depend on the frames the exporter happened to visit before it. Each exported
  frame's decision is watched (a frame that is not the bake, or a stale one, fails the export and
  no file is left);
- the exporters write a mesh with no modifiers, shape keys or animation once, as if it could not
  move; every exported object carries a disabled, empty modifier while they run, so they write
  every frame.

Lengths are written times `scale` (default: the scene's Unit Scale, i.e. the file is in metres).
The last Subdivision Surface (Catmull-Clark) modifier of an object, when it is the last one
enabled for renders, is not applied in the cache: the file holds the cage, and the swapped copy
keeps that modifier live after the cache (a smaller file, subdivided at render time as before).
"""

from __future__ import annotations

import contextlib
import os

import bpy
from musclerig import blend_files, cache_paths

from .. import compat, status
from ..muscle import runtime
from ..muscle import stage as muscle_stage
from ..muscle.runtime import MuscleError
from ..skeleton import osim_rig
from ..skin import sources

FORMATS = {"ABC": ".abc", "USD": ".usd"}  # format -> the extension a swapped copy's cache gets
EXTENSIONS = {"ABC": (".abc",), "USD": (".usd", ".usdc", ".usda")}
MARKER = "MuscleRig Export"          # the disabled modifier that makes the exporters write every frame
CACHE_MODIFIER = "MuscleRig Cache"   # the Mesh Sequence Cache modifier of a swapped copy


# ---- which objects ----------------------------------------------------------------------------------

def kind(obj) -> str:
    """'muscle', 'skin', 'bound' or '' (not made by a MuscleRig stage)."""
    if obj.type != "MESH":
        return ""
    if obj.musclerig_skin.enabled:
        return "skin"
    if obj.musclerig_bound.enabled:
        return "bound"
    if obj.musclerig_muscle.enabled:
        return "muscle"
    return ""


def _settings(obj):
    return {"muscle": obj.musclerig_muscle, "skin": obj.musclerig_skin, "bound": obj.musclerig_bound}[kind(obj)]


def stop_message(obj) -> str:
    """Why the object's stage stopped ("" when it runs)."""
    return _settings(obj).error or status.ERRORS.get(obj.name, "")


def stopped_objects(scene) -> list:
    """(object, message) for every muscle, skin and bound mesh of the scene whose stage stopped."""
    return [(o, stop_message(o)) for o in sorted(scene.objects, key=lambda o: o.name)
            if kind(o) and stop_message(o)]


def cache_objects(scene) -> list:
    """The objects a cache of this scene holds: its muscles, skins and bound meshes, by name.
    Stopped ones are left out, each said with its message."""
    out = []
    for obj in sorted(scene.objects, key=lambda o: o.name):
        if not kind(obj):
            continue
        message = stop_message(obj)
        if message:
            print(f"MuscleRig: '{obj.name}' is left out of the cache: it stopped: {message}")
            continue
        out.append(obj)
    return out


def feeding_muscles(scene, objects) -> dict:
    """The muscles whose frames the objects show: {muscle name: what reads it}. A skin reads its
    armature's muscles, a bound mesh the muscles it was bound to."""
    out = {}
    for obj in objects:
        k = kind(obj)
        if k == "muscle":
            out.setdefault(obj.name, f"muscle '{obj.name}'")
        elif k == "skin":
            arm = obj.musclerig_skin.armature
            for m in sources.muscles_of(scene, arm) if arm is not None else ():
                out.setdefault(m.name, f"muscle '{m.name}' (under skin '{obj.name}')")
        elif k == "bound":
            for name in obj.get("musclerig_binding", {}).get("muscles", {}).keys():
                m = scene.objects.get(name)
                if m is not None and m.type == "MESH" and m.musclerig_muscle.enabled:
                    out.setdefault(m.name, f"muscle '{m.name}' (pushing bound mesh '{obj.name}')")
    return out


# ---- checks -----------------------------------------------------------------------------------------

def _check_objects(scene, objects, start: int, end: int) -> dict:
    """Refuses what would give a wrong or partial file; returns feeding_muscles."""
    if not objects:
        raise MuscleError(f"scene '{scene.name}' has no muscles, skins or bound meshes to cache")
    if end < start:
        raise MuscleError(f"cache range {start}..{end} is empty")
    if status.is_running() or status.is_suspended():
        raise MuscleError("a cache cannot be written while a frame is being evaluated or a bake runs")
    for obj in objects:
        if scene not in obj.users_scene:
            raise MuscleError(f"object '{obj.name}' is not in scene '{scene.name}'")
        if kind(obj) and stop_message(obj):
            raise MuscleError(f"'{obj.name}' stopped ({stop_message(obj)}); fix it or leave it out of the cache")
        if obj.mode == "EDIT":
            raise MuscleError(f"'{obj.name}' is in Edit Mode: leave it (Tab) before writing a cache")
    feeding = feeding_muscles(scene, objects)
    for name, who in feeding.items():
        m = scene.objects[name]
        s = m.musclerig_muscle
        if stop_message(m):
            raise MuscleError(f"{who} stopped ({stop_message(m)}); fix it first")
        if m.mode == "EDIT":
            raise MuscleError(f"{who} is in Edit Mode: leave it (Tab) before writing a cache")
        if s.mode == "DYNAMIC" and not s.baked:
            raise MuscleError(f"{who} is dynamic and not baked: each frame of the cache would depend on the "
                              f"frames visited before it; bake it (MuscleRig > Bake) over {start}-{end}, or "
                              f"switch it to Quasi-Static")
        if s.baked and (s.bake_start > start or s.bake_end < end):
            raise MuscleError(f"{who} is baked for frames {s.bake_start}-{s.bake_end} only; the cache runs "
                              f"{start}-{end}: bake the whole range")
        if s.baked:
            rt = runtime.runtime_for(m, scene)
            if rt.extra.get("bake_warning"):
                raise MuscleError(rt.extra["bake_warning"])
            if rt.bake_stale:
                raise MuscleError(f"{who}: its bake is stale (its rig or parameters changed since it was baked); "
                                  f"bake it again before writing a cache")
    return feeding


class _Watch:
    """A frame_change_post handler after MuscleRig's: what each feeding muscle showed at each frame."""

    def __init__(self, scene, names):
        self.scene, self.names = scene, list(names)
        self.problems: dict[int, str] = {}
        self.seen: set[int] = set()
        self.timing = muscle_stage.LAST_TIMING

    def __call__(self, scene, depsgraph=None):
        if scene != self.scene:
            return
        frame = scene.frame_current
        self.seen.add(frame)
        ran = muscle_stage.LAST_TIMING is not self.timing
        self.timing = muscle_stage.LAST_TIMING
        for name in self.names:
            if frame in self.problems:
                return
            rt = runtime.RUNTIME.get(name)
            s = scene.objects[name].musclerig_muscle
            if not ran or rt is None:
                self.problems[frame] = f"muscle '{name}' was not evaluated at frame {frame}"
            elif s.baked and (rt.last_decision != "baked" or rt.bake_stale):
                what = "its bake is stale there" if rt.bake_stale else f"it was not the bake ({rt.last_decision})"
                self.problems[frame] = f"muscle '{name}' at frame {frame}: {what}; bake it again"
            elif not s.baked and rt.last_decision not in ("static", "cached"):
                self.problems[frame] = (f"muscle '{name}' at frame {frame} was {rt.last_decision}, not solved on "
                                        f"the frame; bake it")


# ---- the user's state, kept and given back ---------------------------------------------------------------

@contextlib.contextmanager
def _kept_state(scene, view_layer):
    """Selection, active object, frame and frame range as they were, whatever happens inside."""
    selected = [(o, o.select_get(view_layer=view_layer)) for o in view_layer.objects]
    hidden = [o for o in view_layer.objects if o.hide_get(view_layer=view_layer)]
    active = view_layer.objects.active
    frame, subframe = scene.frame_current, scene.frame_subframe
    rng = scene.frame_start, scene.frame_end
    try:
        yield
    finally:
        if (scene.frame_start, scene.frame_end) != rng:
            _set_range(scene, *rng)
        for o in hidden:
            o.hide_set(True, view_layer=view_layer)
        for o, was in selected:
            o.select_set(was, view_layer=view_layer)
        view_layer.objects.active = active
        scene.frame_set(frame, subframe=subframe)


@contextlib.contextmanager
def _hidden_again(objects: list):
    """Hides in renders again, whatever happens, the objects put in `objects` meanwhile."""
    try:
        yield
    finally:
        for obj in objects:
            obj.hide_render = True


def _set_range(scene, start: int, end: int) -> None:
    scene.frame_start = start   # a start past the end moves the end with it ...
    scene.frame_end = end       # ... so the end is set after, and the start again
    scene.frame_start = start


@contextlib.contextmanager
def _markers(objects):
    """A disabled, empty modifier on each object while the exporters run (they write a mesh without
    modifiers, shape keys or animation once only), first in its stack, so it is never the last."""
    added = []
    try:
        for obj in objects:
            if obj.type != "MESH":
                continue
            mod = obj.modifiers.new(MARKER, "SMOOTH")
            mod.factor, mod.iterations = 0.0, 0
            mod.show_viewport = mod.show_render = False
            obj.modifiers.move(len(obj.modifiers) - 1, 0)
            added.append((obj, mod))
        yield
    finally:
        for obj, mod in added:
            obj.modifiers.remove(mod)


# ---- export ---------------------------------------------------------------------------------------

def default_scale(scene) -> float:
    """Metres per Blender unit: the file's lengths are metres."""
    return float(scene.unit_settings.scale_length)


def export_cache(scene, objects, filepath: str, fmt: str, frame_start=None, frame_end=None, scale=None) -> str:
    """Writes these objects over frames start..end (default: the scene's range) as Alembic (fmt
    "ABC") or USD ("USD") through Blender's exporters, lengths times `scale` (default: the scene's
    Unit Scale); returns the file's absolute path. Selection, active object, frame and frame range
    are given back. Raises MuscleError naming what would make the file wrong (a dynamic muscle not
    baked over the range, a stale bake, a stopped object, ...): refused before, nothing is written;
    found wrong while the exporter plays the frames, nothing is written either: the exporter writes
    beside the file, and the result replaces a cache already there only once it is whole."""
    fmt = (fmt or "").upper()
    if fmt not in FORMATS:
        raise MuscleError(f"cache format '{fmt}': choose ABC (Alembic) or USD")
    start = scene.frame_start if frame_start is None else int(frame_start)
    end = scene.frame_end if frame_end is None else int(frame_end)
    scale = default_scale(scene) if scale is None else float(scale)
    if not scale > 0:
        raise MuscleError(f"cache scale {scale:g}: give a positive factor (file lengths per Blender unit)")
    path = os.path.abspath(bpy.path.abspath(filepath))
    if os.path.splitext(path)[1].lower() not in EXTENSIONS[fmt]:
        raise MuscleError(f"cache file '{path}': an {_name(fmt)} file ends in {' or '.join(EXTENSIONS[fmt])}")
    if not os.path.isdir(os.path.dirname(path)):
        raise MuscleError(f"cache file '{path}': its folder does not exist")
    # written beside the cache and renamed over it once whole: a failed export keeps the one there
    stem, ext = os.path.splitext(os.path.basename(path))
    part = os.path.join(os.path.dirname(path), f".{stem}.musclerig-part{ext}")
    objects = list(objects)
    feeding = _check_objects(scene, objects, start, end)
    view_layer = bpy.context.view_layer if scene == bpy.context.scene else scene.view_layers[0]
    watch = _Watch(scene, feeding)
    unhidden = []  # objects hidden in renders, shown for the export and hidden again after
    with _kept_state(scene, view_layer), _hidden_again(unhidden):
        for o in view_layer.objects:
            o.select_set(False, view_layer=view_layer)
        for obj in objects:
            if obj.name not in view_layer.objects:
                raise MuscleError(f"object '{obj.name}' is not in view layer '{view_layer.name}' (an excluded "
                                  f"collection?); the exporters write the objects they can select")
            if obj.hide_get(view_layer=view_layer):
                obj.hide_set(False, view_layer=view_layer)
            if obj.hide_render:  # the exporters evaluate as renders do: a render-hidden mesh is written empty
                obj.hide_render = False
                unhidden.append(obj)
            obj.select_set(True, view_layer=view_layer)
            if not obj.select_get(view_layer=view_layer):
                raise MuscleError(f"object '{obj.name}' cannot be selected (disabled in viewports, or in a hidden "
                                  f"collection); the exporters write only what they can select: show it")
        view_layer.objects.active = objects[0]
        bpy.app.handlers.frame_change_post.append(watch)
        try:
            with _markers(objects), bpy.context.temp_override(scene=scene, view_layer=view_layer):
                if fmt == "ABC":
                    result = bpy.ops.wm.alembic_export(
                        filepath=part, check_existing=False, start=start, end=end, init_scene_frame_range=False,
                        selected=True, flatten=False, uvs=True, normals=True,
                        vcolors=False, face_sets=False, subdiv_schema=False, apply_subdiv=False,
                        use_instancing=False, global_scale=scale, triangulate=False, export_hair=False,
                        export_particles=False, export_custom_properties=False, as_background_job=False,
                        evaluation_mode="RENDER", **compat.EXPORT_HIDDEN_TOO)
                else:
                    # USD takes its range from the scene; and Blender's USD exporter counts a Blender
                    # unit as a metre: it scales lengths by 1 / meters_per_unit and records that.
                    _set_range(scene, start, end)
                    result = bpy.ops.wm.usd_export(
                        filepath=part, check_existing=False, selected_objects_only=True,
                        export_animation=True, export_hair=False,
                        export_uvmaps=True, export_normals=True, export_materials=False,
                        export_subdivision="BEST_MATCH", export_armatures=False, export_shapekeys=False,
                        use_instancing=False, evaluation_mode="RENDER", export_custom_properties=False,
                        convert_scene_units="CUSTOM", meters_per_unit=1.0 / scale, export_lights=False,
                        export_cameras=False, merge_parent_xform=False, **compat.EXPORT_HIDDEN_TOO)
        except RuntimeError as exc:
            _remove(part)
            raise MuscleError(f"the {_name(fmt)} exporter failed on '{path}': {exc}; a cache already there is "
                              f"kept") from None
        finally:
            bpy.app.handlers.frame_change_post.remove(watch)
    problems = [watch.problems[f] for f in sorted(watch.problems) if start <= f <= end]
    problems += [f"frame {f} was not evaluated by the exporter" for f in range(start, end + 1) if f not in watch.seen]
    stopped = [f"'{o.name}' stopped: {stop_message(o)}" for o in objects if kind(o) and stop_message(o)]
    if result != {"FINISHED"} or not os.path.exists(part) or problems or stopped:
        _remove(part)
        why = "; ".join((stopped + problems)[:3]) or f"the {_name(fmt)} exporter did not finish"
        raise MuscleError(f"cache '{os.path.basename(path)}' not written: {why}" +
                          ("; the cache already there is kept" if os.path.exists(path) else ""))
    try:
        os.replace(part, path)
    except OSError as exc:
        _remove(part)
        raise MuscleError(f"cache '{path}' not written: {exc.strerror or exc}; a cache already there is kept") from None
    return path


def _name(fmt: str) -> str:
    return "Alembic" if fmt == "ABC" else "USD"


def _remove(path: str) -> None:
    with contextlib.suppress(OSError):
        os.remove(path)


# ---- swap to cache ------------------------------------------------------------------------------------

def kept_subdivision(obj):
    """The modifier the exporters leave out of the cache: the last one enabled for renders, when it
    is a Catmull-Clark Subdivision Surface (None otherwise)."""
    for mod in reversed(obj.modifiers):
        if mod.name == MARKER or not mod.show_render:
            continue
        return mod if mod.type == "SUBSURF" and mod.subdivision_type == "CATMULL_CLARK" else None
    return None


def _stage_off(obj) -> list:
    """Turns the object's MuscleRig stages off without their update callbacks (which would touch
    the mesh); returns what to give back."""
    back = []
    for group in (obj.musclerig_muscle, obj.musclerig_skin, obj.musclerig_bound):
        if group.enabled:
            back.append(group)
            group["enabled"] = False
    return back


def swap_to_cache(scene, filepath_blend_copy: str, fmt: str = "ABC") -> str:
    """Writes the scene's cache beside a copy of the shot and saves that copy with every cached
    object read from the cache (a Mesh Sequence Cache modifier first in its stack, the modifiers
    the cache already holds disabled, its MuscleRig stage off), so it renders on a Blender without
    MuscleRig. The open file is left as it was. Returns the copy's absolute path."""
    fmt = (fmt or "").upper()
    if fmt not in FORMATS:
        raise MuscleError(f"cache format '{fmt}': choose ABC (Alembic) or USD")
    if not bpy.data.filepath:
        raise MuscleError("save the .blend first: the copy's paths are made from where the shot is")
    copy = os.path.abspath(bpy.path.abspath(filepath_blend_copy))
    if not copy.lower().endswith(".blend"):
        raise MuscleError(f"'{copy}': the copy of the shot must be a .blend file")
    if os.path.normcase(copy) == os.path.normcase(os.path.abspath(bpy.data.filepath)):
        raise MuscleError(f"'{copy}' is the open shot itself: choose another file for the copy, so the shot keeps "
                          f"its live muscles")
    stopped = stopped_objects(scene)
    if stopped:
        raise MuscleError("; ".join(f"'{o.name}' stopped ({m})" for o, m in stopped[:3]) +
                          ": the copy would show them without MuscleRig as they are now; fix them first")
    objects = cache_objects(scene)
    cache = os.path.splitext(copy)[0] + FORMATS[fmt]
    os.makedirs(os.path.dirname(copy), exist_ok=True)
    export_cache(scene, objects, cache, fmt)
    undo = []   # callables giving the open file back, last first
    try:
        cache_file = _open_cache(cache)
        undo.append(lambda: bpy.data.batch_remove((cache_file,)))
        mods = []
        for obj in objects:
            mods.append((obj, _read_from_cache(obj, cache_file, undo)))
        bpy.context.evaluated_depsgraph_get().update()  # opens the file: its paths are listed
        paths = [p.path for p in cache_file.object_paths]
        for obj, mod in mods:
            path = cache_paths.mesh_path(paths, obj.name, obj.data.name, fmt, compat.USD_UNICODE_NAMES)
            if path is None:
                raise MuscleError(f"'{obj.name}' (mesh '{obj.data.name}') is not found in '{cache}' (paths: "
                                  f"{', '.join(paths[:6])}); give it a name no other cached object shares")
            mod.object_path = path
        for obj in objects:
            undo.extend(_stage_back(g) for g in _stage_off(obj))
        for arm in osim_rig.osim_armatures(scene):
            _key_poses(scene, arm, undo)
        compress = blend_files.compressed(bpy.data.filepath)

        def write(tmp):  # beside the copy, so its paths are made relative to the copy's folder
            bpy.ops.wm.save_as_mainfile(filepath=tmp, copy=True, relative_remap=True, check_existing=False,
                                        compress=compress)
        try:
            blend_files.save_atomic(copy, write, bpy.context.preferences.filepaths.save_version)
        except blend_files.BlendSaveError as exc:
            raise MuscleError(f"the copy of the shot could not be saved: {exc}") from None
    finally:
        failed = []
        for step in reversed(undo):  # every step, whatever one of them raises
            try:
                step()
            except Exception as exc:  # noqa: BLE001 - said below, after the others ran
                failed.append(exc)
        if failed:
            raise MuscleError(f"the open shot could not be given back entirely after saving the copy: {failed[0]}; "
                              f"reopen it from disk (it was not saved)")
    return copy


def _key_poses(scene, arm, undo: list) -> None:
    """Keys an OpenSim armature's pose bones at every frame of the scene's range (MuscleRig poses
    them from the model's coordinates, which a Blender without MuscleRig does not), in a copy of
    its action, so the copy's bones and bone meshes move as in the shot."""
    data = arm.animation_data or arm.animation_data_create()
    old = data.action
    action = old.copy() if old is not None else bpy.data.actions.new(f"{arm.name} pose")
    action.name = f"{arm.name} pose (cached)"
    current = scene.frame_current
    data.action = action

    def back():
        data.action = old
        bpy.data.actions.remove(action)
    undo.append(back)
    channels = [(pb, ("location", {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(
        pb.rotation_mode, "rotation_euler"), "scale")) for pb in arm.pose.bones]
    poses = {}
    for f in range(scene.frame_start, scene.frame_end + 1):  # every pose first: keys would be played over it
        scene.frame_set(f)  # the pre-frame stage poses the bones from the coordinates
        poses[f] = [[tuple(getattr(pb, c)) for c in names] for pb, names in channels]
    for f, pose in poses.items():
        for (pb, names), values in zip(channels, pose):
            for c, v in zip(names, values):
                setattr(pb, c, v)
                pb.keyframe_insert(c, frame=f, group=pb.name)
    undo.append(lambda: scene.frame_set(current))


def _stage_back(group):
    def back():
        group["enabled"] = True
    return back


def _open_cache(path: str):
    """A CacheFile datablock for `path`, relative to the open .blend where it can be, so that the
    copy (saved with its relative paths remapped) finds it relative to itself."""
    before = set(bpy.data.cache_files)
    if bpy.ops.cachefile.open(filepath=path, relative_path=False) != {"FINISHED"}:  # only an operator makes one
        raise MuscleError(f"cache '{path}' could not be opened")
    cache_file = next(c for c in bpy.data.cache_files if c not in before)
    try:
        cache_file.filepath = bpy.path.relpath(path)
    except ValueError:  # another drive: stays absolute
        pass
    return cache_file


def _read_from_cache(obj, cache_file, undo: list):
    """The object's Mesh Sequence Cache modifier (first), and every modifier the cache already
    holds disabled; each change recorded in `undo`."""
    keep = kept_subdivision(obj)
    for mod in obj.modifiers:
        if keep is not None and mod == keep:
            continue
        was = (mod.show_viewport, mod.show_render)
        mod.show_viewport = mod.show_render = False
        undo.append(lambda m=mod, w=was: (setattr(m, "show_viewport", w[0]), setattr(m, "show_render", w[1])))
    mod = obj.modifiers.new(CACHE_MODIFIER, "MESH_SEQUENCE_CACHE")
    undo.append(lambda o=obj, n=mod.name: o.modifiers.remove(o.modifiers[n]))
    mod.cache_file = cache_file
    obj.modifiers.move(len(obj.modifiers) - 1, 0)
    return mod
