"""Application handlers: persistent, registered and removed symmetrically, re-entrancy guarded.

`frame_change_post` brings every simulated muscle to the new frame (see timeline.py for the time
rules); `load_post` and undo/redo drop the runtime state, which is rebuilt from saved data.
Errors stop the one muscle concerned, with its message in the panel; they never escape into Blender.
"""

from __future__ import annotations

import contextlib
import traceback

import bpy
from bpy.app.handlers import persistent

from . import migrate, simulation

_state = {"busy": False, "suspended": 0}


@contextlib.contextmanager
def suspended():
    """Live evaluation off (e.g. while a bake drives the frames itself)."""
    _state["suspended"] += 1
    try:
        yield
    finally:
        _state["suspended"] -= 1


def evaluate_scene(scene, depsgraph) -> None:
    objects = [o for o in simulation.muscle_objects(scene)
               if not o.musclerig_muscle.error and o.name not in simulation.ERRORS]
    if not objects:
        return
    try:
        simulation.evaluate_all(objects, scene, depsgraph, _stop)
    except Exception as exc:  # a bug must not take Blender down: stop these muscles, say why
        traceback.print_exc()
        for obj in objects:
            _stop(obj, f"internal error: {exc}")


def _stop(obj, message: str) -> None:
    simulation.RUNTIME.pop(obj.name, None)
    simulation.ERRORS[obj.name] = message
    try:
        obj.musclerig_muscle.error = message
    except Exception:  # writing ID data is refused in some contexts (e.g. a render's locked interface)
        pass
    print(f"MuscleRig: {message}")


@persistent
def musclerig_frame_change_post(scene, depsgraph=None):
    if _state["busy"] or _state["suspended"]:
        return
    _state["busy"] = True
    try:
        evaluate_scene(scene, depsgraph)
    finally:
        _state["busy"] = False


@persistent
def musclerig_load_post(*_args):
    simulation.clear_runtime()
    for obj in bpy.data.objects:  # errors are re-checked in the file as loaded
        if obj.type == "MESH" and obj.musclerig_muscle.error:
            obj.musclerig_muscle.error = ""
    for scene in bpy.data.scenes:
        for message in migrate.upgrade_scene(scene):
            print(f"MuscleRig: {message}")


@persistent
def musclerig_undo_post(*_args):
    simulation.clear_runtime()


@persistent
def musclerig_depsgraph_update_post(scene, depsgraph=None):
    """A muscle entering Edit Mode: its vertices are remembered, so edits made there are found."""
    if depsgraph is None or _state["busy"]:
        return
    for update in depsgraph.updates:
        obj = getattr(update.id, "original", None)
        if isinstance(obj, bpy.types.Object) and obj.type == "MESH" and obj.mode == "EDIT" \
                and obj.musclerig_muscle.enabled:
            simulation.note_edit_mode(obj)


@persistent
def musclerig_render_init(scene, *_args):
    """Warns in the render log about dynamic muscles a render would show without their history."""
    for message in render_warnings(scene):
        print(f"MuscleRig: warning: {message}")


def render_warnings(scene) -> list[str]:
    out = []
    for obj in simulation.muscle_objects(scene):
        s = obj.musclerig_muscle
        if s.mode != "DYNAMIC" or s.error:
            continue
        if not s.baked:
            out.append(f"muscle '{obj.name}' is dynamic and not baked: frames rendered out of order, in chunks or on "
                       f"a farm show it without the motion before them; bake it (MuscleRig > Bake) or switch it to "
                       f"Quasi-Static")
        elif s.bake_start > scene.frame_start or s.bake_end < scene.frame_end:
            out.append(f"muscle '{obj.name}' is baked for frames {s.bake_start}-{s.bake_end} only; the render runs "
                       f"{scene.frame_start}-{scene.frame_end}: bake the whole range")
    return out


HANDLERS = (
    (bpy.app.handlers.frame_change_post, musclerig_frame_change_post),
    (bpy.app.handlers.load_post, musclerig_load_post),
    (bpy.app.handlers.undo_post, musclerig_undo_post),
    (bpy.app.handlers.redo_post, musclerig_undo_post),
    (bpy.app.handlers.depsgraph_update_post, musclerig_depsgraph_update_post),
    (bpy.app.handlers.render_init, musclerig_render_init),
)


def _remove_by_name(handler_list, name: str) -> None:
    # After Reload Scripts the function objects are new: match by module and name, not identity.
    for h in list(handler_list):
        if getattr(h, "__name__", "") == name and getattr(h, "__module__", "").endswith("handlers"):
            handler_list.remove(h)


def register():
    for handler_list, fn in HANDLERS:
        _remove_by_name(handler_list, fn.__name__)
        handler_list.append(fn)


def unregister():
    for handler_list, fn in HANDLERS:
        _remove_by_name(handler_list, fn.__name__)
    simulation.clear_runtime()
