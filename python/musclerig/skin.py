"""Skins without Blender: a BODY skeleton's skin at any pose, from its joints' frames, its
primitives (the default body, or a model file's), bone meshes and muscles. `musclerig skin` uses it.

Frames: one per BODY joint (its frame after its DOFs, at the joint's origin), in the skeleton's
joint order; a primitive or bone on a joint rides on that joint's frame.
"""

from __future__ import annotations

import numpy as np

import musclerig_native as native

from . import body


def joint_frames(sk, state) -> tuple[np.ndarray, np.ndarray]:
    """(origins [joints, 3] mm, rotations [joints, 3, 3]) of the skeleton at the state's pose."""
    return np.array(state.joint_origin, dtype=np.float64), np.array(state.joint_frame, dtype=np.float64)


def landmarks(sk, state) -> tuple[dict, list]:
    """name -> (frame, local mm) on the joint frames, and the spine joints used."""
    O, R = joint_frames(sk, state)
    names = list(sk.joint_names)
    sites = {n: i for i, n in enumerate(sk.site_names)}
    site_pos = np.asarray(state.site_pos)

    def on(joint, world):
        j = names.index(joint)
        return j, tuple(R[j].T @ (np.asarray(world) - O[j]))

    out = {}
    spine = [j for j in body.SPINE_JOINTS if j in names]
    for j in spine:
        out[j] = (names.index(j), (0.0, 0.0, 0.0))
    for s in "rl":
        for k in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle"):
            out[f"{s}_{k}"] = (names.index(f"{s}_{k}"), (0.0, 0.0, 0.0))
        out[f"{s}_hand_tip"] = on(f"{s}_wrist", site_pos[sites[f"{s}_middle_tip"]])
        out[f"{s}_toe_tip"] = on(f"{s}_toe", site_pos[sites[f"{s}_toe_extr"]])
    out["head_top"] = on("vc8", site_pos[sites["head_top"]])
    return out, spine


def rig(sk, state) -> dict:
    points, spine = landmarks(sk, state)
    return body.skin_rig(lambda n: points[n], spine)


def default_primitives(sk, state) -> list:
    """The default body's primitives (musclerig.body) as native Primitives on the joint frames."""
    points, _ = landmarks(sk, state)
    O, R = joint_frames(sk, state)
    at = {k: O[f] + R[f] @ np.asarray(p) for k, (f, p) in points.items()}
    out = []
    for spec in body.default_primitives(lambda n: at[n]):
        f, _ = points[spec["joint"]]
        p = native.Primitive()
        p.name = spec["name"]
        p.kind = spec["kind"]
        p.groups = spec["groups"]
        p.frame = f
        q = _quat_matrix(spec["rotation"])
        local_rot = _matrix_quat(R[f].T @ q)
        p.shape = native.EllipsoidShape(R[f].T @ (np.asarray(spec["centre"]) - O[f]), local_rot, spec["axes"])
        out.append(p)
    return out


def _quat_matrix(q) -> np.ndarray:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _matrix_quat(R) -> tuple:
    return body._quat_from_matrix(np.asarray(R))


def skin_at_rest(sk, primitives=None, params=None, name: str = "skin"):
    """A native Skin over the skeleton at its zero pose (the default body's primitives unless given)."""
    state = sk.state()
    sk.forward(state)
    O, R = joint_frames(sk, state)
    layout = native.build_skin_layout(rig(sk, state), O, R, params or native.SkinParams())
    s = native.Skin(name, layout, primitives if primitives is not None else default_primitives(sk, state))
    s.validate(len(O))
    return s


def evaluate(skin, sk, state) -> np.ndarray:
    """The skin's vertices (mm) at the state's pose."""
    O, R = joint_frames(sk, state)
    skin.evaluate(O, R)
    return skin.vertices


def write_obj(path: str, vertices, faces, scale: float = 1.0) -> None:
    with open(path, "w", encoding="utf-8") as f:
        f.write("# MuscleRig skin\n")
        for v in np.asarray(vertices) * scale:
            f.write(f"v {v[0]:.6f} {v[1]:.6f} {v[2]:.6f}\n")
        for t in np.asarray(faces) + 1:
            f.write(f"f {t[0]} {t[1]} {t[2]}\n")
