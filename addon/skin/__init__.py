"""The skin layer (thesis chapter 5): volume primitives, skin groups, the ray-cast B-spline skin
over bones, muscles and primitives, and its stage in the frame pipeline."""
