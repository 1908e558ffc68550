"""Settings saved by earlier versions of the add-on, brought up to date when a file loads."""

from __future__ import annotations

import numpy as np

from .. import units
from . import properties


def upgrade_scene(scene) -> list[str]:
    """Converts the muscles of `scene` saved with an older settings layout; returns what it did.

    Version 1 kept lengths in mm (tendons, wrap radii, length stepsize) and no rest frame. Version 2
    keeps them in Blender units, shown in the scene's unit system, and records the rest frame: for
    old muscles, the frame they are in when the file loads (the best guess of where they were bound).
    """
    done = []
    mm = units.mm_per_unit(scene)
    for obj in scene.objects:
        if obj.type != "MESH":
            continue
        s = obj.musclerig_muscle
        if not s.bound_vertices or s.data_version >= properties.MUSCLE_DATA_VERSION:
            continue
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
        s.data_version = properties.MUSCLE_DATA_VERSION
        done.append(f"muscle '{obj.name}': settings from an earlier version converted (lengths now in scene units)")
    return done
