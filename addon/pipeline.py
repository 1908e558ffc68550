"""The frame pipeline: the ordered stages that bring the scene to a frame: the muscles, then the
skin over them, then the character meshes bound to them. Every stage runs the same way live, in bakes and in renders; errors stop the one
object concerned (status.py) and never escape into Blender.

Before them, in `frame_change_pre`, the pre-frame stages (PRE_STAGES) pose what the frame's
evaluation then reads: OpenSim armatures posed from their coordinates (skeleton/osim_rig.py)."""

from __future__ import annotations

import traceback

from . import status
from .muscle.stage import MuscleStage
from .skin.bound_stage import BoundStage
from .skeleton.osim_rig import OsimStage
from .skin.stage import SkinStage

STAGES = [MuscleStage(), SkinStage(), BoundStage()]
PRE_STAGES = [OsimStage()]


def stop(obj, message: str) -> None:
    """Stops one object with a message for the artist (kept even where writing it is refused)."""
    from .muscle import runtime
    from .skin import bound_stage
    from .skin import runtime as skin_runtime
    if obj.type == "ARMATURE" and obj.musclerig_osim.is_model:
        holder = obj.musclerig_osim
    elif obj.musclerig_skin.enabled:
        skin_runtime.RUNTIME.pop(obj.name, None)
        holder = obj.musclerig_skin
    elif obj.musclerig_bound.enabled:
        bound_stage.RUNTIME.pop(obj.name, None)
        holder = obj.musclerig_bound
    else:
        runtime.drop(obj.name)
        holder = obj.musclerig_muscle
    status.ERRORS[obj.name] = message
    try:
        holder.error = message
    except Exception:  # writing ID data is refused in some contexts (e.g. a render's locked interface)
        pass
    print(f"MuscleRig: {message}")


def _run(stages, scene, depsgraph) -> dict:
    timings = {}
    for stage in stages:
        try:
            timings[stage.name] = stage.run(scene, depsgraph, stop)
        except Exception as exc:  # a bug must not take Blender down: stop these objects, say why
            traceback.print_exc()
            for obj in stage.objects(scene):
                stop(obj, f"internal error in the {stage.name} stage: {exc}")
    return timings


def evaluate_pre(scene, depsgraph) -> dict:
    """Runs the pre-frame stages at the scene's new (sub)frame, before Blender evaluates it."""
    return _run(PRE_STAGES, scene, depsgraph)


def evaluate(scene, depsgraph) -> dict:
    """Runs every stage at the scene's current frame; returns each stage's timing by name. A stage
    that fails unexpectedly stops the objects it was handling and says so."""
    return _run(STAGES, scene, depsgraph)
