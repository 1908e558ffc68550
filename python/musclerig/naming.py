"""Left/right names (no Blender): the other side's name of a bone or object in the conventions
riggers use: `.L`/`.R`, `_L`/`_R`, `-L`/`-R` (any case) at the end, `Left`/`Right` anywhere
(Mixamo's `mixamorig:LeftArm`), and BODY's `l_`/`r_` (or `L_`/`R_`) prefixes; and names as file
names, one to one (`file_stem`, `unique_files`)."""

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


_FILE_SAFE = re.compile(r"[A-Za-z0-9_.\-]")


def file_stem(name: str) -> str:
    """A name as a file-name part, one to one: ASCII letters, digits, '_', '-' and '.' (not first)
    stay; every other character becomes '~' and its code in hex with a ';' ('biceps R' ->
    'biceps~20;R'), so two objects never share a file, whatever their names ('biceps.R' and
    'biceps_R' differ), and no name is a path or a hidden file."""
    return "".join(c if _FILE_SAFE.fullmatch(c) and not (i == 0 and c == ".") else f"~{ord(c):x};"
                   for i, c in enumerate(name)) or "~;"


def unique_files(names, ext: str) -> dict:
    """{name: file name} for files written side by side: file_stem + ext, and where two would differ
    only in case (one file on macOS and Windows) a '-2', '-3', ... after the later one."""
    out, taken = {}, set()
    for name in names:
        stem = file_stem(name)
        file, n = stem + ext, 1
        while file.casefold() in taken:
            n += 1
            file = f"{stem}-{n}{ext}"
        taken.add(file.casefold())
        out[name] = file
    return out
