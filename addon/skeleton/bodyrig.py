"""Geometry of a BODY skeleton as Blender bones. No bpy: plain pytest covers it.

A joint's DOFs turn about the axes of its basis frame B (z, x, y for DOF power 0, 1, 2), composed
in the joint's order: R = A1(q1) A2(q2) A3(q3). A bone's rest frame is B C, with C one of the 24
axis-aligned rotations chosen so that the bone's y axis points along the limb. In bone space the
DOF axes are then signed coordinate axes, so each DOF is one Euler channel times +-1, and Blender's
Euler order reproduces the DOF sequence exactly.

Units: the native skeleton works in millimetres in the BODY frame; bones are in metres in the
armature's space, which is the BODY frame (the armature object turns it to face -Y).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

MM = 0.001  # Blender units per millimetre at the default unit scale (1 unit = 1 m)
AXES = "XYZ"
POWER_AXIS = (2, 0, 1)  # DOF power -> basis axis index


def _signed_permutations() -> list[np.ndarray]:
    mats = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            m = np.zeros((3, 3))
            for col, (row, s) in enumerate(zip(perm, signs)):
                m[row, col] = s
            if np.linalg.det(m) > 0:
                mats.append(m)
    return mats


ROTATIONS_24 = _signed_permutations()


@dataclass
class DofChannel:
    name: str
    channel: int          # 0, 1, 2: bone-local X, Y, Z
    sign: float           # bone value = sign * DOF value (times units per mm for slides)
    translation: bool
    minimum: float        # limits in bone-channel units
    maximum: float


@dataclass
class BoneSpec:
    joint: str
    parent: str | None
    head: np.ndarray        # (3,) metres, armature space
    matrix: np.ndarray      # (3, 3) bone rest frame, columns = bone x, y, z in armature space
    length: float           # metres
    rotation_mode: str      # Blender Euler order
    dofs: list[DofChannel] = field(default_factory=list)

    @property
    def tail(self) -> np.ndarray:
        return self.head + self.matrix[:, 1] * self.length


def choose_bone_frame(basis: np.ndarray, direction: np.ndarray | None) -> np.ndarray:
    """The axis-aligned rotation C whose bone frame basis @ C points y closest to `direction`."""
    if direction is None or np.linalg.norm(direction) < 1e-9:
        return np.eye(3)
    d = direction / np.linalg.norm(direction)
    return max(ROTATIONS_24, key=lambda c: float((basis @ c)[:, 1] @ d))


def euler_order(channels: list[int]) -> str:
    """Blender's order "ABC" means R = R_C R_B R_A; DOFs compose as R = R_1 R_2 R_3, so the order
    lists the DOF channels last-first, with unused axes first (they stay at zero)."""
    used = list(reversed(channels))
    unused = [a for a in range(3) if a not in used]
    return "".join(AXES[a] for a in unused + used)


def bone_specs(sk, state, skip=("virtual_floor",), unit: float = MM) -> list[BoneSpec]:
    """One BoneSpec per joint of a native Skeleton at the state's pose (normally the zero pose),
    lengths in Blender units of `unit` per mm (see units.py)."""
    names = list(sk.joint_names)
    parents = sk.joint_parent
    adr, num = sk.joint_dof_adr, sk.joint_dof_num
    powers, slides, limits = sk.dof_power, sk.dof_translation, sk.dof_limits
    origins = np.asarray(state.joint_origin)
    bases = np.asarray(state.joint_basis)
    children: dict[int, list[int]] = {}
    for j, p in enumerate(parents):
        children.setdefault(int(p), []).append(j)
    site_by_joint: dict[int, list[int]] = {}
    for s, j in enumerate(sk.site_joint):
        site_by_joint.setdefault(int(j), []).append(s)
    sites = np.asarray(state.site_pos)

    specs = []
    for j, name in enumerate(names):
        if name in skip:
            continue
        o = origins[j]
        # Point the bone at its first child that is away from it, else at its farthest site.
        targets = [origins[c] for c in children.get(j, []) if names[c] not in skip]
        targets += [sites[s] for s in site_by_joint.get(j, [])]
        far = [t - o for t in targets if np.linalg.norm(t - o) > 5.0]
        direction = far[0] if far else None
        if name.endswith(("wrist", "toe")) and far:
            direction = max(far, key=np.linalg.norm)
        if name == "skeleton_root":
            direction = np.array([0.0, 0.0, 1.0])
        c = choose_bone_frame(bases[j], direction)
        frame = bases[j] @ c
        length = max(float(np.linalg.norm(direction)) if direction is not None else 0.0, 40.0) * unit
        dofs = []
        for d in range(adr[j], adr[j] + num[j]):
            axis = np.zeros(3)
            axis[POWER_AXIS[powers[d]]] = 1.0
            local = c.T @ axis  # the DOF axis in bone space: a signed unit axis
            channel = int(np.argmax(np.abs(local)))
            sign = float(np.sign(local[channel]))
            lo, hi = float(limits[d, 0]), float(limits[d, 2])
            scale = unit if slides[d] else 1.0
            a, b = sorted((sign * lo * scale, sign * hi * scale))
            dofs.append(DofChannel(sk.dof_names[d], channel, sign, bool(slides[d]), a, b))
        rot_channels = [ch.channel for ch in dofs if not ch.translation]
        p = int(parents[j])
        specs.append(BoneSpec(name, names[p] if p >= 0 else None, o * unit, frame, length,
                              euler_order(rot_channels), dofs))
    return specs
