"""Loading BODY skeletons and describing their poses as plain data."""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import musclerig_native as native

NORMALIZATION_FIELDS = ("total_height", "frontal_ratio", "high_lateral_scale", "low_lateral_scale", "spine_ratio")


@dataclass
class LoadedSkeleton:
    """A compiled skeleton with the files it came from."""

    template: native.Template
    limits: native.JointLimits
    skeleton: native.Skeleton
    template_path: str
    limits_path: str
    normalization: dict = field(default_factory=dict)


def resolve_joint_file(template_path: str, template: native.Template, jts_path: str | None) -> str:
    """The .jts to use: the one given, else the template's `jointfile` beside the template."""
    if jts_path:
        return jts_path
    candidate = os.path.join(os.path.dirname(os.path.abspath(template_path)), template.joint_file)
    if not os.path.exists(candidate):
        raise native.ValidationError(
            f"{template_path}: its joint file '{template.joint_file}' was not found at {candidate}; "
            "pass the .jts explicitly"
        )
    return candidate


def load_skeleton(template_path: str, jts_path: str | None = None, **normalization) -> LoadedSkeleton:
    """Reads a .tpl (and its .jts) and builds a BODY instance.

    ``normalization`` takes the five parameters by name (see NORMALIZATION_FIELDS); missing ones
    keep the template's values.
    """
    unknown = set(normalization) - set(NORMALIZATION_FIELDS)
    if unknown:
        raise native.ValidationError(f"unknown normalization parameter(s): {', '.join(sorted(unknown))}")
    template = native.read_template(template_path)
    limits_path = resolve_joint_file(template_path, template, jts_path)
    limits = native.read_joint_limits(limits_path)
    norm = native.Normalization()
    for key, value in normalization.items():
        if value is not None:
            setattr(norm, key, float(value))
    sk = native.build_skeleton(template, limits, norm)
    return LoadedSkeleton(template, limits, sk, template_path, limits_path,
                          {k: getattr(sk.normalization, k) for k in NORMALIZATION_FIELDS})


def pose_state(sk: native.Skeleton, pose: dict[str, float], clamp: bool = True):
    """A state with the given DOF values (radians, or mm for slides); returns (state, clamped names)."""
    state = sk.state()
    for name, value in pose.items():
        sk.set_dof(state, name, float(value))
    clamped = sk.clamp(state) if clamp else []
    sk.forward(state)
    return state, clamped


def describe(sk: native.Skeleton, state) -> dict:
    """The pose as JSON-ready data: joints, DOFs and sites with BODY-frame positions in mm."""
    parents = sk.joint_parent
    adr, num = sk.joint_dof_adr, sk.joint_dof_num
    origins = state.joint_origin
    limits = sk.dof_limits
    joints = []
    for j, name in enumerate(sk.joint_names):
        joints.append({
            "name": name,
            "parent": sk.joint_names[parents[j]] if parents[j] >= 0 else None,
            "position": [round(float(v), 6) for v in origins[j]],
            "dofs": list(sk.dof_names[adr[j]:adr[j] + num[j]]),
            "counted": bool(sk.joint_counted[j]),
        })
    dofs = []
    for d, name in enumerate(sk.dof_names):
        dofs.append({
            "name": name,
            "joint": sk.joint_names[sk.dof_joint[d]],
            "min": float(limits[d, 0]),
            "default": float(limits[d, 1]),
            "max": float(limits[d, 2]),
            "value": float(state.q[d]),
        })
    sites = [{"name": n, "position": [round(float(v), 6) for v in state.site_pos[s]]}
             for s, n in enumerate(sk.site_names)]
    return {
        "template": sk.template_name,
        "normalization": {k: getattr(sk.normalization, k) for k in NORMALIZATION_FIELDS},
        "joints": joints,
        "dofs": dofs,
        "sites": sites,
        "counts": {"joints": sk.counted_joints, "dofs": sk.counted_dofs,
                   "all_joints": sk.njoint, "all_dofs": sk.ndof},
    }
