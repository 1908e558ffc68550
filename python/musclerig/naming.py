"""Left/right names (no Blender): the other side's name of a bone or object in the conventions
riggers use: `.L`/`.R`, `_L`/`_R`, `-L`/`-R` (any case) at the end, `Left`/`Right` anywhere
(Mixamo's `mixamorig:LeftArm`), and BODY's `l_`/`r_` (or `L_`/`R_`) prefixes."""

from __future__ import annotations

import re

_SUFFIX = re.compile(r"(?P<sep>[._\-])(?P<side>[LRlr])(?P<num>(\.\d+)?)$")
_PREFIX = re.compile(r"^(?P<side>[LRlr])(?P<sep>[_.\-])")
_WORDS = (("Left", "Right"), ("left", "right"), ("LEFT", "RIGHT"))


def mirror_name(name: str) -> str | None:
    """The other side's name, or None when the name carries no side."""
    m = _SUFFIX.search(name)
    if m:
        side = m["side"]
        other = {"L": "R", "R": "L", "l": "r", "r": "l"}[side]
        return name[:m.start()] + m["sep"] + other + m["num"]
    m = _PREFIX.match(name)
    if m:
        other = {"L": "R", "R": "L", "l": "r", "r": "l"}[m["side"]]
        return other + name[1:]
    for a, b in _WORDS:
        if a in name:
            return name.replace(a, b, 1)
        if b in name:
            return name.replace(b, a, 1)
    return None
