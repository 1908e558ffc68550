"""The skin's landmarks on an armature: which bone plays each BODY joint (a BODY armature's bones
are its joints; another rig's come from its mapping), where the tips of the head, hands and feet
are, and the rest frames a skin's layout is built on."""

from __future__ import annotations

import bpy
import numpy as np

from .. import native
from musclerig import body, file_refs


class RigError(Exception):
    """The armature cannot carry a skin; the message names it and what to map."""


def joint_bones(arm) -> dict:
    """BODY joint -> bone name for this armature."""
    s = arm.data.musclerig
    if s.is_body_skeleton:
        return {b.name: b.name for b in arm.data.bones}
    return {item.name: item.bone for item in s.joint_map if item.bone and item.bone in arm.data.bones}


def bone_joints(arm) -> dict:
    """Bone name -> BODY joint (the inverse of joint_bones)."""
    return {b: j for j, b in joint_bones(arm).items()}


def joint_of_bone(arm, bone: str, cache: dict | None = None) -> str | None:
    """The BODY joint a bone plays, or its nearest mapped ancestor's (a finger rides with its hand)."""
    joints = cache if cache is not None else bone_joints(arm)
    b = arm.data.bones.get(bone)
    while b is not None:
        if b.name in joints:
            return joints[b.name]
        b = b.parent
    return None


_SITES: dict = {}


def _body_site_mm(arm, site: str):
    """A BODY armature's site (e.g. head_top) at the zero pose, armature space mm."""
    s = arm.data.musclerig
    key = (s.template_path, s.joint_limits_path, s.total_height, s.frontal_ratio, s.high_lateral_scale,
           s.low_lateral_scale, s.spine_ratio, site)
    if key not in _SITES:
        try:  # paths from the .blend: regular files of their kind, never a pipe or device that would block
            file_refs.regular_file(bpy.path.abspath(s.template_path), (".tpl",), f"armature '{arm.name}': Template")
            if s.joint_limits_path:
                file_refs.regular_file(bpy.path.abspath(s.joint_limits_path), (".jts",),
                                       f"armature '{arm.name}': Joint Limits")
            loaded = native.skeleton_loader.load_skeleton(
                bpy.path.abspath(s.template_path), bpy.path.abspath(s.joint_limits_path) or None,
                total_height=s.total_height, frontal_ratio=s.frontal_ratio, high_lateral_scale=s.high_lateral_scale,
                low_lateral_scale=s.low_lateral_scale, spine_ratio=s.spine_ratio)
            sk = loaded.skeleton
            state = sk.state()
            sk.forward(state)
            _SITES[key] = np.asarray(state.site_pos[sk.site_index(site)], dtype=np.float64)
        except (file_refs.NotAFile, OSError, ValueError, KeyError, IndexError, native.native.MuscleRigError) as exc:
            _SITES[key] = None  # the template moved or is not one: the bone's tail stands in, said once
            print(f"MuscleRig: {exc}; the skin places site '{site}' at its bone's tail instead")
    return _SITES[key]


def landmarks(arm, mm: float) -> tuple[dict, list]:
    """The skin's landmarks: name -> (bone index, local point in that bone's frame, mm), and the
    spine joints used (bottom to top). Raises RigError naming the joints that have no bone."""
    jb = joint_bones(arm)
    bones = arm.data.bones
    index = {b.name: i for i, b in enumerate(bones)}
    need = ["pelvic", "r_shoulder", "r_elbow", "r_wrist", "l_shoulder", "l_elbow", "l_wrist", "r_hip", "r_knee",
            "r_ankle", "l_hip", "l_knee", "l_ankle"]
    missing = [j for j in need if j not in jb]
    head = "vc8" if "vc8" in jb else ("vc7" if "vc7" in jb else None)
    if head is None:
        missing.append("vc8 (the head)")
    if missing:
        raise RigError(f"armature '{arm.name}': a skin needs a bone for each of these BODY joints: "
                       f"{', '.join(missing)}; map them in the Rig Mapping panel")
    spine = [j for j in body.SPINE_JOINTS if j in jb and body.SPINE_JOINTS.index(j) <= body.SPINE_JOINTS.index(head)]
    out = {}

    def head_of(joint):
        return index[jb[joint]], (0.0, 0.0, 0.0)

    def tail_of(bone_name):
        b = bones[bone_name]
        return index[bone_name], (0.0, b.length * mm, 0.0)

    for j in spine:
        out[j] = head_of(j)
    for s in "rl":
        for k in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle"):
            out[f"{s}_{k}"] = head_of(f"{s}_{k}")
        out[f"{s}_hand_tip"] = tail_of(jb[f"{s}_wrist"])
        out[f"{s}_toe_tip"] = tail_of(jb[f"{s}_toe"] if f"{s}_toe" in jb else jb[f"{s}_ankle"])
    out["head_top"] = tail_of(jb[head])
    if arm.data.musclerig.is_body_skeleton:
        # A BODY armature's tips are its template's sites: the head's top, the middle fingertips.
        sites = {"head_top": ("head_top", jb[head])}
        for s in "rl":
            sites[f"{s}_hand_tip"] = (f"{s}_middle_tip", jb[f"{s}_wrist"])
        for name, (site_name, bone) in sites.items():
            site = _body_site_mm(arm, site_name)
            if site is not None:  # in its bone's rest frame
                b = bones[bone]
                M = np.array(b.matrix_local)
                local = M[:3, :3].T @ (site / mm - M[:3, 3]) * mm
                out[name] = (index[b.name], tuple(local))
    return out, spine


def rest_frames(arm, mm: float):
    """(origins [bones, 3], rotations [bones, 3, 3]): the armature's bones at rest in the world, mm."""
    n = len(arm.data.bones)
    buf = np.empty(16 * n, dtype=np.float32)
    arm.data.bones.foreach_get("matrix_local", buf)
    pose = native.native.RigPose()
    pose.add_armature(arm.name, np.array([v for row in arm.matrix_world for v in row]), buf, mm)
    return pose.frames()


def rest_positions(arm, mm: float) -> dict:
    """Every landmark's rest position (world mm)."""
    points, _ = landmarks(arm, mm)
    O, R = rest_frames(arm, mm)
    return {k: O[f] + R[f] @ np.asarray(p, dtype=np.float64) for k, (f, p) in points.items()}


def skin_rig(arm, mm: float, first_frame: int = 0) -> dict:
    """The native skin rig dict on this armature's bones (frames from `first_frame` in the RigPose)."""
    points, spine = landmarks(arm, mm)

    def point(name):
        f, p = points[name]
        return (first_frame + f, tuple(p))

    return body.skin_rig(point, spine)
