"""The muscle stage of the frame pipeline: brings every simulated muscle to the scene's frame.

One frame, one way (live playback, bakes and renders alike):
1. read: per muscle the set-up checks; per armature its pose bones in one bulk read; per muscle
   its points' places in their bones, its activation and its object's transform; per collider its
   place, and per muscle the colliders and muscles it touches (contact.py);
2. native: one call runs every muscle in parallel (the drive on the pose, the time rules, the
   step or solve, the bound mesh deformed into the muscle's vertex buffer);
3. write: each buffer handed to its mesh with one `foreach_set`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import bpy
import numpy as np

from .. import native, status, units
from . import bake, contact, drive, runtime


@dataclass
class Timing(status.StageTiming):
    """Where a frame's time went (ms): reading the rig, the native step, writing meshes."""
    muscles: int = 0


LAST_TIMING = Timing()


def split_frame(frame_float: float) -> tuple[int, float]:
    """A (sub)frame as (integer frame, fraction toward the next) for motion-blur subframes."""
    base = int(np.floor(frame_float + 1e-9))
    return base, max(0.0, frame_float - base)


def _checked(obj, scene, dupes, on_error, bone_names):
    """The muscle's runtime if it can run this frame, else None (stopped or skipped, and said why)."""
    try:
        if obj in dupes:
            raise runtime.MuscleError(f"muscle '{obj.name}' shares its mesh '{obj.data.name}' with muscle "
                                      f"'{dupes[obj]}' (a linked duplicate), so both would write the same vertices; "
                                      f"make it single-user (Object > Relations > Make Single User > Object & Data)")
        if obj.mode == "EDIT":
            runtime.note_edit_mode(obj)
            status.warn(obj.name, "in Edit Mode: not simulated until you leave it")
            return None
        runtime.check_edits(obj)
        rt = runtime.runtime_for(obj, scene)
        status.unwarn(obj.name)
        if rt.extra.get("bake_warning"):
            status.warn(obj.name, rt.extra["bake_warning"])
        if runtime.moved_since_binding(obj, rt):
            status.warn(obj.name, f"'{obj.name}' was moved after binding; it stays on its bones. Move its "
                                  f"action-line points to move it on the rig, or Rebind where it is now")
        if not drive.still_valid(rt.structure, bone_names):
            rt.structure = drive.structure(obj)
            rt.drive_layout = ()
        return rt
    except (runtime.MuscleError, drive.DriveError, native.native.MuscleRigError) as exc:
        on_error(obj, str(exc))
        return None
    except Exception as exc:  # a bug: stop this muscle alone, naming it, never the whole stage
        import traceback
        traceback.print_exc()
        on_error(obj, f"muscle '{obj.name}': internal error ({type(exc).__name__}: {exc}); please report it")
        return None


def once_per_cause(on_error):
    """`on_error` for one frame's muscles, saying each message once: muscles stopped by the same
    cause (one armature's non-uniform scale stops all its muscles with one message) are stopped
    with it, the message kept on each, but printed for the first only."""
    said = set()

    def report(obj, message):
        if message not in said:
            said.add(message)
            on_error(obj, message)
            return
        runtime.drop(obj.name)
        status.ERRORS[obj.name] = message
        try:
            obj.musclerig_muscle.error = message
        except Exception:  # writing ID data is refused in some contexts (a render's locked interface)
            pass
    return report


def evaluate(objects, scene, depsgraph, on_error, write: bool = True) -> Timing:
    """Brings these muscles to the scene's current (sub)frame; `on_error(obj, message)` stops one.
    With write=False the meshes are left alone (a bake keeps the states only)."""
    on_error = once_per_cause(on_error)
    timing = Timing()
    t0 = time.perf_counter()
    frame, frac = split_frame(scene.frame_current + scene.frame_subframe)
    dt = 1.0 / (scene.render.fps / scene.render.fps_base)
    mm = units.mm_per_unit(scene)
    dupes = runtime.linked_duplicates(objects)
    running, bone_names = [], {}
    for obj in objects:
        rt = _checked(obj, scene, dupes, on_error, bone_names)
        if rt is not None:
            running.append((obj, rt))
    if not running:
        return timing
    by_name = bpy.data.objects
    lay = drive.layout(by_name, [rt.structure for _, rt in running])
    key = lay.key()
    system = runtime.system()
    attach, activations, object_world, outputs, handles, ready = [], [], [], [], [], []
    for obj, rt in running:
        try:
            if rt.drive_layout != key:
                system.replace_drive(rt.handle, drive.build(obj, rt.structure, lay, mm))
                rt.drive_layout = key
            ev = obj.evaluated_get(depsgraph) if depsgraph is not None else obj
            mine = []
            drive.attachments(rt.structure, mm, mine)
            rt.extra["attach"] = (mm, mine)  # each point's place on its bone: Apply Scale keeps them (binding.py)
            for row in ev.matrix_world:  # inverted natively
                object_world.extend(row)
            attach.extend(mine)
            activations.append(ev.musclerig_muscle.activation)
            outputs.append(rt.scratch if write else None)
            handles.append(rt.handle)
            ready.append((obj, rt))
        except (runtime.MuscleError, drive.DriveError, native.native.MuscleRigError) as exc:
            on_error(obj, str(exc))
    pose = drive.rig_pose(lay, depsgraph, mm)
    contact.prepare(system, contact.live(system), scene, depsgraph, mm, [(o, rt.handle, rt.extra) for o, rt in ready])
    t1 = time.perf_counter()
    results = system.evaluate(frame, frac, dt, pose, handles, np.array(activations, dtype=np.float64),
                              np.array(object_world, dtype=np.float64), mm, outputs,
                              np.array(attach, dtype=np.float64))
    t2 = time.perf_counter()
    set_aside = []
    for (obj, rt), (decision, error, stale) in zip(ready, results):
        if error:
            on_error(obj, error)
            continue
        rt.last_decision = decision
        rt.bake_stale = stale or rt.extra.get("bake_signature", rt.signature) != rt.signature
        if decision == "baked" and rt.bake_stale:
            if obj.musclerig_muscle.mode == "QUASI_STATIC":  # the live solve is right, whatever the order
                set_aside.append(obj)
                continue
            status.warn(obj.name, bake.stale_message(obj))
            if obj.name not in runtime.STALE_SAID:
                runtime.STALE_SAID.add(obj.name)
                print(f"MuscleRig: warning: {bake.stale_message(obj)}")
        if decision == "rest" and obj.name not in status.WARNINGS:  # off its chain: say why nothing moves
            status.warn(obj.name, f"showing its rest shape: a dynamic muscle is simulated from the start frame "
                                  f"({scene.frame_start}) on; play from there, or bake it")
        elif status.WARNINGS.get(obj.name, "").startswith("showing its rest shape"):
            status.unwarn(obj.name)
        count = rt.muscle.instability_count
        rt.status = f"instabilities recovered: {count}" if count else ""
        if write:
            try:
                obj.data.attributes["position"].data.foreach_set("vector", rt.scratch.ravel())
                obj.data.update()
                if runtime.EDIT_BASES:  # edits found earlier are overwritten now (Retry): nothing to keep
                    runtime.EDIT_BASES.pop(obj.name, None)
            except (KeyError, RuntimeError) as exc:
                on_error(obj, f"muscle '{obj.name}': its mesh could not be written ({exc})")
    for obj in set_aside:  # solved again this frame, live, with its bake set aside
        runtime.STALE_BAKES.add(obj.name)
        runtime.drop(obj.name)
        if obj.name not in runtime.STALE_SAID:
            runtime.STALE_SAID.add(obj.name)
            print(f"MuscleRig: warning: {bake.stale_message(obj)}")
    if set_aside:
        evaluate(set_aside, scene, depsgraph, on_error, write)
    t3 = time.perf_counter()
    timing.add(t0, t1, t2, t3)
    timing.muscles = len(ready)
    share = timing.total / max(1, len(ready))
    for _, rt in ready:
        rt.last_ms = share
    global LAST_TIMING
    LAST_TIMING = timing
    return timing


class MuscleStage:
    """The pipeline's muscle stage (pipeline.py)."""
    name = "muscles"

    def objects(self, scene) -> list:
        return [o for o in runtime.muscle_objects(scene) if not o.musclerig_muscle.error and not status.stopped(o.name)]

    def run(self, scene, depsgraph, on_error) -> Timing:
        return evaluate(self.objects(scene), scene, depsgraph, on_error)
