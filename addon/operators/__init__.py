"""Operators, one module per workflow."""

from . import mapping, muscles, skeleton

MODULES = (skeleton, mapping, muscles)


def register():
    for m in MODULES:
        m.register()


def unregister():
    for m in reversed(MODULES):
        m.unregister()
