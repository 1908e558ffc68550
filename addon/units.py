"""Blender units <-> the native core's millimetres. No bpy.

The core works in mm. A Blender length of 1 unit is `scale_length` metres (Scene > Units > Unit
Scale), so one unit is 1000 * scale_length mm. Every length that crosses to the core goes through
`mm_per_unit`; lengths shown in panels and operators are Blender lengths (unit="LENGTH"), which
Blender displays in the scene's unit system.
"""

from __future__ import annotations

import math


def mm_per_unit(scene) -> float:
    """Millimetres per Blender unit in `scene` (1000 with the default unit scale)."""
    scale = float(getattr(getattr(scene, "unit_settings", None), "scale_length", 1.0) or 1.0)
    if not math.isfinite(scale) or scale <= 0:
        scale = 1.0
    return 1000.0 * scale
