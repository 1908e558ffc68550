"""Operators, one module per workflow."""

from . import mapping, skeleton

MODULES = (skeleton, mapping)


def register():
    for m in MODULES:
        m.register()


def unregister():
    for m in reversed(MODULES):
        m.unregister()
