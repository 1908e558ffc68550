"""The body as the skin sees it (thesis 5.2.3): which skin group each BODY joint's bone belongs to,
the groups a muscle spans, the landmarks a skin is built on, and a default set of volume
primitives that covers a BODY skeleton (or a mapped rig) so that a skin appears at once.

No Blender here: the add-on and the `musclerig skin` command both use it. Positions are mm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# The skin group of each BODY joint's bone (the segment from the joint to its child).
JOINT_GROUP = {
    "skeleton_root": "hip", "pelvic": "hip", "r_cp_pelvic": "hip", "l_cp_pelvic": "hip",
    "vl1": "lower_torso", "vl2": "lower_torso", "vl3": "lower_torso",
    "vt4": "upper_torso", "vt5": "upper_torso", "vt6": "upper_torso", "vc7": "upper_torso", "vc8": "upper_torso",
}
for _s, _side in (("r", "right"), ("l", "left")):
    JOINT_GROUP.update({
        f"{_s}_hip": f"{_side}_upper_leg", f"{_s}_knee": f"{_side}_lower_leg",
        f"{_s}_ankle": f"{_side}_ankle", f"{_s}_subtalar": f"{_side}_ankle", f"{_s}_mid_foot": f"{_side}_ankle",
        f"{_s}_toe": f"{_side}_ankle",
        f"{_s}_clav": f"{_side}_shoulder", f"{_s}_scap": f"{_side}_shoulder",
        f"{_s}_shoulder": f"{_side}_upper_arm", f"{_s}_elbow": f"{_side}_lower_arm", f"{_s}_wrist": f"{_side}_lower_arm",
    })

# BODY's tree among the joints above (child -> parent), for the groups a muscle spans.
JOINT_PARENT = {
    "pelvic": "skeleton_root", "vl1": "skeleton_root", "vl2": "vl1", "vl3": "vl2", "vt4": "vl3", "vt5": "vt4",
    "vt6": "vt5", "vc7": "vt6", "vc8": "vc7",
}
for _s in "rl":
    JOINT_PARENT.update({
        f"{_s}_cp_pelvic": "pelvic", f"{_s}_hip": f"{_s}_cp_pelvic", f"{_s}_knee": f"{_s}_hip",
        f"{_s}_ankle": f"{_s}_knee", f"{_s}_subtalar": f"{_s}_ankle", f"{_s}_mid_foot": f"{_s}_subtalar",
        f"{_s}_toe": f"{_s}_mid_foot", f"{_s}_clav": "vt5", f"{_s}_scap": f"{_s}_clav",
        f"{_s}_shoulder": f"{_s}_scap", f"{_s}_elbow": f"{_s}_shoulder", f"{_s}_wrist": f"{_s}_elbow",
    })


def joint_group(joint: str) -> str | None:
    """The skin group of a joint's bone; hand and finger joints belong to the forearm's group."""
    if joint in JOINT_GROUP:
        return JOINT_GROUP[joint]
    if joint[:2] in ("r_", "l_") and any(k in joint for k in ("pinky", "ring", "middle", "index", "thumb")):
        return ("right" if joint[0] == "r" else "left") + "_lower_arm"
    return None


def _ancestors(joint: str) -> list[str]:
    out = [joint]
    while out[-1] in JOINT_PARENT:
        out.append(JOINT_PARENT[out[-1]])
    return out


def spanned_groups(joints) -> list[str]:
    """The groups of every bone on the tree paths between the given joints' bones, their meeting
    bone included (a biceps from the scapula to the forearm spans the shoulder, the upper arm and
    the forearm), in group order. Joints outside BODY's tree are left out."""
    paths = [_ancestors(j) for j in joints if j and joint_group(j)]
    if not paths:
        return []
    meet = next((j for j in paths[0] if all(j in p for p in paths[1:])), None)
    on_path = set()
    for p in paths:
        for j in p:
            on_path.add(j)
            if j == meet:
                break
    groups = {joint_group(j) for j in on_path} - {None}
    return [g for g in GROUP_ORDER if g in groups]


GROUP_ORDER = ("root", "upper_torso", "lower_torso", "hip", "left_shoulder", "right_shoulder", "left_upper_arm",
               "left_lower_arm", "right_upper_arm", "right_lower_arm", "left_upper_leg", "left_lower_leg",
               "right_upper_leg", "right_lower_leg", "left_ankle", "right_ankle")

# The landmarks a skin is built on: spine joints bottom to top (those the rig has), the head's top,
# and per side shoulder, elbow, wrist and the hand's tip, hip, knee, ankle and the toes' tip.
SPINE_JOINTS = ("pelvic", "vl1", "vl2", "vl3", "vt4", "vt5", "vt6", "vc7", "vc8")
LIMB_LANDMARKS = {"arm": ("shoulder", "elbow", "wrist", "hand_tip"), "leg": ("hip", "knee", "ankle", "toe_tip")}


def skin_rig(point, spine: list[str]) -> dict:
    """The native skin rig dict (musclerig_native.build_skin_layout): `point(name)` gives (frame,
    (x, y, z)) for a spine joint, "head_top", or a sided landmark such as "r_shoulder", "l_hand_tip"."""
    G = spine_groups(spine)
    rig = {
        "spine": [point(j) for j in spine], "spine_groups": G, "head_top": point("head_top"),
        "crotch_groups": ["hip"], "head_groups": ["upper_torso"],
        "arms": [], "legs": [],
    }
    for s, side in (("r", "right"), ("l", "left")):
        rig["arms"].append({**{k: point(f"{s}_{k}") for k in LIMB_LANDMARKS["arm"]},
                            "upper": [f"{side}_upper_arm"], "lower": [f"{side}_lower_arm"],
                            "shoulder_groups": [f"{side}_shoulder"]})
        rig["legs"].append({**{k: point(f"{s}_{k}") for k in LIMB_LANDMARKS["leg"]},
                            "upper": [f"{side}_upper_leg"], "lower": [f"{side}_lower_leg"],
                            "foot": [f"{side}_ankle"]})
    return rig


def spine_groups(spine: list[str]) -> list[list[str]]:
    """Per spine segment: the groups of the joints it joins (lumbar: lower torso; above: upper). A
    segment from a lumbar to a thoracic joint takes both: on a rig with few vertebrae one segment
    spans the waist, where the abdomen's and the chest's volumes meet."""
    out = []
    for a, b in zip(spine, spine[1:]):
        ends = [g for g in (joint_group(a), joint_group(b)) if g in ("lower_torso", "upper_torso")]
        out.append(list(dict.fromkeys(ends)) or ["upper_torso"])
    return out


# ---- the default body ----------------------------------------------------------------------------------

@dataclass
class PrimitiveSpec:
    """A default primitive, sized for the newton template (1749.79 mm tall) and scaled to the body.
    A link spans two landmarks (its z along them, x to the body's right); a blob sits at a landmark,
    offset along the body's right, front and up axes."""
    name: str
    groups: tuple
    joint: str            # the landmark whose bone it rides on
    to: str = ""          # link: the landmark it reaches
    radii: tuple = ()     # link: (x, y) semi-axes; z is half the link plus `pad`
    pad: float = 0.0
    offset: tuple = ()    # blob: (right, front, up) from the landmark
    axes: tuple = ()      # blob: (right, front, up) semi-axes
    kind: str = "metaball"


NEWTON_HEIGHT = 1749.79

DEFAULT_PRIMITIVES = [
    # BODY's spine runs along the back of the trunk: the trunk's volumes sit in front of it.
    PrimitiveSpec("pelvis", ("hip",), "pelvic", offset=(0, 5, -85), axes=(160, 105, 150)),
    PrimitiveSpec("abdomen", ("lower_torso",), "vl2", offset=(0, 40, 30), axes=(140, 100, 140)),
    PrimitiveSpec("chest", ("upper_torso",), "vt4", offset=(0, 85, 80), axes=(160, 110, 170)),
    PrimitiveSpec("back", ("upper_torso",), "vt4", offset=(0, 0, 20), axes=(125, 75, 150)),
    PrimitiveSpec("lower_back", ("lower_torso",), "vl2", offset=(0, -5, 40), axes=(115, 70, 120)),
    PrimitiveSpec("neck", ("upper_torso",), "vc7", offset=(0, 20, 25), axes=(50, 50, 70)),
    PrimitiveSpec("head", ("upper_torso",), "vc8", offset=(0, 35, 100), axes=(80, 95, 105)),
]
for _s, _side, _x in (("r", "right", 1), ("l", "left", -1)):
    DEFAULT_PRIMITIVES += [
        PrimitiveSpec(f"{_s}_deltoid", (f"{_side}_shoulder",), f"{_s}_shoulder", offset=(5 * _x, 0, -10),
                      axes=(55, 60, 65)),
        PrimitiveSpec(f"{_s}_upper_arm", (f"{_side}_upper_arm",), f"{_s}_shoulder", to=f"{_s}_elbow",
                      radii=(45, 48), pad=10),
        PrimitiveSpec(f"{_s}_forearm", (f"{_side}_lower_arm",), f"{_s}_elbow", to=f"{_s}_wrist", radii=(38, 40), pad=5),
        PrimitiveSpec(f"{_s}_hand", (f"{_side}_lower_arm",), f"{_s}_wrist", to=f"{_s}_hand_tip", radii=(22, 45)),
        PrimitiveSpec(f"{_s}_hip", ("hip",), f"{_s}_hip", offset=(12 * _x, 0, -45), axes=(68, 80, 90)),
        PrimitiveSpec(f"{_s}_thigh", (f"{_side}_upper_leg",), f"{_s}_hip", to=f"{_s}_knee", radii=(75, 78), pad=20),
        PrimitiveSpec(f"{_s}_shank", (f"{_side}_lower_leg",), f"{_s}_knee", to=f"{_s}_ankle", radii=(52, 55), pad=10),
        PrimitiveSpec(f"{_s}_foot", (f"{_side}_ankle",), f"{_s}_ankle", to=f"{_s}_toe_tip", radii=(46, 32), pad=25),
        PrimitiveSpec(f"{_s}_heel", (f"{_side}_ankle",), f"{_s}_ankle", offset=(0, -45, -45), axes=(35, 45, 35)),
    ]


def body_axes(at) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(right, front, up) unit vectors of the body at rest from its landmarks (`at(name)` -> mm)."""
    up = np.asarray(at("vc8"), float) - np.asarray(at("pelvic"), float)
    up /= np.linalg.norm(up)
    right = np.asarray(at("r_hip"), float) - np.asarray(at("l_hip"), float)
    right -= right.dot(up) * up
    right /= np.linalg.norm(right)
    return right, np.cross(up, right), up


def _quat_from_matrix(R: np.ndarray) -> tuple:
    w = math.sqrt(max(0.0, 1 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + R[0, 0] - R[1, 1] - R[2, 2])) / 2, R[2, 1] - R[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1 - R[0, 0] + R[1, 1] - R[2, 2])) / 2, R[0, 2] - R[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1 - R[0, 0] - R[1, 1] + R[2, 2])) / 2, R[1, 0] - R[0, 1])
    q = np.array([w, x, y, z])
    return tuple(q / np.linalg.norm(q))


# Where each spine joint lies along BODY's spine, from the pelvis (0) to the head joint (1), by
# length along the joints' polyline (measured on newton.tpl at rest). A rig's vertebrae sit
# elsewhere (a mapped rig has fewer, at other heights): the torso's volumes go where BODY has them.
BODY_SPINE_FRACTION = {"pelvic": 0.0, "vl1": 0.0, "vl2": 0.1706, "vl3": 0.2866, "vt4": 0.4524, "vt5": 0.6207,
                       "vt6": 0.8214, "vc7": 0.9252, "vc8": 1.0}


def spine_site(joint: str, at, have) -> tuple[np.ndarray, str]:
    """The place of a BODY spine joint on a rig's spine (by BODY_SPINE_FRACTION along the rig's
    spine joints' polyline) and the rig's spine joint it rides on (its own if the rig has it, else
    the one below it, else above)."""
    spine = [j for j in SPINE_JOINTS if have is None or j in have]
    P = [np.asarray(at(j), float) for j in spine]
    seg = [float(np.linalg.norm(b - a)) for a, b in zip(P, P[1:])]
    total = sum(seg)
    target = BODY_SPINE_FRACTION[joint] * total
    point = P[-1]
    run = 0.0
    for k, length in enumerate(seg):
        if target <= run + length or k == len(seg) - 1:
            point = P[k] + (min(max(target - run, 0.0), length) / length if length > 0 else 0.0) * (P[k + 1] - P[k])
            break
        run += length
    if joint in spine:
        return point, joint
    order = SPINE_JOINTS.index(joint)
    below = [j for j in spine if SPINE_JOINTS.index(j) < order]
    return point, (below[-1] if below else spine[0])


def default_primitives(at, height: float | None = None, have=None) -> list[dict]:
    """The default body's primitives placed on a body at rest: `at(name)` gives a landmark's rest
    position (mm); `have` the landmarks the rig has (None: all). The torso's volumes sit where
    BODY has them along the spine, whichever vertebrae the rig has (spine_site). Each: name, groups,
    joint (the landmark it rides on), centre (world mm), rotation (world quaternion w, x, y, z: its
    axes' directions) and axes (semi-axes, mm)."""
    plain = at

    def at(name):  # noqa: F811 - spine joints where BODY has them, on this rig's spine
        if name in SPINE_JOINTS:
            return spine_site(name, plain, have)[0]
        return plain(name)
    right, front, up = body_axes(at)
    if height is None:
        feet = min(np.asarray(at(f"{s}_toe_tip"), float).dot(up) for s in "rl")
        height = np.asarray(at("head_top"), float).dot(up) - feet
    k = height / NEWTON_HEIGHT
    out = []
    for p in DEFAULT_PRIMITIVES:
        A = np.asarray(at(p.joint), float)
        if p.to:
            B = np.asarray(at(p.to), float)
            z = B - A
            length = np.linalg.norm(z)
            z /= length
            x = right - right.dot(z) * z
            if np.linalg.norm(x) < 1e-6:
                x = front - front.dot(z) * z
            x /= np.linalg.norm(x)
            R = np.column_stack([x, np.cross(z, x), z])
            centre = (A + B) / 2
            axes = (p.radii[0] * k, p.radii[1] * k, length / 2 + p.pad * k)
        else:
            R = np.column_stack([right, front, up])
            centre = A + k * (p.offset[0] * right + p.offset[1] * front + p.offset[2] * up)
            axes = tuple(a * k for a in p.axes)
        joint = spine_site(p.joint, plain, have)[1] if p.joint in SPINE_JOINTS else p.joint
        out.append({"name": p.name, "groups": list(p.groups), "joint": joint, "kind": p.kind,
                    "centre": tuple(centre), "rotation": _quat_from_matrix(R), "axes": tuple(axes)})
    return out
