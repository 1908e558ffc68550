"""MuscleRig's Blender side from any Python: a stable way to reach the add-on and to load it.

In Blender the add-on's package is named by where it is installed (`bl_ext.user_default.musclerig`
for an extension, `addon` in a source checkout), so scripts reach it through this module instead:

    from musclerig.blender import addon
    mr = addon()                       # the registered add-on package
    mr.skeleton.armature.set_dofs(bpy.data.objects["BODY"], {"r_elbow_flexion": 1.2})

`load_addon()` registers one when none is (Python with the `bpy` module, e.g. the command-line
bake): the MuscleRig extension installed in this Blender's user repositories if there is one, else
the copy installed with this package (`musclerig/addon`, made from the same sources).
Importing this module needs no bpy; calling its functions does.
"""

from __future__ import annotations

import importlib
import os
import sys


class AddonMissing(RuntimeError):
    """The MuscleRig add-on is not registered (and, for load_addon, could not be loaded)."""


def registered():
    """The registered MuscleRig add-on package, or None."""
    for module in list(sys.modules.values()):
        if getattr(module, "MUSCLERIG_ADDON", False) is True and getattr(module, "is_registered", lambda: False)():
            return module
    return None


def addon():
    """The registered MuscleRig add-on package (whatever its module name)."""
    module = registered()
    if module is None:
        raise AddonMissing("the MuscleRig add-on is not enabled: enable it in Preferences > Add-ons (or "
                           "Get Extensions), or call musclerig.blender.load_addon() in a bpy script")
    return module


def installed_extension() -> str:
    """The module name of a MuscleRig extension installed in this Blender's user repositories
    (`bl_ext.<repository>.musclerig`), or ""."""
    import addon_utils
    for module in addon_utils.modules(refresh=True):
        name = module.__name__
        if name.startswith("bl_ext.") and name.endswith(".musclerig"):
            return name
    return ""


def load_addon():
    """The registered add-on; when none is, enables the MuscleRig extension installed in this
    Blender if there is one, else registers the copy installed with this package."""
    module = registered()
    if module is not None:
        return module
    extension = installed_extension()
    if extension:
        import addon_utils
        addon_utils.enable(extension, default_set=False)
        module = registered()
        if module is not None:
            return module
    try:
        module = importlib.import_module("musclerig.addon")
    except ImportError as exc:
        raise AddonMissing(f"no MuscleRig add-on to load: this musclerig package has no add-on copy "
                           f"({exc}); reinstall it (`make setup` in a checkout)") from exc
    module.register()
    return module


def addon_folder() -> str:
    """The folder of the add-on copy installed with this package."""
    return os.path.join(os.path.dirname(os.path.abspath(__file__)), "addon")


def bake_file(blend: str, frames: str = "", objects=(), export: str = "", out_dir: str = "", pack: bool = False,
              log=print) -> int:
    """`musclerig bake`: opens SHOT.blend in the bpy module, bakes its muscles, saves it (Blender keeps
    the previous version as SHOT.blend1) and optionally exports a cache. Returns the exit code: 0 all
    baked, 1 some muscle failed (named; the others are baked and saved), 2 bad input."""
    blend = os.path.abspath(blend)
    if not os.path.isfile(blend):
        log(f"musclerig bake: error: {blend}: no such file")
        return 2
    try:
        import bpy
    except ImportError as exc:
        log(f"musclerig bake: error: the bpy module is missing ({exc}); `make setup` installs it")
        return 2
    try:
        bpy.ops.wm.open_mainfile(filepath=blend, load_ui=False)
    except RuntimeError as exc:
        log(f"musclerig bake: error: {blend}: not a .blend Blender can open ({exc})")
        return 2
    try:
        mr = load_addon()
    except AddonMissing as exc:
        log(f"musclerig bake: error: {exc}")
        return 2
    from importlib import import_module
    shot = import_module(mr.__name__ + ".io.shot")
    MuscleError = import_module(mr.__name__ + ".muscle.runtime").MuscleError
    scene = bpy.context.scene
    try:
        span = shot.parse_frames(frames) if frames else None
        muscles = shot.shot_muscles(scene, list(objects))
        names = ", ".join(o.name for o in muscles)
        first, last = span or (scene.frame_start, scene.frame_end)
        log(f"musclerig bake: {os.path.basename(blend)}: {len(muscles)} muscle(s) ({names}), frames {first}-{last}")

        def progress(i, n):
            if i == n or i == 1 or i % max(1, n // 10) == 0:
                log(f"musclerig bake: frame {first + i - 1} ({i}/{n})")

        report = shot.bake_shot(scene, muscles, span, export, out_dir, pack, progress=progress)
    except MuscleError as exc:
        log(f"musclerig bake: error: {exc}")
        return 2
    bpy.ops.wm.save_mainfile()
    for path in report.bake_files:
        log(f"musclerig bake: wrote {path}")
    for name in report.packed:
        log(f"musclerig bake: packed the bake of '{name}' into the .blend")
    if report.export:
        log(f"musclerig bake: wrote {report.export} ({len(report.exported)} objects)")
    for name, why in report.skipped.items():
        log(f"musclerig bake: not exported: '{name}': {why}")
    log(f"musclerig bake: saved {blend}")
    for name, message in report.failed.items():
        log(f"musclerig bake: error: {message}")
    if report.failed:
        log(f"musclerig bake: {len(report.failed)} muscle(s) failed: {', '.join(sorted(report.failed))}; "
            f"the other {len(report.baked)} are baked")
        return 1
    return 0
