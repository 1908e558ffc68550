"""Rendering helpers shared by the demo (`make demo`) and the docs' pictures (`make docs-images`):
an empty scene, plain materials, meshes from arrays, a studio (camera, three-point lights, Cycles
on the CPU with denoising), bones drawn as sticks (armatures do not render) and contact sheets.
Run in background Blender (bpy)."""

from __future__ import annotations

import math
import sys


def use_nodes(id_data) -> None:
    """A material's or world's node tree on: Blender 4.x makes one on use_nodes; 5.x always has one (use_nodes
    deprecated there)."""
    import bpy
    if bpy.app.version < (5, 0, 0):
        id_data.use_nodes = True


def stick_mesh(obj, radius=0.018):
    """A renderable stick figure: a tapered octahedron per bone and a small diamond per joint,
    skinned rigidly to the armature."""
    import bpy
    from mathutils import Vector
    verts, faces, groups = [], [], []
    for bone in obj.data.bones:
        head, tail = bone.head_local, bone.tail_local
        axis = tail - head
        length = axis.length
        if length < 1e-6:
            continue
        y = axis.normalized()
        x = bone.matrix_local.to_3x3() @ Vector((1, 0, 0))
        z = y.cross(x)
        r = min(radius, 0.25 * length)
        base = len(verts)
        mid = head + y * (0.2 * length)
        verts += [head, mid + x * r, mid + z * r, mid - x * r, mid - z * r, tail]
        faces += [(base, base + 1 + i, base + 1 + (i + 1) % 4) for i in range(4)]
        faces += [(base + 5, base + 1 + (i + 1) % 4, base + 1 + i) for i in range(4)]
        groups.append((bone.name, range(base, base + 6)))
    mesh = bpy.data.meshes.new("BODY sticks")
    mesh.from_pydata([tuple(v) for v in verts], [], faces)
    mesh.update()
    sticks = bpy.data.objects.new("BODY sticks", mesh)
    bpy.context.collection.objects.link(sticks)
    sticks.parent = obj
    for name, idx in groups:
        vg = sticks.vertex_groups.new(name=name)
        vg.add(list(idx), 1.0, "REPLACE")
    mod = sticks.modifiers.new("Armature", "ARMATURE")
    mod.object = obj
    mat = bpy.data.materials.new("bone")
    mat.diffuse_color = (0.9, 0.85, 0.75, 1.0)
    use_nodes(mat)
    mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (0.9, 0.85, 0.75, 1.0)
    mesh.materials.append(mat)
    return sticks


def empty_scene():
    import bpy
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bpy.context.scene


def material(name, color, roughness=0.45):
    import bpy
    mat = bpy.data.materials.new(name)
    mat.diffuse_color = color
    use_nodes(mat)
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = color
    bsdf.inputs["Roughness"].default_value = roughness
    return mat


def mesh_object(name, vertices, faces, color, smooth=True):
    import bpy
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(map(float, v)) for v in vertices], [], [tuple(map(int, f)) for f in faces])
    mesh.update()
    if smooth:
        mesh.shade_smooth()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    mesh.materials.append(material(name, color))
    return obj


def studio(scene, centre, size, resolution=(1280, 480), view=(0.0, -1.0, 0.25), samples=24, lens=None):
    """A camera looking at `centre` from direction `view` (framing `size`, world units), three-point
    lights, a soft grey world, Cycles on the CPU with denoising."""
    import bpy
    from mathutils import Vector
    centre, view = Vector(centre), Vector(view).normalized()
    cam_data = bpy.data.cameras.new("Camera")
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    if lens is None:
        cam_data.type = "ORTHO"
        cam_data.ortho_scale = size
        cam.location = centre + view * (3 * size)
    else:
        cam_data.lens = lens
        cam.location = centre + view * size
    cam_data.clip_end = 100 * size
    cam.rotation_euler = (-view).to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam
    for name, energy, direction in (("Key", 4.0, (-0.6, -1.0, 0.8)), ("Fill", 1.2, (1.0, -0.6, 0.2)),
                                    ("Rim", 3.0, (0.2, 1.0, 0.6))):
        light = bpy.data.objects.new(name, bpy.data.lights.new(name, "SUN"))
        light.data.energy = energy
        light.data.angle = math.radians(8)
        light.rotation_euler = (-Vector(direction)).to_track_quat("-Z", "Y").to_euler()
        scene.collection.objects.link(light)
    world = bpy.data.worlds.new("World")
    use_nodes(world)
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.55, 0.57, 0.6, 1)
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.6
    scene.world = world
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_denoising = True
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.render.image_settings.file_format = "PNG"
    scene.view_settings.view_transform = "Standard"  # the materials' colours as given


def render(scene, path):
    import bpy
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    return path


def contact_sheet(images: list[tuple[str, str]], out_path: str, columns: int = 3, width: float = 16.0,
                  title: str = "") -> str:
    """A grid of (png path, caption) as one PNG (matplotlib)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = max(1, math.ceil(len(images) / columns))
    first = plt.imread(images[0][0])
    aspect = first.shape[0] / first.shape[1]
    fig, axes = plt.subplots(rows, columns, figsize=(width, width / columns * aspect * rows * 1.12 + 0.6),
                             squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, (path, caption) in zip(axes.flat, images):
        ax.imshow(plt.imread(path))
        ax.set_title(caption, fontsize=11)
    if title:
        fig.suptitle(title, fontsize=15, weight="bold")
    fig.tight_layout()
    fig.savefig(out_path, dpi=100, facecolor="white")
    plt.close(fig)
    return out_path


def exit_with(fn) -> None:
    """Runs fn() (returning an exit code) and exits with it; if it raises, its traceback is printed
    and the exit status is 1. The process ends by itself: MuscleRig unregisters itself at exit, so
    the bpy module shuts Blender down (addon/__init__.py, _at_exit)."""
    sys.exit(fn())
