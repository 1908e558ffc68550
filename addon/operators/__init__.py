"""Operators, one module per workflow."""

from . import contact, mapping, model_file, muscles, osim, pipeline, shape_keys, shot, skeleton, skin

MODULES = (skeleton, mapping, muscles, contact, skin, model_file, osim, pipeline, shape_keys, shot)


def register():
    for m in MODULES:
        m.register()


def unregister():
    for m in reversed(MODULES):
        m.unregister()
