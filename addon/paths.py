"""Where the bundled sample files are (no bpy)."""

import os

_HERE = os.path.dirname(os.path.abspath(__file__))


def bundled(name: str) -> str:
    """A bundled sample: in the extension (data/) or, from a source checkout, the repo's samples/."""
    for folder in (os.path.join(_HERE, "data"), os.path.join(os.path.dirname(_HERE), "samples")):
        path = os.path.join(folder, name)
        if os.path.exists(path):
            return path
    return os.path.join(_HERE, "data", name)
