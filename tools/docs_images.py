"""`make docs-images`: every picture in docs/images/, made from the repository (bpy, matplotlib).

    python tools/docs_images.py [--only NAME ...] [--out docs/images]

Each figure is a function below, registered in FIGURES; the docs name the file it writes. The
pictures are renders of what the product computes (the native simulator, the add-on in background
Blender), never drawn by hand, so regenerating them after a change shows the change.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "tools"))

from tools.render_kit import empty_scene, material, mesh_object, render, studio  # noqa: E402

BICEPS = os.path.join(ROOT, "samples", "muscles", "biceps.mms")
MUSCLE_RED = (0.62, 0.12, 0.10, 1.0)

# Figures 4.24 and 4.25 of the thesis: the same compression, one coefficient varied. Each case is
# (caption, {parameter: value}); the volume is the thesis's (angular springs only).
CURVATURE_CASES = [("curvature 1.0", {"curvature_h": 1.0, "curvature_v": 1.0}),
                   ("curvature 5.0", {"curvature_h": 5.0, "curvature_v": 5.0}),
                   ("curvature 10.0", {"curvature_h": 10.0, "curvature_v": 10.0})]
ELASTICITY_CASES = [("elasticity 0.5", {"elasticity_h": 0.5, "elasticity_v": 0.5}),
                    ("elasticity 1.0", {"elasticity_h": 1.0, "elasticity_v": 1.0}),
                    ("elasticity 5.0", {"elasticity_h": 5.0, "elasticity_v": 5.0})]


def compressed(settings: dict, strain: float):
    """The biceps sample compressed by `strain` with `settings` over the file's (the thesis's
    approximate volume unless they say otherwise): (rest vertices, faces, deformed vertices, the
    last frame's figures)."""
    from musclerig.muscles import load_mms_muscle, load_mesh, simulate
    loaded = load_mms_muscle(BICEPS, settings={"volume": "approx", **{k: str(v) for k, v in settings.items()}})
    with tempfile.TemporaryDirectory() as tmp:
        result = simulate(loaded, strain=strain, frames=48, out_dir=tmp)
        deformed, _ = load_mesh(os.path.join(tmp, "frame_0048.obj"))
    return loaded.vertices, loaded.faces, deformed, result["frames"][-1]


def captioned(image_path, captions, out_path, title=""):
    """The render with a caption under each of its equal-width panels (matplotlib)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    image = plt.imread(image_path)
    h, w = image.shape[:2]
    fig = plt.figure(figsize=(w / 100, (h + 90) / 100), dpi=100)
    ax = fig.add_axes([0, 70 / (h + 90), 1, h / (h + 90)])
    ax.imshow(image)
    ax.axis("off")
    for i, text in enumerate(captions):
        fig.text((i + 0.5) / len(captions), 35 / (h + 90), text, ha="center", va="center", fontsize=13)
    if title:
        fig.text(0.5, 1 - 10 / (h + 90), title, ha="center", va="top", fontsize=14, weight="bold")
    fig.savefig(out_path, dpi=100)
    plt.close(fig)
    return out_path


# --- the figures -----------------------------------------------------------------------------------

def _coefficient_figure(out_dir, name, cases, strain, title):
    """The rest shape and one compressed shape per case (caption, settings), one row each."""
    scene = empty_scene()
    captions, spacing = [], 70.0
    for i, (caption, settings) in enumerate([("rest", None)] + cases):
        if settings is None:
            vertices, faces, _, _ = compressed(cases[0][1], strain)
            shape = vertices
        else:
            vertices, faces, shape, last = compressed(settings, strain)
            caption = (f"{caption}: length x{last['length_ratio']:.2f}, mid area x{last['mid_area_ratio']:.2f}, "
                       f"volume x{last['volume_ratio']:.2f}")
        # Each muscle lying along X (its origin at the left), one row per case, top to bottom.
        placed = np.stack([shape[:, 2], shape[:, 0], shape[:, 1]], axis=1)
        placed[:, 0] -= 80.0
        placed[:, 2] += ((len(cases) / 2) - i) * spacing
        mesh_object(f"case{i}", placed, faces, MUSCLE_RED)
        captions.append(caption)
    rows = len(cases) + 1
    studio(scene, centre=(0, 0, 0), size=(rows + 0.3) * spacing, resolution=(900, 250 * rows), view=(0, -1, 0),
           samples=16)
    raw = os.path.join(out_dir, f".{name}_raw.png")
    render(scene, raw)
    out = os.path.join(out_dir, f"{name}.png")
    _rows_captioned(raw, captions, out, title)
    os.remove(raw)
    return out


def _rows_captioned(image_path, captions, out_path, title):
    """Captions beside the render's rows (one muscle per row)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    image = plt.imread(image_path)
    h, w = image.shape[:2]
    margin = 520
    fig = plt.figure(figsize=((w + margin) / 100, (h + 60) / 100), dpi=100)
    ax = fig.add_axes([0, 0, w / (w + margin), h / (h + 60)])
    ax.imshow(image)
    ax.axis("off")
    n = len(captions)
    for i, text in enumerate(captions):
        y = (h * (1 - (i + 0.5) / n)) / (h + 60)
        label = f"({'abcd'[i]}) " + text.replace(": ", ":\n")
        fig.text(w / (w + margin) + 0.01, y, label, ha="left", va="center", fontsize=13)
    fig.text(0.5, 1 - 8 / (h + 60), title, ha="center", va="top", fontsize=15, weight="bold")
    fig.savefig(out_path, dpi=100, facecolor="white")
    plt.close(fig)
    return out_path


def parameters_curvature(out_dir):
    """Figure 4.24's experiment: 20% compression, curvature coefficients 1, 5 and 10."""
    return _coefficient_figure(out_dir, "parameters_curvature", CURVATURE_CASES, -0.2,
                               "20% compression, different curvature coefficients")


def parameters_elasticity(out_dir):
    """Figure 4.25's experiment: 30% compression, elasticity coefficients 0.5, 1 and 5."""
    return _coefficient_figure(out_dir, "parameters_elasticity", ELASTICITY_CASES, -0.3,
                               "30% compression, different elasticity coefficients")


def parameters_volume(out_dir):
    """30% compression with the thesis's approximate volume and with the exact volume."""
    return _coefficient_figure(out_dir, "parameters_volume", [("volume approx", {"volume": "approx"}),
                                                              ("volume exact", {"volume": "exact"})], -0.3,
                               "30% compression, approximate and exact volume")


def parameters_activation(out_dir):
    """The same length, activation 0.5 and 1 (the file's exact volume)."""
    return _coefficient_figure(out_dir, "parameters_activation",
                               [("activation 0.5", {"volume": "exact", "activation": 0.5}),
                                ("activation 1", {"volume": "exact", "activation": 1.0})], 0.0,
                               "Activation at a fixed length")


# --- pictures of the guides' own scripts ------------------------------------------------------------

SKIN_TONE = (0.80, 0.62, 0.50, 1.0)


class Props:
    """What a picture adds to a guide's scene (sticks for the bones, a camera, lights, materials),
    taken out again after the render so the guide's next step runs in its own scene."""

    def __init__(self, scene):
        self.scene, self.objects, self.camera = scene, [], scene.camera
        self.materials = {}

    def sticks(self, arm):
        from tools.render_kit import stick_mesh
        self.objects.append(stick_mesh(arm))

    def colour(self, obj, color, alpha=1.0):
        mat = material(f"docs {obj.name}", color)
        if alpha < 1.0:
            mat.node_tree.nodes["Principled BSDF"].inputs["Alpha"].default_value = alpha
        self.materials[obj.name] = (obj, list(obj.data.materials))
        obj.data.materials.clear()
        obj.data.materials.append(mat)

    def dress(self, arm, skin_alpha: float):
        """Sticks for the armature's bones, the muscles red, the skins see-through skin tone."""
        self.sticks(arm)
        for obj in self.scene.objects:
            if obj.type == "MESH" and obj.musclerig_muscle.enabled:
                self.colour(obj, MUSCLE_RED)
            elif obj.type == "MESH" and obj.musclerig_skin.enabled:
                self.colour(obj, SKIN_TONE, alpha=skin_alpha)

    def render(self, path, centre, size, view=(0.35, -1.0, 0.12), resolution=(960, 540), samples=24):
        import bpy
        before = set(bpy.data.objects)
        studio(self.scene, centre, size, resolution=resolution, view=view, samples=samples, lens=50)
        self.objects += [o for o in bpy.data.objects if o not in before]
        render(self.scene, path)
        for obj in self.objects:
            bpy.data.objects.remove(obj)
        for obj, mats in self.materials.values():
            obj.data.materials.clear()
            for m in mats:
                obj.data.materials.append(m)
        self.scene.camera, self.objects, self.materials = self.camera, [], {}
        return path


def guide_steps(doc):
    """The guide's Python blocks, in order (tools/doc_examples.py)."""
    from tools import doc_examples
    return [e for e in doc_examples.examples(doc, ROOT) if e.lang == "python" and not e.not_run]


def quickstart(out_dir):
    """docs/quickstart.md's five steps, run as written, a picture after each."""
    import bpy
    bpy.ops.wm.read_factory_settings()  # Blender's default scene, as the guide starts from
    steps = guide_steps("docs/quickstart.md")
    assert len(steps) == 5, [s.where for s in steps]
    namespace = {"__name__": "__main__"}
    cwd = os.getcwd()
    paths = []
    with tempfile.TemporaryDirectory() as tmp:
        os.chdir(tmp)
        try:
            for i, step in enumerate(steps, 1):
                exec(compile(step.code, step.where, "exec"), namespace)
                scene, body = bpy.context.scene, namespace["body"]
                props = Props(scene)
                props.dress(body, skin_alpha=0.45)
                path = os.path.join(out_dir, f"quickstart_{i}.png")
                world = body.matrix_world
                if i in (2, 3):  # the right arm, from its side
                    shoulder, elbow = (world @ body.pose.bones[b].head for b in ("r_shoulder", "r_elbow"))
                    props.render(path, centre=(shoulder + elbow) / 2, size=1.5, view=(-1.0, -0.7, 0.2))
                else:
                    props.render(path, centre=world.translation + type(body.location)((0, 0, 1.0)), size=3.8,
                                 view=(-0.7, -1.0, 0.15))
                paths.append(path)
        finally:
            os.chdir(cwd)
    return paths[-1]


def rigs_rigify(out_dir):
    """docs/rigs.md's script (a Rigify metarig mapped, a biceps and its mirrored twin), the elbows bent."""
    import bpy
    bpy.ops.wm.read_factory_settings()
    (step,) = guide_steps("docs/rigs.md")
    namespace = {"__name__": "__main__"}
    exec(compile(step.code, step.where, "exec"), namespace)
    rig, scene = namespace["rig"], bpy.context.scene
    for side in "RL":
        pb = rig.pose.bones[f"forearm.{side}"]
        pb.rotation_mode = "XYZ"
        pb.rotation_euler.x = 1.3
    scene.frame_set(2)
    props = Props(scene)
    props.sticks(rig)
    for name in ("biceps.R", "biceps.L"):
        props.colour(bpy.data.objects[name], MUSCLE_RED)
    chest = rig.matrix_world @ rig.pose.bones["spine.003"].head
    return props.render(os.path.join(out_dir, "rigs_rigify.png"), centre=chest, size=2.2, view=(0.0, -1.0, 0.2))


def skin_arm(out_dir):
    """The quick start's body with its skin: the right arm at rest and bent (two renders side by side)."""
    import bpy
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    bpy.ops.wm.read_factory_settings()
    steps = guide_steps("docs/quickstart.md")[:4]
    namespace = {"__name__": "__main__"}
    for step in steps:
        exec(compile(step.code, step.where, "exec"), namespace)
    scene, body = bpy.context.scene, namespace["body"]
    halves = []
    for frame in (1, 24):
        scene.frame_set(frame)
        props = Props(scene)
        props.dress(body, skin_alpha=0.5)
        world = body.matrix_world
        shoulder, elbow = (world @ body.pose.bones[b].head for b in ("r_shoulder", "r_elbow"))
        halves.append(props.render(os.path.join(out_dir, f".skin_arm_{frame}.png"), centre=(shoulder + elbow) / 2,
                                   size=1.6, view=(-1.0, -0.7, 0.2), resolution=(640, 720)))
    fig, axes = plt.subplots(1, 2, figsize=(12.8, 7.6), dpi=100)
    for ax, path, title in zip(axes, halves, ("elbow straight", "elbow bent: the muscle bulges the skin")):
        ax.imshow(plt.imread(path))
        ax.set_title(title, fontsize=14)
        ax.axis("off")
        os.remove(path)
    fig.tight_layout()
    out = os.path.join(out_dir, "skin_arm.png")
    fig.savefig(out, facecolor="white")
    plt.close(fig)
    return out


def contact_capsule(out_dir):
    """docs/muscles-in-blender.md's contact example, the elbow bent: contact off and on, side by side."""
    import bpy
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from addon.skeleton.armature import set_dofs
    bpy.ops.wm.read_factory_settings()
    namespace = {"__name__": "__main__"}
    for step in guide_steps("docs/muscles-in-blender.md"):
        exec(compile(step.code, step.where, "exec"), namespace)
    scene, body, biceps = bpy.context.scene, namespace["body"], namespace["biceps"]
    bone = namespace["bone"]
    set_dofs(body, {"r_elbow_flexion": 1.6})
    halves = []
    for gap, title in ((0.0, "contact off: the belly runs through the bone"),
                       (0.0005, "Contact Thickness 0.5 mm: held outside the bone")):
        biceps.musclerig_muscle.contact_thickness = gap
        scene.frame_set(2)
        scene.frame_set(1)
        props = Props(scene)
        props.dress(body, skin_alpha=0.5)
        props.colour(bone, (0.85, 0.80, 0.68, 1.0))
        world = body.matrix_world
        shoulder, elbow = (world @ body.pose.bones[b].head for b in ("r_shoulder", "r_elbow"))
        path = os.path.join(out_dir, f".contact_capsule_{len(halves)}.png")
        halves.append((props.render(path, centre=(shoulder + elbow) / 2, size=0.42, view=(-0.3, -1.0, 0.1),
                                    resolution=(640, 720)), title))
    fig, axes = plt.subplots(1, 2, figsize=(12.8, 7.6), dpi=100)
    for ax, (path, title) in zip(axes, halves):
        ax.imshow(plt.imread(path))
        ax.set_title(title, fontsize=14)
        ax.axis("off")
        os.remove(path)
    fig.tight_layout()
    out = os.path.join(out_dir, "contact_capsule.png")
    fig.savefig(out, facecolor="white")
    plt.close(fig)
    return out


def bind_sleeve(out_dir):
    """docs/skin.md's Bind to Muscles: the artist's own mesh (a sleeve round the upper arm, weighted
    to its bone, not MuscleRig's skin) over a biceps, the elbow flexed to 130 degrees and the biceps
    fully activated: unbound (the armature alone) and bound (Ride), side by side, with the muscle
    seen through the sleeve below each."""
    import math
    import bpy
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from addon.skeleton.armature import set_dofs
    scene = empty_scene()
    assert bpy.ops.musclerig.add_body_skeleton() == {"FINISHED"}
    arm = bpy.context.active_object
    scene.frame_start, scene.frame_end = 1, 2
    item = arm.data.musclerig.dofs["r_elbow_flexion"]
    pb = arm.pose.bones[item.bone]
    for frame, value in ((1, 0.0), (2, math.radians(130))):
        set_dofs(arm, {"r_elbow_flexion": value})
        pb.keyframe_insert("rotation_euler", index=item.channel, frame=frame)
    scene.frame_set(1)
    assert bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone="r_shoulder",
                                                  insertion_bone="r_elbow", radius=0.03,
                                                  name="biceps") == {"FINISHED"}
    biceps = bpy.data.objects["biceps"]
    s = biceps.musclerig_muscle
    s.mode = "QUASI_STATIC"
    s.activation = 0.0
    s.keyframe_insert("activation", frame=1)
    s.activation = 1.0
    s.keyframe_insert("activation", frame=2)
    scene.frame_set(1)
    # The sleeve: a tube of 48 rings x 64 round the upper arm, 45 mm from its axis.
    bones, mw = arm.pose.bones, arm.matrix_world
    a, b = (np.array(mw @ bones[n].head) for n in ("r_shoulder", "r_elbow"))
    d = (b - a) / np.linalg.norm(b - a)
    u = np.cross(d, (0.0, 1.0, 0.0))
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    rings, around = 48, 64
    verts = [a + (0.04 + 0.9 * i / (rings - 1)) * (b - a) + 0.045 * (math.cos(t) * u + math.sin(t) * v)
             for i in range(rings) for t in np.linspace(0, 2 * math.pi, around, endpoint=False)]
    faces = [(around * i + k, around * i + (k + 1) % around, around * (i + 1) + (k + 1) % around,
              around * (i + 1) + k) for i in range(rings - 1) for k in range(around)]
    char = mesh_object("Character", verts, faces, SKIN_TONE)
    char.vertex_groups.new(name="r_shoulder").add(list(range(len(verts))), 1.0, "REPLACE")
    char.parent = arm
    char.matrix_parent_inverse = arm.matrix_world.inverted()
    char.modifiers.new("Armature", "ARMATURE").object = arm
    scene.frame_set(1)
    bpy.context.view_layer.objects.active = char
    assert bpy.ops.musclerig.bind_to_muscles() == {"FINISHED"}, char.musclerig_bound.error
    scene.frame_set(2)
    shoulder, elbow = (mw @ bones[n].head for n in ("r_shoulder", "r_elbow"))
    centre = shoulder + 0.55 * (elbow - shoulder)
    view = tuple(-np.array(v) * 0.25 + np.array((0.0, -1.0, 0.05)))
    paths = []
    for bound in (False, True):
        key = char.data.shape_keys.key_blocks[char.musclerig_bound.key_name]
        key.mute = not bound
        for alpha in (1.0, 0.35):
            props = Props(scene)
            props.colour(biceps, MUSCLE_RED)
            props.colour(char, SKIN_TONE, alpha=alpha)
            path = os.path.join(out_dir, f".bind_sleeve_{len(paths)}.png")
            paths.append(props.render(path, centre=centre, size=0.42, view=view, resolution=(640, 480),
                                      samples=16))
    fig, axes = plt.subplots(2, 2, figsize=(12.8, 9.9), dpi=100)
    # paths: unbound opaque, unbound see-through, bound opaque, bound see-through (columns: unbound, bound)
    titles = ("unbound (the armature alone): the biceps pokes through", "unbound, the sleeve see-through",
              "bound (Ride): the sleeve rides over the biceps", "bound, the sleeve see-through")
    for ax, path, title in zip(axes.T.ravel(), paths, titles):
        ax.imshow(plt.imread(path))
        ax.set_title(title, fontsize=14)
        ax.axis("off")
        os.remove(path)
    fig.suptitle("An artist's mesh bound to the muscles: elbow flexed 130 degrees, biceps fully activated",
                 fontsize=15)
    fig.tight_layout()
    out = os.path.join(out_dir, "bind_sleeve.png")
    fig.savefig(out, facecolor="white")
    plt.close(fig)
    return out


def readme_arm(out_dir):
    """The README's picture: the arm shot (tools/demo_arm.py) at mid flexion."""
    import shutil
    import addon
    from tools import demo_arm
    addon.unregister()  # the shot registers the add-on for itself
    try:
        with tempfile.TemporaryDirectory() as tmp:
            shot = demo_arm.arm_shot(tmp, render_frames=(9,), resolution=(1200, 600), samples=32)
            out = os.path.join(out_dir, "readme_arm.png")
            shutil.copy(shot["pictures"][0], out)
    finally:
        addon.register()
    return out


quickstart.writes = tuple(f"quickstart_{i}.png" for i in range(1, 6))

FIGURES = {f.__name__: f for f in (parameters_curvature, parameters_elasticity, parameters_volume,
                                   parameters_activation, quickstart, rigs_rigify, skin_arm, contact_capsule,
                                   bind_sleeve, readme_arm)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", nargs="+", choices=sorted(FIGURES), help="make only these figures")
    p.add_argument("--out", default=os.path.join(ROOT, "docs", "images"))
    args = p.parse_args(argv)
    args.out = os.path.abspath(args.out)  # figures may run their guide's script from a scratch folder
    os.makedirs(args.out, exist_ok=True)
    import addon
    addon.register()
    for name in args.only or FIGURES:
        t0 = time.perf_counter()
        path = FIGURES[name](args.out)
        print(f"docs-images: {os.path.relpath(path, ROOT)} ({time.perf_counter() - t0:.1f} s)", flush=True)
    return 0


if __name__ == "__main__":
    from tools.render_kit import exit_with
    exit_with(main)
