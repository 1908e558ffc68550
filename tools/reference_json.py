"""What the reference-figure tools (opensim_reference.py, opensim_small_models.py) share: rounding and
a diffable JSON layout for the figures tests commit."""

from __future__ import annotations

import json


def r6(x: float) -> float:
    """Rounded to 6 decimals (mm figures); -0.0 written as 0.0."""
    return round(float(x), 6) + 0.0


def r9(x: float) -> float:
    """Rounded to 9 decimals (rad, m, rotation entries); -0.0 written as 0.0."""
    return round(float(x), 9) + 0.0


def compact_json(obj, indent: int = 0, width: int = 360) -> str:
    """JSON with small containers on one line (diffable, a few lines per muscle)."""
    flat = json.dumps(obj, separators=(",", ":"))
    if len(flat) + indent <= width or not isinstance(obj, (dict, list)) or not obj:
        return flat
    pad = " " * (indent + 1)
    if isinstance(obj, dict):
        items = [f"{pad}{json.dumps(k)}:{compact_json(v, indent + 1, width)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + "\n" + " " * indent + "}"
    items = [pad + compact_json(v, indent + 1, width) for v in obj]
    return "[\n" + ",\n".join(items) + "\n" + " " * indent + "]"
