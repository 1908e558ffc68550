"""Building muscles from .mms files and meshes; the simulate/resample jobs of the CLI."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

import musclerig_native as native

from .file_refs import OutsideModelFolder, referenced

INTEGRATORS = {"rk4": native.Integrator.RK4, "implicit": native.Integrator.IMPLICIT}
VOLUME_MODES = {"approx": native.VolumeMode.APPROX, "exact": native.VolumeMode.EXACT}


@dataclass
class LoadedMuscle:
    params: native.MuscleParams
    vertices: np.ndarray   # float32 [n, 3], the input (high-resolution) mesh
    faces: np.ndarray      # int32 [m, 3], outward
    origin: np.ndarray     # float32 [3], the line's ends used for resampling
    insertion: np.ndarray
    grid: native.MuscleGrid
    mesh_path: str


def parse_point(text: str) -> np.ndarray:
    """'x,y,z' -> float32 [3]; raises ValueError naming the text."""
    parts = text.split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"'{text}' is not x,y,z") from None
    if len(values) != 3 or not all(np.isfinite(values)):
        raise ValueError(f"'{text}' is not three finite numbers x,y,z")
    return np.array(values, dtype=np.float32)


def load_mesh(path: str):
    vertices, faces = native.read_mesh(path)
    faces = native.validate_closed_mesh(vertices, faces, path)
    return vertices, faces


def line_ends(vertices, faces, origin=None, insertion=None):
    """The action line for resampling: as given, else the mesh's principal axis end to end."""
    if origin is None or insertion is None:
        o, i = native.principal_axis(vertices, faces)
        origin = o.reshape(3) if origin is None else origin
        insertion = i.reshape(3) if insertion is None else insertion
    return np.asarray(origin, dtype=np.float32).reshape(3), np.asarray(insertion, dtype=np.float32).reshape(3)


def with_settings(params, settings: dict, source: str):
    """The parameters with `settings` ({table name: text value}) applied through the .mms reader, so
    each value is parsed and checked as a line of the file would be (names from the parameter table)."""
    if not settings:
        return params
    table = {row["name"]: row for row in native.muscle_parameters()}
    lines = params.to_text().splitlines()
    for name, value in settings.items():
        row = table.get(name)
        if row is None:
            raise native.ValidationError(f"--set {name}: not a muscle parameter; known: {', '.join(sorted(table))}")
        key = row["mms_key"]
        lines = [ln for ln in lines if not ln.startswith(key + " =")] + [f"{key} = {value}"]
    return native.parse_mms("\n".join(lines) + "\n", f"{source} (with --set)")


def load_mms_muscle(mms_path: str, origin=None, insertion=None, settings=None, **overrides) -> LoadedMuscle:
    """Reads a .mms, its mesh (relative to the .mms) and resamples it onto the line; `settings`
    ({parameter name: text}) override the file's values."""
    params = with_settings(native.read_mms(mms_path), settings or {}, mms_path)
    for key, value in overrides.items():
        if value is not None:
            setattr(params, key, value)
    params.validate(mms_path)
    mesh_path = native.mms_mesh_path(mms_path, params)
    try:  # the mesh the .mms names: beside it, or in a folder the user allowed (musclerig.file_refs)
        mesh_path = referenced(os.path.dirname(os.path.abspath(mms_path)), os.path.abspath(mesh_path),
                               "mesh (.IV FILE NAME)", mms_path)
    except OutsideModelFolder as exc:
        raise native.ValidationError(str(exc)) from None
    vertices, faces = load_mesh(mesh_path)
    origin, insertion = line_ends(vertices, faces, origin, insertion)
    grid = native.resample(vertices, faces, params.slices, params.points, origin, insertion, 0.0, mesh_path)
    return LoadedMuscle(params, vertices, faces, origin, insertion, grid, mesh_path)


def simulate(loaded: LoadedMuscle, strain: float = -0.3, frames: int = 48, fps: float = 24.0,
             out_dir: str | None = None) -> dict:
    """The thesis's muscle simulator run: the line moves to (1 + strain) of its rest length."""
    if frames < 1 or frames > 100000:
        raise native.ValidationError(f"frames = {frames}: must be between 1 and 100000")
    if not (0.1 <= fps <= 10000):
        raise native.ValidationError(f"fps = {fps}: must be between 0.1 and 10000")
    muscle = native.Muscle(loaded.grid, loaded.params, os.path.basename(loaded.mesh_path))
    sim = native.LengthDrivenSimulator(muscle, loaded.origin, loaded.insertion)
    sim.set_target_strain(strain)
    binding = native.bind_surface(loaded.grid, loaded.vertices) if out_dir else None
    if out_dir:
        os.makedirs(out_dir, exist_ok=True)
        deformed = np.empty_like(loaded.vertices)
    records = []
    for frame in range(1, frames + 1):
        f = sim.advance(1.0 / fps)
        records.append({"frame": frame, "length_ratio": f.length_ratio, "volume_ratio": f.volume_ratio,
                        "mid_area_ratio": f.mid_area_ratio, "max_radius_ratio": f.max_radius_ratio,
                        "kinetic_energy": f.kinetic_energy})
        if out_dir:
            binding.deform_into(muscle, deformed)
            native.write_obj(os.path.join(out_dir, f"frame_{frame:04d}.obj"), deformed, loaded.faces)
    target = 1.0 + strain
    return {
        "particles": muscle.node_count,
        "stable": muscle.instability_count == 0,
        "instabilities": muscle.instability_count,
        "reached_target": abs(records[-1]["length_ratio"] - target) < 1e-9,
        "frames": records,
    }


def parse_attachment(text: str, skeleton) -> tuple[int, np.ndarray]:
    """'JOINT:x,y,z' -> (joint index, float32 [3]); raises ValueError naming the joint."""
    joint, sep, xyz = text.partition(":")
    if not sep:
        raise ValueError(f"'{text}' is not JOINT:x,y,z")
    index = skeleton.joint_index(joint)
    if index < 0:
        raise ValueError(f"'{joint}' is not a joint of this skeleton")
    return index, parse_point(xyz)


def describe_line(line, sk, state, dofs: list[str]) -> dict:
    """Length, segment lengths, belly and moment arms (mm per radian) of a line at a pose."""
    pose = native.evaluate_line_on_skeleton(line, state)
    arms = {}
    for name in dofs:
        d = sk.dof_index(name)
        if d < 0:
            raise native.ValidationError(f"unknown DOF '{name}'")
        arms[name] = native.moment_arm(line, sk, state, d)
    start, end = pose.belly(line)
    return {"name": line.name, "length": pose.length, "segment_lengths": list(pose.segment_lengths),
            "belly": [start.reshape(3).tolist(), end.reshape(3).tolist()],
            "points": pose.points.tolist(), "moment_arms": arms}
