"""The anatomical arm sample (samples/arm/, made by tools/make_arm_sample.py) and the demo's arm
shot (tools/demo_arm.py), in the real bpy: the files regenerate byte for byte and parse, the .M
model loads in Blender, and on the baked meshes the biceps thickens as the elbow flexes while the
triceps, which the flexion stretches, never shortens. The control points keep the action lines
off the humerus (thesis Figures 4.4 and 4.5), the rest sculpts lie apart, and the bellies stay out
of the bones (each head's Contact Thickness, 0.5 mm)."""

import math
import os

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="bpy (Blender as a module) is part of the dev environment; see make setup")

import musclerig_native as N  # noqa: E402

from conftest import SAMPLES  # noqa: E402
from tools import demo_arm, make_arm_sample  # noqa: E402

ARM = SAMPLES / "arm"
FRAMES = 13          # the shot at a low frame count: extended at 1, flexed 130 degrees at 7, extended at 13
FLEXED = 7


def test_the_measures_on_an_ellipsoid():
    """Length along a line, enclosed volume and cross-sections against an ellipsoid's exact figures."""
    a, b, c = 10.0, 14.0, 50.0
    V, F = N.ellipsoid(a, b, c, 48, 64)
    V = V.astype(np.float64) + (5.0, -3.0, 7.0)
    F = N.validate_closed_mesh(V, F.astype(np.int32), "ellipsoid")
    line = np.array([[5.0, -3.0, -80.0], [5.0, -3.0, 7.0], [5.0, -3.0, 90.0]])  # a polyline through its axis
    m = demo_arm.measure(V, F, line)
    assert m["length"] == pytest.approx(2 * c, rel=1e-6)
    assert m["volume"] == pytest.approx(4 / 3 * math.pi * a * b * c, rel=0.005)
    assert m["mid_area"] == pytest.approx(math.pi * a * b, rel=0.005)
    off_centre = demo_arm.section_area(V, F, (5.0, -3.0, 7.0 + c / 2), (0.0, 0.0, 1.0))
    assert off_centre == pytest.approx(math.pi * a * b * 0.75, rel=0.005)
    assert demo_arm.inside(np.array([[5.0, -3.0, 7.0], [5.0, -3.0, 58.0], [14.9, -3.0, 7.0], [15.1, -3.0, 7.0]]),
                           V, F).tolist() == [True, False, True, False]


def test_the_generator_rewrites_the_sample_byte_for_byte():
    texts = make_arm_sample.sample_texts()
    on_disk = sorted(p.name for p in ARM.iterdir() if p.suffix in (".obj", ".mms", ".M", ".tpl", ".jts"))
    assert sorted(texts) == on_disk
    changed = [name for name, text in texts.items() if (ARM / name).read_bytes() != text.encode("ascii")]
    assert not changed, f"samples/arm differs from tools/make_arm_sample.py's output: {changed}"


def _shells(V, F):
    """The closed shells a mesh is a union of (bones are: shafts, ellipsoids, plates): (V, F) each."""
    label = np.arange(len(V))
    while True:  # every vertex takes the smallest label of its faces, until nothing changes
        low = np.minimum.reduce([label[F[:, 0]], label[F[:, 1]], label[F[:, 2]]])
        new = label.copy()
        for k in range(3):
            np.minimum.at(new, F[:, k], low)
        if np.array_equal(new, label):
            break
        label = new
    out = []
    for root in np.unique(label[F[:, 0]]):
        f = F[label[F[:, 0]] == root]
        used = np.unique(f)
        index = np.full(len(V), -1)
        index[used] = np.arange(len(used))
        out.append((np.ascontiguousarray(V[used]), index[f].astype(np.int32)))
    return out


def test_the_rest_sculpts_do_not_overlap():
    """At rest the heads lie side by side (biceps long head lateral, short head medial, both in front
    of the brachialis; triceps long head posteromedial, lateral head posterolateral, medial head deep
    under both), touching at most: no vertex of a head is more than 0.3 mm inside another head or a
    bone, nor a bone's vertex inside a head, by the generalized winding number over the closed meshes
    of the files as written (bones from their DOF node's frame into the BODY frame). Each closed
    shell of a bone is a body of its own, so a depth is the distance to the surface it is inside."""
    L = make_arm_sample.Landmarks(str(ARM / "newton.tpl"))
    bodies = {}
    for _, _, stem, _ in make_arm_sample.head_names():
        V, F = N.read_mesh(str(ARM / f"{stem}.obj"))
        bodies[stem] = [(np.ascontiguousarray(V, dtype=np.float64), F.astype(np.int32))]
    heads = list(bodies)
    assert len(heads) == 6
    for name, dof, _ in make_arm_sample.BONE_FILES:
        V, F = N.read_mesh(str(ARM / f"{name}.obj"))
        bodies[name] = _shells(L.from_node(dof, V.astype(np.float64)), F)
    colliders = {name: [(N.RigidCollider(V, F, name), V.min(axis=0), V.max(axis=0)) for V, F in shells]
                 for name, shells in bodies.items()}
    worst = {}
    for a, shells in bodies.items():
        points = np.concatenate([V for V, _ in shells])
        for b in (heads if a not in heads else bodies):  # heads against all; bones against the heads
            if b == a:
                continue
            for c, lo, hi in colliders[b]:
                near = points[np.all((points > lo) & (points < hi), axis=1)]  # only these can be inside
                inside = c.winding_numbers(near) > 0.5 if len(near) else np.zeros(0, dtype=bool)
                if inside.any():
                    depth = float(-c.closest_points(near[inside])[2].min())
                    worst[(a, b)] = max(worst.get((a, b), 0.0), depth)
    deep = {f"{a} in {b}": round(d, 2) for (a, b), d in worst.items() if d > 0.3}
    assert not deep, f"rest sculpts overlap (mm inside): {deep}"


def test_every_mms_parses_and_agrees_with_the_model_file():
    from musclerig.model import load_model
    model = load_model(str(ARM / "arm.M"))
    assert model.warnings == []
    by_file = {m.file: m for m in model.spec.mms.values()}
    mms_files = sorted(ARM.glob("*.mms"))
    assert len(mms_files) == len(by_file) == 6  # 2 biceps heads, 3 triceps heads, the brachialis
    for path in mms_files:
        p = N.read_mms(str(path))
        mesh = N.mms_mesh_path(str(path), p)
        V, F = N.read_mesh(mesh)
        N.validate_closed_mesh(V.astype(np.float64), F, path.name)  # a closed, manifold shape
        spec = by_file[os.path.basename(mesh)]
        for key, value in spec.params.items():
            ours = getattr(p, key)
            ours = ours if isinstance(ours, (int, float)) else int(ours)  # enums by their index
            assert float(value) == pytest.approx(float(ours)), f"{path.name}: {key}"
        assert p.mode == N.SolveMode.QUASI_STATIC and p.volume == N.VolumeMode.EXACT
    muscles = {m.name: m for m in model.spec.muscles}
    assert [len(muscles[n].lines) for n in ("r_biceps_brachii", "r_triceps_brachii", "r_brachialis")] == [2, 3, 1]
    assert [len(line.controls) for line in muscles["r_biceps_brachii"].lines] == [1, 0]   # Figure 4.4
    assert all(len(line.controls) >= 1 for line in muscles["r_triceps_brachii"].lines)   # Figure 4.5
    assert [len(line.controls) for line in muscles["r_brachialis"].lines] == [0]          # one straight line


def test_the_model_loads_in_blender(addon):
    from addon.io import model_io
    assert model_io.import_model(bpy.context, str(ARM / "arm.M")) == []
    arm = bpy.data.objects["arm"]
    bones = {"r_clavicle": "r_clav", "r_scapula": "r_scap", "r_humerus": "r_shoulder", "r_ulna": "r_elbow",
             "r_radius": "r_elbow"}
    for name, bone in bones.items():
        obj = bpy.data.objects[name]
        assert (obj.parent, obj.parent_type, obj.parent_bone) == (arm, "BONE", bone)
    # Each bone mesh sits on its joints: the humerus spans shoulder to elbow, the forearm elbow to wrist.
    head = {b: np.array(arm.matrix_world @ arm.pose.bones[b].head) for b in ("r_shoulder", "r_elbow", "r_wrist")}
    for name, (top, bottom) in {"r_humerus": ("r_shoulder", "r_elbow"), "r_ulna": ("r_elbow", "r_wrist"),
                                "r_radius": ("r_elbow", "r_wrist")}.items():
        V = demo_arm.world_vertices_mm(bpy.data.objects[name]) / 1000.0
        axis = head[bottom] - head[top]
        t = (V - head[top]) @ axis / (axis @ axis)
        assert t.min() < 0.08 and t.max() > 0.92, name
    heads = demo_arm.head_objects()
    assert len(heads) == 6
    for name in heads:
        s = bpy.data.objects[name].musclerig_muscle
        assert s.enabled and s.error == "" and len(s.lines) == 1


def _sample_line(points, step=1.0):
    out = []
    for a, b in zip(points, points[1:]):
        n = max(2, int(np.linalg.norm(b - a) / step) + 1)
        out.append(a + np.outer(np.linspace(0.0, 1.0, n), b - a))
    return np.concatenate(out)


def test_baked_arm_biceps_thickens_and_triceps_never_shortens(addon, tmp_path):
    """The shot at 13 frames, baked; every figure is measured on the baked meshes (world mm)."""
    from addon.muscle import bake
    scene = bpy.context.scene
    arm, heads, bones = demo_arm.build(FRAMES)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "arm.blend"))
    names = list(heads)
    written, failed = bake.bake([bpy.data.objects[n] for n in names], scene, 1, FRAMES)
    assert failed == {} and len(written) == 6
    figures = demo_arm.frame_figures(scene, arm, names, range(1, FRAMES + 1))
    assert all(set(r["shown"].values()) == {"baked"} for r in figures)
    angle = [r["elbow_flexion_deg"] for r in figures]
    assert angle[0] == pytest.approx(0.0, abs=1e-6) and angle[FLEXED - 1] == pytest.approx(130.0, abs=1e-4)
    assert all(b > a for a, b in zip(angle[:FLEXED - 1], angle[1:FLEXED]))  # flexing, then extending back

    def series(name, key):
        return np.array([r["muscles"][name][key] for r in figures])

    biceps = [n for n, (m, _) in heads.items() if m == "r_biceps_brachii"]
    triceps = [n for n, (m, _) in heads.items() if m == "r_triceps_brachii"]
    assert len(biceps) == 2 and len(triceps) == 3
    for n in biceps:
        area, length, volume = series(n, "mid_area"), series(n, "length"), series(n, "volume")
        # Thicker at full flexion: the mid cross-section grows by at least 30% (1.48x and 1.45x as
        # made), as the belly shortens by at least 20% (0.67x, 0.69x) at constant volume (0.7%).
        assert area[FLEXED - 1] > 1.30 * area[0], f"{n}: mid cross-section x{area[FLEXED - 1] / area[0]:.3f}"
        assert length[FLEXED - 1] < 0.80 * length[0], f"{n}: length x{length[FLEXED - 1] / length[0]:.3f}"
        assert np.ptp(volume) < 0.02 * volume[0], f"{n}: volume varies by {np.ptp(volume) / volume[0]:.2%}"
    for n in triceps:
        length = series(n, "length")
        # The flexion stretches the triceps (the thesis's "extension action", Figure 4.5): through its
        # control point each head lengthens at every frame of it (by at least 0.05 mm a frame, 1.6 mm
        # as made; 34% to 42% in all), and is back to its rest length when the arm is extended again.
        steps = np.diff(length[:FLEXED])
        assert steps.min() > 0.05, f"{n}: shortens by {-steps.min():.3f} mm while the elbow flexes"
        assert length[FLEXED - 1] > 1.2 * length[0], f"{n}: length x{length[FLEXED - 1] / length[0]:.3f}"
        assert length[-1] == pytest.approx(length[0], rel=0.005)

    # The control points keep the lines off the humerus, where the straight lines would cut through it:
    # the biceps' long head over the humeral head at rest (Figure 4.4), the triceps' heads behind the
    # elbow at full flexion (Figure 4.5). Millimetres of line inside the humerus mesh.
    humerus = bpy.data.objects["r_humerus"]
    tris = demo_arm.triangles(humerus)

    def inside_mm(points, vertices):
        return int(demo_arm.inside(_sample_line(points), vertices, tris).sum())

    for frame, checked in ((1, [biceps[0]]), (FLEXED, triceps)):
        scene.frame_set(frame)
        bone = demo_arm.world_vertices_mm(humerus)
        for n in checked:
            line = demo_arm.line_points_mm(bpy.data.objects[n])
            assert len(line) == 3  # origin, control point, insertion
            assert inside_mm(line, bone) <= 1, f"{n} at frame {frame}: its line passes through the humerus"
            straight = inside_mm(line[[0, -1]], bone)
            assert straight > 30, f"{n} at frame {frame}: the straight line is only {straight} mm inside the humerus"

    # The bellies stay out of the bones: at most 1% of any muscle's vertices inside a bone mesh at rest
    # and at full flexion. The contact (0.5 mm) keeps the grid's nodes out of the bones, so only the
    # mesh between nodes could reach in; as made none does (without contact the brachialis's
    # shortened, thickened belly would have 4.2% of its vertices in the humerus at full flexion).
    bone_objs = [bpy.data.objects[b] for b in ("r_scapula", "r_humerus", "r_ulna", "r_radius")]
    bone_tris = [demo_arm.triangles(b) for b in bone_objs]
    for frame in (1, FLEXED):
        scene.frame_set(frame)
        for bone, bt in zip(bone_objs, bone_tris):
            B = demo_arm.world_vertices_mm(bone)
            lo, hi = B.min(axis=0), B.max(axis=0)
            for n in names:
                M = demo_arm.world_vertices_mm(bpy.data.objects[n])
                near = np.all((M > lo) & (M < hi), axis=1)
                frac = demo_arm.inside(M[near], B, bt).sum() / len(M) if near.any() else 0.0
                assert frac <= 0.01, f"{n} at frame {frame}: {frac:.1%} of its vertices are inside {bone.name}"
