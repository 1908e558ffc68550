"""Muscles on Blender objects: parameters, the native runtime, the frame stage, bakes."""
