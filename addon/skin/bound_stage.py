"""The bound stage of the frame pipeline, after the skins: every mesh bound to muscles (bind.py)
gets its bulge shape key rewritten from the muscles as the muscle stage left them.

1. native: the binding's frame step reads each bound muscle's grid nodes from the muscle system
   (live, cached or baked alike) and gives every vertex its displacement along its rest normal;
2. write: reference shape + displacement into the shape key with one `foreach_set`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .. import native, status, units
from ..muscle import runtime as muscle_runtime
from . import params


class BoundError(Exception):
    """A bound mesh that cannot run; the message names it and what to do."""


@dataclass
class BoundRuntime:
    binding: object      # musclerig_native.BulgeBinding
    structure: tuple
    scratch: np.ndarray  # float32 [n, 3]
    missing: list        # bound muscles that are not running now


RUNTIME: dict = {}


def changed(name: str | None = None) -> None:
    """A binding's settings or muscles changed: built again on the next frame."""
    if name is None:
        RUNTIME.clear()
    else:
        RUNTIME.pop(name, None)
        status.resume(name)


def bound_objects(scene) -> list:
    return [o for o in scene.objects if o.type == "MESH" and o.musclerig_bound.enabled]


def structure(obj, scene) -> tuple:
    s = obj.musclerig_bound
    muscles = tuple((name, muscle_runtime.RUNTIME[name].handle) for name in sorted(obj.get("musclerig_binding", {})
                                                                                  .get("muscles", {}).keys())
                    if name in muscle_runtime.RUNTIME and not status.stopped(name))
    return (s.armature.name if s.armature else "", params.signature(s, which="bulge"), muscles,
            len(obj.data.vertices), s.key_name, units.mm_per_unit(scene))


def _reference(obj):
    keys = obj.data.shape_keys
    ref = keys.reference_key
    co = np.empty(3 * len(ref.data), dtype=np.float32)
    ref.data.foreach_get("co", co)
    no = np.empty(3 * len(obj.data.vertices), dtype=np.float32)
    obj.data.vertex_normals.foreach_get("vector", no)
    return co.reshape(-1, 3).astype(np.float64), no.reshape(-1, 3).astype(np.float64)


def build(obj, scene) -> BoundRuntime:
    from . import bind
    s = obj.musclerig_bound
    data = bind.stored(obj)
    if data is None:
        raise BoundError(f"bound mesh '{obj.name}': its binding data is missing; press Bind to Muscles again")
    V, Nm, nodes = data
    if len(V) != len(obj.data.vertices):
        raise BoundError(f"bound mesh '{obj.name}': it has {len(obj.data.vertices)} vertices but was bound with "
                         f"{len(V)}; press Bind to Muscles again")
    keys = obj.data.shape_keys
    if keys is None or keys.key_blocks.get(s.key_name) is None:
        raise BoundError(f"bound mesh '{obj.name}': its shape key '{s.key_name}' was removed; "
                         "press Bind to Muscles again")
    names = [n for n in sorted(nodes) if n in muscle_runtime.RUNTIME and not status.stopped(n)]
    missing = [n for n in sorted(nodes) if n not in names]
    mm = units.mm_per_unit(scene)
    basis, rest_normals = _reference(obj)
    N = native.native
    try:
        binding = N.BulgeBinding(obj.name, V, Nm, muscle_runtime.system(),
                                 [muscle_runtime.RUNTIME[n].handle for n in names], [nodes[n] for n in names],
                                 params.to_native(s, mm, "bulge"), basis, rest_normals, 1.0 / mm)
    except N.MuscleRigError as exc:
        raise BoundError(str(exc)) from None
    return BoundRuntime(binding, structure(obj, scene), np.empty((len(V), 3), dtype=np.float32), missing)


def runtime_for(obj, scene) -> BoundRuntime:
    rt = RUNTIME.get(obj.name)
    if rt is not None and rt.structure == structure(obj, scene):
        return rt
    rt = build(obj, scene)
    RUNTIME[obj.name] = rt
    return rt


@dataclass
class Timing:
    solve: float = 0.0
    write: float = 0.0
    meshes: int = 0
    vertices: int = 0

    @property
    def total(self) -> float:
        return self.solve + self.write


LAST_TIMING = Timing()


def evaluate(objects, scene, on_error, write: bool = True) -> Timing:
    timing = Timing()
    N = native.native
    for obj in objects:
        t0 = time.perf_counter()
        try:
            rt = runtime_for(obj, scene)
            rt.binding.evaluate_scene(muscle_runtime.system())
            rt.binding.write(rt.scratch)
        except BoundError as exc:
            on_error(obj, str(exc))
            continue
        except N.MuscleRigError as exc:
            on_error(obj, f"bound mesh '{obj.name}': {exc}")
            continue
        if rt.missing:
            status.warn(obj.name, f"bound mesh '{obj.name}': muscles {', '.join(rt.missing)} are not running; "
                                  "it does not follow them")
        else:
            status.unwarn(obj.name)
        t1 = time.perf_counter()
        if write:
            try:
                key = obj.data.shape_keys.key_blocks[obj.musclerig_bound.key_name]
                key.points.foreach_set("co", rt.scratch.ravel())  # the bulk path (Blender 4.1+)
                obj.data.shape_keys.update_tag()
                obj.data.update_tag()
            except (RuntimeError, AttributeError, KeyError) as exc:
                on_error(obj, f"bound mesh '{obj.name}': its shape key could not be written ({exc})")
                continue
        t2 = time.perf_counter()
        timing.solve += 1000 * (t1 - t0)
        timing.write += 1000 * (t2 - t1)
        timing.meshes += 1
        timing.vertices += len(rt.scratch)
    global LAST_TIMING
    LAST_TIMING = timing
    return timing


class BoundStage:
    """The pipeline's bound stage (pipeline.py), after the skin stage."""
    name = "bound"

    def objects(self, scene) -> list:
        return [o for o in bound_objects(scene) if not o.musclerig_bound.error and not status.stopped(o.name)]

    def run(self, scene, depsgraph, on_error) -> Timing:
        return evaluate(self.objects(scene), scene, on_error)
