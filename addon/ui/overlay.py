"""Viewport drawing: action lines, particles, force vectors and contact (never in renders or background).

`overlay_geometry` says what is drawn (plain lists of world-space points, testable without a GPU);
`_draw` only hands it to the GPU.
"""

from __future__ import annotations

import bpy
import numpy as np

from ..muscle import contact, drive, runtime

_handle = {"draw": None}
FORCE_KINDS = {"ELASTIC": 0, "CURVATURE": 1, "RESULTANT": 2}
FORCE_LENGTH = 0.02  # metres: the longest force vector drawn


def overlay_geometry(scene) -> dict[str, list]:
    """World units: "lines" (segment end pairs along every action line, round its wraps), "particles" (the grid
    nodes of muscles displayed as particles) and "forces" (pairs node, node + force, the largest
    FORCE_LENGTH long, for muscles showing forces) and "contact" (the nodes pressed on a collider, for
    muscles showing contact)."""
    lines, points, forces, pressed = [], [], [], []
    for obj in runtime.muscle_objects(scene):
        s = obj.musclerig_muscle
        rt = runtime.RUNTIME.get(obj.name)
        if s.show_action_lines:
            paths = runtime.system().shown_paths(rt.handle) if rt is not None and rt.last_decision else []
            shape = [k for k, _ in drive.shape_lines(s)]
            for k, line in enumerate(s.lines):
                if line.wraps and k in shape and shape.index(k) < len(paths):  # round the wraps, as simulated
                    pts = [tuple(p) for p in paths[shape.index(k)] / rt.mm]
                else:
                    pts = [tuple(p.target.matrix_world.translation) for p in line.points if p.target is not None]
                lines += [v for a, b in zip(pts, pts[1:]) for v in (a, b)]
        if rt is None or rt.shown_nodes is None:
            continue
        nodes = rt.shown_nodes / rt.mm
        if s.display == "PARTICLES":
            points += [tuple(p) for p in nodes]
        if s.show_forces != "NONE":
            f = rt.muscle.forces(FORCE_KINDS[s.show_forces]).astype(np.float64)
            scale = FORCE_LENGTH / max(float(np.linalg.norm(f, axis=1).max()), 1e-12)
            for p, v in zip(nodes, f):
                forces += [tuple(p), tuple(p + scale * v)]
        if s.show_contact and s.contact_thickness > 0:
            pressed += [tuple(p) for p in contact.pressed_points(obj) / rt.mm]
    return {"lines": lines, "particles": points, "forces": forces, "contact": pressed}


def _draw():
    import gpu
    from gpu_extras.batch import batch_for_shader
    geometry = overlay_geometry(bpy.context.scene)
    shader = gpu.shader.from_builtin("UNIFORM_COLOR")
    gpu.state.line_width_set(2.0)
    for key, kind, color in (("lines", "LINES", (1.0, 0.85, 0.1, 1.0)), ("forces", "LINES", (0.2, 0.8, 1.0, 1.0)),
                             ("particles", "POINTS", (1.0, 0.3, 0.3, 1.0)),
                             ("contact", "POINTS", (1.0, 0.1, 0.9, 1.0))):
        if geometry[key]:
            batch = batch_for_shader(shader, kind, {"pos": geometry[key]})
            shader.uniform_float("color", color)
            batch.draw(shader)


def register():
    if bpy.app.background:  # no GPU context in background Blender
        return
    _handle["draw"] = bpy.types.SpaceView3D.draw_handler_add(_draw, (), "WINDOW", "POST_VIEW")


def unregister():
    if _handle["draw"] is not None:
        bpy.types.SpaceView3D.draw_handler_remove(_handle["draw"], "WINDOW")
        _handle["draw"] = None
