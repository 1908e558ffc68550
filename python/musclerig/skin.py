"""Skins without Blender: a BODY skeleton's skin at any pose, from its joints' frames, its
primitives (the default body, or a model file's), bone meshes and muscles. `musclerig skin` uses it.

Frames: one per BODY joint (its frame after its DOFs, at the joint's origin), in the skeleton's
joint order; a primitive or bone on a joint rides on that joint's frame. A model file places
primitives and bones in a DOF node's frame (musclerig.model): model_primitives and model_bones
carry them into their joint's frame at a given pose.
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


def dof_in_joint(sk, state, dof: str) -> tuple[int, np.ndarray]:
    """(joint, M): the DOF node's joint and the rotation taking the DOF node's frame to the joint's
    frame (L_J) at the state's pose; both frames sit at the joint's origin. Raises ValidationError
    naming an unknown DOF."""
    d = sk.dof_index(dof)
    if d < 0:
        raise native.ValidationError(f"unknown DOF '{dof}' (see the skeleton's dof names)")
    j = sk.dof_joint[d]
    return j, np.asarray(state.joint_frame[j], dtype=np.float64).T @ np.asarray(state.dof_frame[d], dtype=np.float64)


def _joint_groups(spec_groups, sk, j) -> list:
    return list(spec_groups) or [body.joint_group(sk.joint_names[j]) or "root"]


def _shape_in_joint(M, s):
    """A model.ShapeSpec in a DOF node's frame as a native EllipsoidShape in its joint's frame."""
    q = _matrix_quat(M @ _quat_matrix(s.rotation))
    return native.EllipsoidShape(M @ np.asarray(s.centre, dtype=np.float64), q, np.asarray(s.axes, dtype=np.float64))


def model_primitives(sk, state, specs) -> list:
    """A model file's primitives (model.PrimitiveSpec, in their DOF nodes' frames) as native
    Primitives on their joints' frames. The DOF node's frame is taken at the state's pose: exact at
    that pose (where a later DOF of the same joint has turned, the node and the joint frame differ);
    at other poses the primitive rides on its joint. Groups: the spec's, else its joint's."""
    out = []
    for spec in specs:
        j, M = dof_in_joint(sk, state, spec.dof)
        p = native.Primitive()
        p.name = spec.name
        p.kind = spec.kind
        p.groups = _joint_groups(spec.groups, sk, j)
        p.frame = j
        p.stiffness = spec.stiffness
        p.shape = _shape_in_joint(M, spec.shape)
        if spec.deformable:
            p.deformable = True
            p.at_min = _shape_in_joint(M, spec.at_min or spec.shape)
            p.at_max = _shape_in_joint(M, spec.at_max or spec.shape)
            p.angle_min, p.angle_default, p.angle_max = spec.angle_min, spec.angle_default, spec.angle_max
        out.append(p)
    return out


def primitive_angles(sk, state, specs) -> np.ndarray:
    """Each primitive's reference angle at the state's pose (radians; its default angle when it is
    not deformable), in the order of model_primitives."""
    q = np.asarray(state.q, dtype=np.float64)
    return np.array([q[sk.dof_index(s.reference)] if s.deformable else s.angle_default for s in specs],
                    dtype=np.float64)


def model_bones(sk, state, bones, base: str) -> tuple[list, list]:
    """A model file's bones (model.BoneSpec: meshes in their DOF nodes' frames, files relative to
    `base`) as rigid sources (name, groups, joint, vertices [n, 3] mm in the joint's frame, faces),
    placed as model_primitives places primitives; and a warning per mesh that could not be read."""
    from .model import ModelFileError, resolve
    out, warnings = [], []
    for b in bones:
        j, M = dof_in_joint(sk, state, b.dof)
        try:
            V, F = native.read_mesh(resolve(base, b.file, f"bone '{b.name}' file"))
        except (native.MuscleRigError, ModelFileError) as exc:
            warnings.append(f"bone '{b.name}': {exc}; left out of the skin")
            continue
        out.append((b.name, _joint_groups(b.groups, sk, j), j, np.asarray(V, dtype=np.float64) @ M.T,
                    np.asarray(F, dtype=np.int32)))
    return out, warnings


def skin_at_rest(sk, primitives=None, params=None, name: str = "skin", rigid=()):
    """A native Skin over the skeleton at its zero pose (the default body's primitives unless given),
    with rigid sources (name, groups, joint, vertices in the joint's frame mm, faces), validated."""
    state = sk.state()
    sk.forward(state)
    O, R = joint_frames(sk, state)
    layout = native.build_skin_layout(rig(sk, state), O, R, params or native.SkinParams())
    s = native.Skin(name, layout, primitives if primitives is not None else default_primitives(sk, state))
    for source_name, groups, frame, V, F in rigid:
        s.add_rigid_source(source_name, groups, frame, V, F)
    s.validate(len(O))
    return s


def evaluate(skin, sk, state, angles=None) -> np.ndarray:
    """The skin's vertices (mm) at the state's pose (`angles`: the primitives' reference angles,
    None: each at its default)."""
    O, R = joint_frames(sk, state)
    skin.evaluate(O, R, angles)
    return skin.vertices


def write_obj(path: str, vertices, faces, scale: float = 1.0) -> None:
    with open(path, "w", encoding="utf-8") as f:
        f.write("# MuscleRig skin\n")
        for v in np.asarray(vertices) * scale:
            f.write(f"v {v[0]:.6f} {v[1]:.6f} {v[2]:.6f}\n")
        for t in np.asarray(faces) + 1:
            f.write(f"f {t[0]} {t[1]} {t[2]}\n")
