"""The skin stage of the frame pipeline, after the muscles: brings every skin to the scene's frame.

1. read: per skin its armature's pose bones in one bulk read and its primitives' and bone meshes'
   world transforms (one RigPose), and each deformable primitive's reference angle;
2. native: one call casts every contour's rays against the primitives, bones and the muscles'
   surfaces as the muscle stage left them, and tessellates the B-spline patches;
3. write: the skin's vertices to its mesh with one `foreach_set`; deformable primitives' elements
   are shaped as the skin used them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .. import native, status, units
from ..muscle import drive
from ..muscle import runtime as muscle_runtime
from . import runtime, sources


@dataclass
class Timing(status.StageTiming):
    skins: int = 0


LAST_TIMING = Timing()


def _affine(obj, mm: float) -> np.ndarray:
    """World mm to the skin object's local space (3x4)."""
    W = np.array(obj.matrix_world, dtype=np.float64)
    inv = np.linalg.inv(W)
    inv[:3, :3] /= mm
    return inv[:3, :]


def evaluate(objects, scene, depsgraph, on_error, write: bool = True) -> Timing:
    timing = Timing()
    mm = units.mm_per_unit(scene)
    N = native.native
    for obj in objects:
        t0 = time.perf_counter()
        try:
            rt = runtime.runtime_for(obj, scene)
            runtime.refresh_primitives(rt, obj)
            arm = obj.musclerig_skin.armature
            pose = drive.rig_pose(rt.layout, depsgraph, mm)
            angles = np.array([sources.reference_angle(p, arm, depsgraph) if p.musclerig_primitive.deformable
                               else p.musclerig_primitive.angle_default for p in rt.primitives], dtype=np.float64)
            t1 = time.perf_counter()
            rt.skin.evaluate_scene(pose, angles, muscle_runtime.system())
            ev = obj.evaluated_get(depsgraph) if depsgraph is not None else obj
            rt.skin.write(rt.scratch, _affine(ev, mm))
            t2 = time.perf_counter()
        except (runtime.SkinError, sources.SourceError) as exc:
            on_error(obj, str(exc))
            continue
        except N.MuscleRigError as exc:
            on_error(obj, f"skin '{obj.name}': {exc}")
            continue
        report = rt.skin.miss_report()
        if report:
            status.warn(obj.name, f"skin '{obj.name}': {report}; give those groups a primitive, bone or muscle "
                                  f"there, or lengthen the Ray Length")
        else:
            status.unwarn(obj.name)
        if write:
            try:
                obj.data.attributes["position"].data.foreach_set("vector", rt.scratch.ravel())
                obj.data.update()
                _show_deformed(rt, arm, angles)
            except (RuntimeError, AttributeError, KeyError) as exc:  # refused under a render's locked interface
                on_error(obj, f"skin '{obj.name}': its mesh could not be written ({exc})")
                continue
        t3 = time.perf_counter()
        timing.add(t0, t1, t2, t3)
        timing.skins += 1
    global LAST_TIMING
    LAST_TIMING = timing
    return timing


def _show_deformed(rt, arm, angles) -> None:
    """Deformable primitives' elements take the shape the skin used (so the viewport shows it)."""
    N = native.native
    for i, p in enumerate(rt.primitives):
        if not p.musclerig_primitive.deformable:
            continue
        shape = N.primitive_shape_at(rt.natives[i], float(angles[i]))
        sources.set_element_shape(p, tuple(shape.centre / rt.mm), tuple(shape.rotation), tuple(shape.axes / rt.mm))
    rt.element_signatures = [sources.element_signature(p) for p in rt.primitives]


class SkinStage:
    """The pipeline's skin stage (pipeline.py), after the muscle stage."""
    name = "skin"

    def objects(self, scene) -> list:
        return [o for o in sources.skin_objects(scene) if not o.musclerig_skin.error and not status.stopped(o.name)]

    def run(self, scene, depsgraph, on_error) -> Timing:
        return evaluate(self.objects(scene), scene, depsgraph, on_error)
