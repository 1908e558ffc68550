"""Settings saved by earlier versions of the add-on, brought up to date when a file loads."""

from __future__ import annotations

import numpy as np
from mathutils import Vector

from .. import units
from . import properties


def upgrade_scene(scene) -> list[str]:
    """Converts the muscles of `scene` saved with an older settings layout; returns what it did.

    Version 1 kept lengths in mm (tendons, wrap radii, length stepsize) and no rest frame. Version 2
    keeps them in Blender units, shown in the scene's unit system, and records the rest frame: for
    old muscles, the frame they are in when the file loads (the best guess of where they were bound).
    Version 3 keeps every point's and wrap's rest place (Blender units), where version 2 kept only
    the heads' rest ends (mm): control points and wraps take where they are when the file loads.
    """
    done = []
    mm = units.mm_per_unit(scene)
    for obj in scene.objects:
        if obj.type != "MESH":
            continue
        s = obj.musclerig_muscle
        if not s.bound_vertices or s.data_version >= properties.MUSCLE_DATA_VERSION:
            continue
        if s.data_version < 2:
            for line in s.lines:
                line.tendon_origin /= mm
                line.tendon_insertion /= mm
                for w in line.wraps:
                    w.radius /= mm
            s.length_stepsize /= mm
            if not any(s.rest_matrix):
                s.rest_matrix = [v for row in obj.matrix_world for v in row]
                s.rest_basis = [v for row in obj.matrix_basis for v in row]
            origin = s.lines[0].points[0].target if len(s.lines) and len(s.lines[0].points) else None
            if origin is not None:
                s.rest_turn = tuple(origin.matrix_world.to_quaternion())
            s.rest_scale = 1.0 if s.armature is None else float(np.cbrt(abs(np.linalg.det(
                np.array(s.armature.matrix_world)[:3, :3]))))
        for k, line in enumerate(s.lines):
            ends = ((s.rest_origin, s.rest_insertion) if k == 0 else (line.rest_origin, line.rest_insertion))
            for i, p in enumerate(line.points):
                if any(p.rest_mm):
                    continue  # already kept
                if i in (0, len(line.points) - 1):
                    p.rest_mm = tuple(ends[0 if i == 0 else 1])
                elif p.target is not None:
                    p.rest_mm = tuple(np.array(p.target.matrix_world.translation) * mm)
            for w in line.wraps:
                if w.target is not None:
                    w.rest_mm = tuple(np.array(w.target.matrix_world.translation) * mm)
                    w.rest_axis = tuple(w.target.matrix_world.to_quaternion() @ Vector((0.0, 0.0, 1.0)))
        s.rest_mm_per_unit = mm
        s.data_version = properties.MUSCLE_DATA_VERSION
        done.append(f"muscle '{obj.name}': settings from an earlier version converted (lengths in scene units, "
                    f"rest places on the points)")
    return done


def _fcurves(obj) -> list:
    from .. import compat
    return compat.fcurves(obj)


def keyed_set_up(scene) -> list[str]:
    """Muscles of `scene` whose set-up parameters carry keys (files from versions that let them be
    keyframed): only activation is read per frame, so those keys do nothing; said once per muscle."""
    from . import params
    fixed = {f"musclerig_muscle.{r['name']}": params.label(r) for r in params.table() if not params.flag(r, "animated")}
    out = []
    for obj in scene.objects:
        if obj.type != "MESH" or not obj.musclerig_muscle.bound_vertices:
            continue
        keyed = sorted({fixed[fc.data_path] for fc in _fcurves(obj) if fc.data_path in fixed})
        if keyed:
            out.append(f"muscle '{obj.name}': {', '.join(keyed)} {'is' if len(keyed) == 1 else 'are'} keyframed, but only "
                       f"Activation is animatable: the keys are ignored (the muscle uses the value in the panel); "
                       f"delete them in the Graph Editor")
    return out
