"""Where Blender's Alembic and USD exporters put an object's mesh in the file they write, from the
paths the file holds: names are made safe the way each exporter makes them (no bpy)."""

from __future__ import annotations

import re

FORMATS = ("ABC", "USD")


def safe_name(name: str, fmt: str, unicode_usd: bool = False) -> str:
    """An object's or mesh's name as the exporter writes it: Alembic replaces spaces, dots and
    colons with '_'; USD makes a valid identifier (every byte but ASCII letters, digits and '_'
    becomes '_', and a leading digit gets a '_' before it). With unicode_usd (Blender 5.2's USD
    exporter; 4.5's is ASCII: the add-on's compat.USD_UNICODE_NAMES), USD keeps every character of a
    Unicode identifier (a letter such as 'é' stays) and replaces each other character by one '_'."""
    if fmt == "ABC":
        return re.sub(r"[ .:]", "_", name)
    if fmt == "USD" and unicode_usd:
        out = "".join(c if ("a" + c).isidentifier() else "_" for c in name)
        if not out:
            return "_"
        return "_" + out if not out[0].isidentifier() else out
    if fmt == "USD":
        # byte by byte, as USD's TfMakeValidIdentifier does (a non-ASCII letter is several bytes)
        out = "".join(chr(b) if chr(b).isascii() and (chr(b).isalnum() or b == ord("_")) else "_"
                      for b in name.encode("utf-8"))
        if not out:
            return "_"
        return "_" + out if out[0].isdigit() else out
    raise ValueError(f"cache format '{fmt}': choose one of {', '.join(FORMATS)}")


def mesh_path(paths, object_name: str, mesh_name: str, fmt: str, unicode_usd: bool = False) -> str | None:
    """The one path among `paths` that is the object's mesh (".../<object>/<mesh>"), or None when
    the file has none or more than one that could be it (unicode_usd: as safe_name)."""
    tail = f"/{safe_name(object_name, fmt, unicode_usd)}/{safe_name(mesh_name, fmt, unicode_usd)}"
    found = [p for p in paths if p.endswith(tail)]
    return found[0] if len(found) == 1 else None
