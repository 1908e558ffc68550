"""Files a model names (a .M's template, bones and muscle shapes; an .osim's bone meshes), read only
from where the model's sender may point (no bpy).

A model file comes from anyone, and the names in it are the sender's: `../../.ssh/id_rsa` or
`/etc/shadow` would otherwise be read (and an imported mesh leaves with the .blend). A referenced
file is read only when it lies in the model's folder or below it, or in a folder the user chose:
the `roots` a caller passes, and MUSCLERIG_MODEL_ROOTS (os.pathsep-separated). Links are resolved
before the check. Anything else is refused naming the model and the reference.
"""

from __future__ import annotations

import os

ROOTS_ENV = "MUSCLERIG_MODEL_ROOTS"


class OutsideModelFolder(ValueError):
    """A model names a file outside the folders it may read from; the message says which and how to allow it."""


def real(path: str) -> str:
    return os.path.normcase(os.path.realpath(os.path.abspath(path)))


def inside(path: str, root: str) -> bool:
    """Whether `path` is `root` or below it, links resolved."""
    p, r = real(path), real(root)
    return p == r or p.startswith(r.rstrip(os.sep) + os.sep)


def allowed_roots(base: str, roots=()) -> list[str]:
    """The model's folder, the chosen `roots` and MUSCLERIG_MODEL_ROOTS'."""
    extra = [p for p in os.environ.get(ROOTS_ENV, "").split(os.pathsep) if p]
    return [base, *roots, *extra]


def referenced(base: str, name: str, what: str, model: str = "", roots=()) -> str:
    """The path of file `name` that a model in folder `base` refers to (relative to `base`, or
    absolute), if it may be read; else OutsideModelFolder naming `model`, `what` and `name`."""
    path = name if os.path.isabs(name) else os.path.join(base, name)
    if any(inside(path, r) for r in allowed_roots(base, roots)):
        return path
    raise OutsideModelFolder(
        f"{model or base}: {what} '{name}' lies outside the model's folder ({base}), so it is not read (a model from "
        f"elsewhere could name any file). If you trust it, copy the file beside the model, or add its folder to "
        f"{ROOTS_ENV}")


class NotAFile(ValueError):
    """A path from a file that is not a regular file of the kind expected; the message names it."""


def regular_file(path: str, endings, what: str) -> str:
    """`path` if it is a regular file ending in one of `endings` (a path a .blend stores for a file
    MuscleRig reads again: an armature's template, an OpenSim armature's model; no `endings`: any),
    else NotAFile: never a folder, a pipe or a device (which would block the reader), nor another
    kind of file."""
    import stat
    if endings and not any(path.lower().endswith(e) for e in endings):
        raise NotAFile(f"{what}: '{path}' is not a {' or '.join(endings)} file; it is not read")
    try:
        st = os.stat(path)
    except OSError as exc:
        raise NotAFile(f"{what}: '{path}': {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise NotAFile(f"{what}: '{path}' is not a regular file; it is not read")
    return path
