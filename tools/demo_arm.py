"""The arm shot of the demo: the anatomical arm sample (samples/arm/arm.M) in background Blender,
its elbow flexing and extending, its muscles baked, rendered with Cycles on the CPU, and measured.

`arm_shot(out_dir)` resets Blender to an empty scene, registers the add-on for the duration and
writes into out_dir: `arm.blend` (with its bakes in `musclerig_cache/`), the rendered frames
`arm_NN.png`, `arm_muscles.png` (each muscle head's length along its action line, enclosed volume
and mid cross-section against the frame, measured on the baked meshes) and `arm.json` (the same
figures). It returns the paths and the per-frame figures.

The measures (`belly_length`, `enclosed_volume`, `section_area`) take plain arrays, mm.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)
from tools.render_kit import use_nodes  # noqa: E402  (the checkout on sys.path first)

SAMPLE = os.path.join(ROOT, "samples", "arm", "arm.M")

# The shot: the elbow extended, flexed to FLEXION at the middle frame, extended again.
FRAMES = 25
FLEXION = math.radians(130.0)
RENDER_FRAMES = (1, 5, 9, 13, 17, 21, 25)

COLOURS = {  # base colours (linear RGB) per muscle; heads get lighter or darker shades of it
    "r_biceps_brachii": (0.42, 0.025, 0.022),
    "r_triceps_brachii": (0.55, 0.16, 0.018),
    "r_brachialis": (0.24, 0.03, 0.20),
}
BONE_COLOUR = (0.58, 0.50, 0.37)
TENDON_COLOUR = (0.70, 0.68, 0.62)

# The camera (BODY frame, metres): what it looks at, where it stands from there, which way is up
# in the picture (anterior: the arm lies across the frame, shoulder left, the forearm rising as
# the elbow flexes), its lens (mm).
CAMERA_TARGET = (0.20, 0.07, 1.165)
CAMERA_OFFSET = (1.15, 0.25, 0.10)
CAMERA_UP = (0.0, 1.0, 0.0)
CAMERA_LENS = 50


# ---- measures on meshes (no Blender) ------------------------------------------------------------

def polyline_arclength(points, queries):
    """Each query point's arclength (mm) at its closest point on the polyline (points [k, 3])."""
    P = np.asarray(points, dtype=np.float64)
    Q = np.asarray(queries, dtype=np.float64)
    best_d = np.full(len(Q), np.inf)
    best_s = np.zeros(len(Q))
    start = 0.0
    for a, b in zip(P, P[1:]):
        d = b - a
        seg = float(np.linalg.norm(d))
        t = np.clip((Q - a) @ d / max(seg * seg, 1e-18), 0.0, 1.0)
        dist = np.linalg.norm(Q - (a + np.outer(t, d)), axis=1)
        closer = dist < best_d
        best_d[closer] = dist[closer]
        best_s[closer] = start + t[closer] * seg
        start += seg
    return best_s


def polyline_at(points, s):
    """The point and unit tangent at arclength s along the polyline."""
    P = np.asarray(points, dtype=np.float64)
    for k in range(len(P) - 1):
        a, b = P[k], P[k + 1]
        seg = float(np.linalg.norm(b - a))
        if s <= seg or k == len(P) - 2:
            return a + (b - a) * min(max(s, 0.0) / seg, 1.0), (b - a) / seg
        s -= seg


def belly_length(vertices, line_points) -> tuple[float, float]:
    """The belly's extent along its action line (mm) and the arclength of its middle: the
    vertices' closest points on the line, first to last."""
    s = polyline_arclength(line_points, vertices)
    return float(s.max() - s.min()), float(0.5 * (s.max() + s.min()))


def enclosed_volume(vertices, triangles) -> float:
    """The volume (mm^3) a closed, outward-facing triangle mesh encloses."""
    V = np.asarray(vertices, dtype=np.float64)
    a, b, c = V[triangles[:, 0]], V[triangles[:, 1]], V[triangles[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def section_area(vertices, triangles, point, normal) -> float:
    """The area (mm^2) of a closed, outward-facing mesh's cross-section by the plane through
    `point` with unit `normal`: each crossing triangle gives a segment of the section's outline,
    oriented by the triangle's facing, and the outlines' areas add up (Green's theorem)."""
    V = np.asarray(vertices, dtype=np.float64) - np.asarray(point, dtype=np.float64)
    n = np.asarray(normal, dtype=np.float64)
    T = np.asarray(triangles)
    h = (V @ n)[T]                                   # [m, 3] signed heights of the corners
    above = h > 0.0
    crossing = above.any(axis=1) & ~above.all(axis=1)
    T, h, above = T[crossing], h[crossing], above[crossing]
    P = V[T]                                         # [k, 3, 3]
    ends = []
    for i in range(3):                               # each edge i -> i+1 that the plane cuts
        j = (i + 1) % 3
        cut = above[:, i] != above[:, j]
        t = np.where(cut, h[:, i] / np.where(cut, h[:, i] - h[:, j], 1.0), 0.0)
        ends.append((cut, P[:, i] + t[:, None] * (P[:, j] - P[:, i])))
    # two of the three edges are cut: p on the first cut edge, q on the other
    first = np.where(ends[0][0][:, None], ends[0][1], ends[1][1])
    second = np.where(ends[2][0][:, None], ends[2][1], ends[1][1])
    facing = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
    flip = np.einsum("ij,ij->i", second - first, np.cross(n, facing)) < 0.0
    p = np.where(flip[:, None], second, first)
    q = np.where(flip[:, None], first, second)
    return float(0.5 * (np.cross(p, q) @ n).sum())


def inside(points, vertices, triangles, chunk: int = 256) -> np.ndarray:
    """Which points lie inside a closed mesh (or a union of closed shells): the generalized winding
    number (the triangles' solid angles seen from the point, over 4 pi) above one half."""
    V = np.asarray(vertices, dtype=np.float64)
    A, B, C = V[triangles[:, 0]], V[triangles[:, 1]], V[triangles[:, 2]]
    out = []
    for P in np.array_split(np.asarray(points, dtype=np.float64), max(1, len(points) // chunk)):
        a, b, c = A[None] - P[:, None], B[None] - P[:, None], C[None] - P[:, None]
        la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
        det = np.einsum("pij,pij->pi", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("pij,pij->pi", a, b) * lc + np.einsum("pij,pij->pi", a, c) * lb
               + np.einsum("pij,pij->pi", b, c) * la)
        out.append(np.arctan2(det, den).sum(axis=1) / (2 * np.pi) > 0.5)
    return np.concatenate(out) if out else np.zeros(0, dtype=bool)


def measure(vertices, triangles, line_points) -> dict:
    """A belly's length along its action line, enclosed volume and cross-section area at the
    middle of its length (perpendicular to the line there), mm / mm^3 / mm^2."""
    length, middle = belly_length(vertices, line_points)
    point, tangent = polyline_at(line_points, middle)
    return {"length": length, "volume": enclosed_volume(vertices, triangles),
            "mid_area": section_area(vertices, triangles, point, tangent)}


# ---- the scene (bpy) ----------------------------------------------------------------------------

def _material(name, colour, roughness=0.5, sheen=0.0, coat=0.0):
    import bpy
    mat = bpy.data.materials.new(name)
    use_nodes(mat)
    mat.diffuse_color = (*colour, 1.0)
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*colour, 1.0)
    bsdf.inputs["Roughness"].default_value = roughness
    if coat:
        bsdf.inputs["Coat Weight"].default_value = coat
        bsdf.inputs["Coat Roughness"].default_value = 0.35
    if sheen:
        bsdf.inputs["Sheen Weight"].default_value = sheen
    return mat


def _shade(obj, mat):
    obj.data.materials.clear()
    obj.data.materials.append(mat)
    for p in obj.data.polygons:
        p.use_smooth = True


def build(frames: int = FRAMES, flexion: float = FLEXION):
    """An empty scene with the arm sample imported (the add-on registered by the caller), the
    elbow keyed extended -> `flexion` (radians) at the middle frame -> extended over frames
    1..frames. Returns (armature, {object name: (muscle, head)}, [bone objects])."""
    import bpy
    from addon.io import model_io
    from addon.skeleton.armature import set_dofs
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, frames
    scene.frame_set(1)
    warnings = model_io.import_model(bpy.context, SAMPLE)
    if warnings:
        raise RuntimeError(f"{SAMPLE}: " + "; ".join(warnings))
    arm = bpy.data.objects["arm"]
    item = arm.data.musclerig.dofs["r_elbow_flexion"]
    pb = arm.pose.bones[item.bone]
    middle = (1 + frames) // 2
    for frame, angle in ((1, 0.0), (middle, flexion), (frames, 0.0)):
        set_dofs(arm, {"r_elbow_flexion": angle})
        pb.keyframe_insert("rotation_euler", index=item.channel, frame=frame)
    set_dofs(arm, {"r_elbow_flexion": 0.0})
    scene.frame_set(1)
    heads = head_objects()
    for name, (muscle, head) in heads.items():
        obj = bpy.data.objects[name]
        k = [n for n, (m, _) in heads.items() if m == muscle].index(name)
        shade = (1.0, 1.45, 0.7)[k % 3]
        colour = tuple(min(1.0, c * shade) for c in COLOURS[muscle])
        _shade(obj, _material(f"{name} muscle", colour, roughness=0.42, sheen=0.3, coat=0.15))
    bone_mat = _material("bone", BONE_COLOUR, roughness=0.55)
    bones = [o for o in scene.objects if o.type == "MESH" and o.parent == arm and o.parent_type == "BONE"]
    for b in bones:
        _shade(b, bone_mat)
    tendon = _material("tendon", TENDON_COLOUR, roughness=0.3)
    for name in heads:
        action_line_cord(bpy.data.objects[name], tendon)
    return arm, heads, bones


def head_objects() -> dict:
    """The imported muscle heads' objects: {object name: (muscle, head)}, in the model's order."""
    import bpy
    from tools.make_arm_sample import head_names
    out = {}
    for muscle, head, _, names in head_names():
        name = next((n for n in names if n in bpy.data.objects and bpy.data.objects[n].musclerig_muscle.enabled), None)
        if name is None:
            raise RuntimeError(f"{SAMPLE}: no muscle object for {muscle} {head} (looked for {', '.join(names)})")
        out[name] = (muscle, head)
    return out


def action_line_cord(obj, material, radius_mm: float = 1.6):
    """The muscle's first action line drawn as a thin cord (a curve through its origin, control
    points and insertion, each point hooked to its empty, so it follows the bones): the tendons
    where it leaves the belly, the line through its control points (Figures 4.4, 4.5)."""
    import bpy
    points = [p.target for p in obj.musclerig_muscle.lines[0].points]
    curve = bpy.data.curves.new(f"{obj.name}.line", "CURVE")
    curve.dimensions = "3D"
    curve.bevel_depth = radius_mm / _mm()
    curve.bevel_resolution = 2
    spline = curve.splines.new("POLY")
    spline.points.add(len(points) - 1)
    for sp, target in zip(spline.points, points):
        sp.co = (*target.matrix_world.translation, 1.0)
    cord = bpy.data.objects.new(f"{obj.name}.line", curve)
    bpy.context.scene.collection.objects.link(cord)
    for i, target in enumerate(points):
        hook = cord.modifiers.new(f"point {i}", "HOOK")
        hook.object = target
        hook.vertex_indices_set([i])
        hook.matrix_inverse = target.matrix_world.inverted()
    curve.materials.append(material)
    return cord


def _mm() -> float:
    import bpy
    from addon import units
    return units.mm_per_unit(bpy.context.scene)


def line_points_mm(obj) -> np.ndarray:
    """The muscle's first action line now: its points' world places, mm."""
    return np.array([np.array(p.target.matrix_world.translation) * _mm() for p in obj.musclerig_muscle.lines[0].points])


def world_vertices_mm(obj) -> np.ndarray:
    """The mesh's vertices as it shows them now, in the world, mm."""
    co = np.empty(3 * len(obj.data.vertices), dtype=np.float32)
    obj.data.vertices.foreach_get("co", co)
    m = np.array(obj.matrix_world)
    return (co.reshape(-1, 3).astype(np.float64) @ m[:3, :3].T + m[:3, 3]) * _mm()


def triangles(obj) -> np.ndarray:
    """The mesh's triangles, int32 [m, 3] vertex indices."""
    obj.data.calc_loop_triangles()
    t = np.empty(3 * len(obj.data.loop_triangles), dtype=np.int32)
    obj.data.loop_triangles.foreach_get("vertices", t)
    return t.reshape(-1, 3)


def frame_figures(scene, arm, names, frames) -> list[dict]:
    """Per frame: the elbow's flexion (degrees), each muscle head's measures on its mesh as the
    frame shows it, and where that frame came from (`shown`: "baked" for a baked frame)."""
    import bpy
    from addon.muscle import runtime
    out = []
    item = arm.data.musclerig.dofs["r_elbow_flexion"]
    tris = {n: triangles(bpy.data.objects[n]) for n in names}
    for f in frames:
        scene.frame_set(f)
        angle = arm.pose.bones[item.bone].rotation_euler[item.channel] / item.sign
        row = {"frame": f, "elbow_flexion_deg": math.degrees(angle), "muscles": {}, "shown": {}}
        for n in names:
            obj = bpy.data.objects[n]
            row["muscles"][n] = measure(world_vertices_mm(obj), tris[n], line_points_mm(obj))
            rt = runtime.RUNTIME.get(n)
            row["shown"][n] = rt.last_decision if rt is not None else ""
        out.append(row)
    return out


def bake(scene, names) -> float:
    """Bakes the named muscles over the scene's range; returns the seconds taken."""
    import bpy
    from addon.muscle import bake as bake_lib
    t0 = time.perf_counter()
    written, failed = bake_lib.bake([bpy.data.objects[n] for n in names], scene, scene.frame_start, scene.frame_end)
    if failed:
        raise RuntimeError("; ".join(f"{k}: {v}" for k, v in failed.items()))
    return time.perf_counter() - t0


def stage(scene, arm, resolution=(960, 540), samples=24):
    """Camera on the right arm's lateral-front side, a three-point light, a dark world, Cycles
    on the CPU with denoising. Places are given in the BODY frame (x lateral for the right arm, y
    anterior, z up; metres) and carried by the armature object into the world."""
    import bpy
    from mathutils import Matrix, Vector
    body = arm.matrix_world
    turn = body.to_3x3().normalized()
    target = body @ Vector(CAMERA_TARGET)
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = target + turn @ Vector(CAMERA_OFFSET)
    forward = (target - cam.location).normalized()
    up = turn @ Vector(CAMERA_UP)
    up = (up - up.dot(forward) * forward).normalized()
    cam.rotation_euler = Matrix((forward.cross(up), up, -forward)).transposed().to_euler()
    cam.data.lens = CAMERA_LENS
    scene.camera = cam

    def light(name, kind, energy, colour, location, size=1.0):
        data = bpy.data.lights.new(name, kind)
        data.energy, data.color = energy, colour
        if kind == "AREA":
            data.size = size
        obj = bpy.data.objects.new(name, data)
        scene.collection.objects.link(obj)
        obj.location = location
        obj.rotation_euler = (target - Vector(location)).to_track_quat("-Z", "Y").to_euler()
        return obj

    light("Key", "AREA", 110.0, (1.0, 0.95, 0.88), target + turn @ Vector((1.2, 1.6, 1.1)), 0.9)
    light("Fill", "AREA", 25.0, (0.80, 0.88, 1.0), target + turn @ Vector((1.8, -1.0, -0.2)), 1.4)
    light("Rim", "AREA", 140.0, (1.0, 1.0, 1.0), target + turn @ Vector((-1.2, -0.9, 0.9)), 0.6)
    world = bpy.data.worlds.new("World")
    use_nodes(world)
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.012, 0.014, 0.018, 1.0)
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 1.0
    scene.world = world
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_adaptive_sampling = True
    scene.cycles.use_denoising = True
    try:
        scene.cycles.denoiser = "OPENIMAGEDENOISE"
    except TypeError:
        pass
    scene.cycles.max_bounces = 4
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "Medium High Contrast"


def plot(figures: list[dict], heads: dict, path: str) -> str:
    """One PNG, three panels: each muscle head's length, volume and mid cross-section by frame."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    frames = [r["frame"] for r in figures]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6), dpi=100)
    panels = (("length", "length along the action line (mm)", 1.0), ("volume", "enclosed volume (cm³)", 1e-3),
              ("mid_area", "mid cross-section (mm²)", 1.0))
    styles = ("-", "--", ":")
    for ax, (key, label, scale) in zip(axes, panels):
        for name, (muscle, head) in heads.items():
            k = [n for n, (m, _) in heads.items() if m == muscle].index(name)
            values = [r["muscles"][name][key] * scale for r in figures]
            ax.plot(frames, values, styles[k % 3], color=[min(1.0, c * 1.25) ** (1 / 2.2) for c in COLOURS[muscle]],
                    lw=2, label=f"{muscle[2:].replace('_', ' ')}" + (f", {head}" if head else ""))
        ax.set_xlabel("frame")
        ax.set_title(label)
        ax.grid(alpha=0.3)
        twin = ax.twinx()
        twin.fill_between(frames, [r["elbow_flexion_deg"] for r in figures], color="0.5", alpha=0.12, lw=0)
        twin.set_ylim(0, 180)
        twin.set_yticks([0, 45, 90, 135])
        twin.tick_params(labelsize=8, colors="0.45")
        if ax is axes[-1]:
            twin.set_ylabel("elbow flexion (degrees, shaded)", color="0.45")
    axes[0].legend(fontsize=8, loc="best")
    fig.suptitle("The arm sample's muscles through elbow flexion and extension (measured on the baked meshes)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def arm_shot(out_dir: str, frames: int = FRAMES, render_frames=RENDER_FRAMES, resolution=(960, 540),
             samples: int = 24) -> dict:
    """The arm shot into out_dir: scene, bake, measures, plot, renders and the .blend. Returns
    {"blend", "pictures", "plot", "json", "frames" (per-frame figures), "bake_seconds",
    "render_seconds"}."""
    import bpy
    import addon
    out_dir = os.path.abspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    try:
        scene = bpy.context.scene
        arm, heads, bones = build(frames)
        stage(scene, arm, resolution, samples)
        blend = os.path.join(out_dir, "arm.blend")
        bpy.ops.wm.save_as_mainfile(filepath=blend)  # bakes are kept next to it
        names = list(heads)
        bake_s = bake(scene, names)
        figures = frame_figures(scene, arm, names, range(1, frames + 1))
        plot_path = plot(figures, heads, os.path.join(out_dir, "arm_muscles.png"))
        pictures, t0 = [], time.perf_counter()
        for f in render_frames or ():
            scene.frame_set(f)
            scene.render.filepath = os.path.join(out_dir, f"arm_{f:02d}.png")
            bpy.ops.render.render(write_still=True)
            pictures.append(scene.render.filepath)
        render_s = time.perf_counter() - t0
        scene.frame_set(1)
        bpy.ops.wm.save_as_mainfile(filepath=blend)
        if os.path.exists(blend + "1"):  # Blender's backup of the first save
            os.remove(blend + "1")
        data = {"sample": SAMPLE, "heads": {n: list(h) for n, h in heads.items()}, "bake_seconds": round(bake_s, 3),
                "render_seconds": round(render_s, 2), "frames": figures}
        json_path = os.path.join(out_dir, "arm.json")
        with open(json_path, "w", encoding="utf-8") as fh:
            json.dump(data, fh, indent=1)
        rest, flexed = figures[0]["muscles"], figures[(frames - 1) // 2]["muscles"]
        print(f"MuscleRig demo: the arm sample ({len(names)} muscle heads) baked over {frames} frames in "
              f"{bake_s:.2f}s, {len(pictures)} frames rendered in {render_s:.1f}s; at "
              f"{figures[(frames - 1) // 2]['elbow_flexion_deg']:.0f} degrees the biceps' mid cross-sections are x"
              + ", x".join(f"{flexed[n]['mid_area'] / rest[n]['mid_area']:.2f}" for n in names
                           if heads[n][0] == "r_biceps_brachii"))
        print(f"  wrote {blend}, {plot_path}, {json_path} and {len(pictures)} pictures")
        return {"blend": blend, "pictures": pictures, "plot": plot_path, "json": json_path, "frames": figures,
                "bake_seconds": bake_s, "render_seconds": render_s}
    finally:
        addon.unregister()


def main() -> int:
    import argparse
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", default=os.path.join(ROOT, "out", "demo"))
    p.add_argument("--frames", type=int, default=FRAMES)
    p.add_argument("--samples", type=int, default=24)
    p.add_argument("--render", default=",".join(map(str, RENDER_FRAMES)), help="frames to render, comma-separated ('' for none)")
    args = p.parse_args()
    arm_shot(args.out, args.frames, [int(f) for f in args.render.split(",") if f], samples=args.samples)
    return 0


if __name__ == "__main__":
    from tools.render_kit import exit_with
    exit_with(main)
