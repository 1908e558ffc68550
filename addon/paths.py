"""Where the bundled sample files are (no bpy)."""

import os

_HERE = os.path.dirname(os.path.abspath(__file__))


def bundled(name: str) -> str:
    """A bundled sample: in the extension (data/), from a source checkout the repo's samples/, or
    beside the add-on copy installed in the musclerig package (musclerig/data)."""
    for folder in (os.path.join(_HERE, "data"), os.path.join(os.path.dirname(_HERE), "samples"),
                   os.path.join(os.path.dirname(_HERE), "data")):
        path = os.path.join(folder, name)
        if os.path.exists(path):
            return path
    return os.path.join(_HERE, "data", name)


def relative_path_options() -> set:
    """StringProperty options for a file or folder path that may be relative to the .blend (`//`)."""
    from .compat import relative_path_options as options  # bpy only when asked
    return options()
