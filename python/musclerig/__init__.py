"""MuscleRig: anatomical, physically based muscles for Blender.

The native core is the ``musclerig_native`` extension module; this package holds the pure-Python
helpers shared by the command-line tool and the Blender add-on.
"""

__version__ = "0.1.0"
