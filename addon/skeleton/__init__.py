"""The BODY skeleton in Blender: armatures built from templates, posing by DOF, rig mapping."""
