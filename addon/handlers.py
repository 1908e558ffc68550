"""Application handlers: persistent, registered and removed symmetrically, re-entrancy guarded.

`frame_change_pre` runs the pre-frame stages (OpenSim armatures posed at the new frame, before
Blender evaluates it; also while a bake suspends live evaluation, since a bake must see the
pose); `frame_change_post` runs the frame pipeline (pipeline.py); `load_post` and undo/redo drop the
runtime state, which is rebuilt from saved data; `depsgraph_update_post` notices muscles entering
Edit Mode; `render_init` warns about dynamic muscles a render would show without their history.
"""

from __future__ import annotations

import bpy
from bpy.app.handlers import persistent

from . import pipeline, status
from .muscle import binding, migrate, runtime
from .skeleton import osim_rig
from .skeleton import properties as skeleton_properties
from .skin import runtime as skin_runtime


@persistent
def musclerig_frame_change_pre(scene, depsgraph=None):
    # Not skipped while suspended: a bake sets frames itself and must see the bones posed.
    with status.running() as fresh:
        if fresh:
            pipeline.evaluate_pre(scene, depsgraph)


@persistent
def musclerig_frame_change_post(scene, depsgraph=None):
    if status.is_suspended():
        return
    with status.running() as fresh:
        if fresh:
            pipeline.evaluate(scene, depsgraph)


@persistent
def musclerig_load_post(*_args):
    runtime.clear()
    skin_runtime.clear()
    osim_rig.clear()
    for obj in bpy.data.objects:  # errors are re-checked in the file as loaded
        if obj.type == "MESH" and obj.musclerig_muscle.error:
            obj.musclerig_muscle.error = ""
        if obj.type == "MESH" and obj.musclerig_skin.error:
            obj.musclerig_skin.error = ""
        if obj.type == "MESH" and obj.musclerig_bound.error:
            obj.musclerig_bound.error = ""
        if obj.type == "ARMATURE" and obj.musclerig_osim.error:
            obj.musclerig_osim.error = ""
    for scene in bpy.data.scenes:
        for message in migrate.upgrade_scene(scene):
            print(f"MuscleRig: {message}")
        for message in migrate.keyed_set_up(scene):
            print(f"MuscleRig: warning: {message}")
    skeleton_properties.BONE_NAMES.clear()
    for data in bpy.data.armatures:  # renames from here on are recognised
        skeleton_properties.remember_bones(data)


@persistent
def musclerig_undo_post(*_args):
    runtime.clear()
    skin_runtime.clear()


@persistent
def musclerig_depsgraph_update_post(scene, depsgraph=None):
    """A muscle entering Edit Mode: its vertices are remembered, so edits made there are found."""
    if depsgraph is None or status.is_running():
        return
    rigs = []
    for update in depsgraph.updates:
        obj = getattr(update.id, "original", None)
        if isinstance(obj, bpy.types.Object) and obj.type == "MESH" and obj.mode == "EDIT" \
                and obj.musclerig_muscle.enabled:
            runtime.note_edit_mode(obj)
        elif isinstance(obj, bpy.types.Armature):
            rigs.append(obj)
        elif isinstance(obj, bpy.types.Object) and obj.type == "ARMATURE":
            skeleton_properties.remember_bones(obj.data)  # so that a later rename is recognised
    if rigs:
        with status.running():
            rigs_changed(rigs)


def rigs_changed(datas) -> None:
    """Armature data changed (bones edited, renamed, a scale applied): MuscleRig's data follows."""
    for data in datas:
        renamed = skeleton_properties.follow_renames(data)
        if renamed and (len(data.musclerig.joint_map) or len(data.musclerig.dofs)):
            print(f"MuscleRig: armature '{data.name}': the BODY joint map follows the renamed bones "
                  + ", ".join(f"'{a}' -> '{b}'" for a, b in renamed))
    for arm in [o for o in bpy.data.objects if o.type == "ARMATURE" and o.data in datas and o.mode != "EDIT"]:
        if arm.data.name in runtime.BONE_LENGTHS:
            k = binding.applied_scale(arm)
            if k == 0.0:
                names = [o.name for o in bpy.data.objects if o.type == "MESH"
                         and o.musclerig_muscle.armature == arm and o.musclerig_muscle.bound_vertices]
                if names:
                    print(f"MuscleRig: warning: armature '{arm.name}': its bones changed length unevenly (a "
                          f"non-uniform scale applied?), so its muscles ({', '.join(names)}) no longer fit the rig "
                          f"they were bound on: undo it, or put the rig in its rest pose and Rebind each of them")
            elif k != 1.0:
                carried, lost = binding.follow_applied_scale(arm, k)
                if carried:
                    print(f"MuscleRig: armature '{arm.name}': its scale was applied (its bones {k:.4g} times "
                          f"longer, the rig the same size): its muscles follow it ({', '.join(carried)})")
                if lost:
                    print(f"MuscleRig: warning: armature '{arm.name}': its scale was applied, and muscles "
                          f"{', '.join(lost)} had not run since the file was loaded, so their points are not "
                          f"where they were on their bones: undo the Apply Scale, play a frame, then apply it "
                          f"again (or make those muscles again)")


@persistent
def musclerig_render_init(scene, *_args):
    for message in render_warnings(scene):
        print(f"MuscleRig: warning: {message}")


def render_warnings(scene) -> list[str]:
    """Dynamic muscles a render would show without the motion before each frame."""
    out = []
    for obj in runtime.muscle_objects(scene):
        s = obj.musclerig_muscle
        if s.mode != "DYNAMIC" or s.error:
            continue
        if not s.baked:
            out.append(f"muscle '{obj.name}' is dynamic and not baked: frames rendered out of order, in chunks or on "
                       f"a farm show it without the motion before them; bake it (MuscleRig > Bake) or switch it to "
                       f"Quasi-Static")
        elif s.bake_start > scene.frame_start or s.bake_end < scene.frame_end:
            out.append(f"muscle '{obj.name}' is baked for frames {s.bake_start}-{s.bake_end} only; the render runs "
                       f"{scene.frame_start}-{scene.frame_end}: bake the whole range")
    return out


# ---- the file says when its muscles are not live ---------------------------------------------------------
# A .blend opened (or rendered) where MuscleRig is not enabled shows its muscles, skins and bound meshes
# frozen in the shapes last written. The file carries a text "MuscleRig README" that says so (Text
# Editor, Outliner > Blender File) and, registered as a module, warns where Python may run (a farm's
# `blender -b -y`, or Allow Execution): in the console on load, in every render's log, and in the 3D
# viewport. Where MuscleRig runs it stays silent. Written when the file is saved and when MuscleRig
# is disabled (docs/muscles-in-blender.md, "When MuscleRig is not running").

README = "MuscleRig README"
README_MARK = "# MuscleRig: this text is written by MuscleRig"

_README_CODE = '''
import bpy

MESSAGE = {message!r}


def _live():
    return any(getattr(h, "__name__", "") == "musclerig_frame_change_post"
               for h in bpy.app.handlers.frame_change_post)


def musclerig_readme_render_init(*_args):
    if not _live() and {name!r} in bpy.data.texts:
        print("MuscleRig: warning: " + MESSAGE)


def _draw():
    if _live() or {name!r} not in bpy.data.texts:
        return
    import blf
    region = bpy.context.region
    blf.size(0, 15)
    blf.color(0, 1.0, 0.45, 0.25, 1.0)
    blf.position(0, 24, region.height - 72, 0)
    blf.draw(0, "MuscleRig is not running: the muscles are frozen (see the text {name})")


def uninstall():
    """Removes this text's handler (also at a bpy-module script's exit, which it would otherwise block)."""
    handlers = bpy.app.handlers.render_init
    for h in list(handlers):
        if getattr(h, "__name__", "") == "musclerig_readme_render_init":
            handlers.remove(h)


def install():
    uninstall()
    bpy.app.handlers.render_init.append(musclerig_readme_render_init)
    if bpy.app.module:
        import atexit
        atexit.register(uninstall)
    if not bpy.app.background:
        ns = bpy.app.driver_namespace
        old = ns.pop("musclerig_readme_draw", None)
        if old is not None:
            try:
                bpy.types.SpaceView3D.draw_handler_remove(old, "WINDOW")
            except (ValueError, RuntimeError):
                pass
        ns["musclerig_readme_draw"] = bpy.types.SpaceView3D.draw_handler_add(_draw, (), "WINDOW", "POST_PIXEL")
    if not _live():
        print("MuscleRig: warning: " + MESSAGE)


install()
'''


def live_objects() -> dict:
    """What MuscleRig keeps live in this file: {'muscles': [...], 'skins': [...], 'bound meshes': [...]}."""
    out = {"muscles": [], "skins": [], "bound meshes": []}
    for obj in bpy.data.objects:
        if obj.type != "MESH":
            continue
        if obj.musclerig_muscle.enabled:
            out["muscles"].append(obj.name)
        if obj.musclerig_skin.enabled:
            out["skins"].append(obj.name)
        if obj.musclerig_bound.enabled:
            out["bound meshes"].append(obj.name)
    return out


def not_live_message(found: dict, frame: int) -> str:
    what = "; ".join(f"{k}: {', '.join(v[:8])}{' and %d more' % (len(v) - 8) if len(v) > 8 else ''}"
                     for k, v in found.items() if v)
    return (f"this file's muscles are simulated by the MuscleRig extension, which is not running here ({what}): they "
            f"do not follow their rigs and show the shapes last written (frame {frame}), centimetres off on other "
            f"frames, in the viewport and in renders. Enable MuscleRig, or render a copy made by Swap to Cache "
            f"(MuscleRig > Pipeline), which needs no MuscleRig")


def write_readme(frame: int | None = None) -> str:
    """Writes (or removes, when nothing is live) the file's "MuscleRig README" text; returns its message."""
    found = live_objects()
    text = bpy.data.texts.get(README)
    ours = text is not None and text.as_string().startswith('"""' + README)
    if not any(found.values()):
        if ours:
            bpy.data.texts.remove(text)
        return ""
    if frame is None:
        frame = bpy.context.scene.frame_current if bpy.context.scene is not None else 0
    message = not_live_message(found, frame)
    if text is None:
        text = bpy.data.texts.new(README)
    elif not ours:
        return message  # the artist's own text of that name: left alone
    text.clear()
    text.write(f'"""{README}\n\n{message[0].upper() + message[1:]}.\n\nWhere Python may run (Allow Execution, or blender -y), this text says so on\n'
               f'loading, in every render\'s log and in the 3D viewport; where MuscleRig runs it is silent.\n"""\n'
               f"{README_MARK}; edits are replaced when the file is saved.\n" + _README_CODE.format(
                   message=message, name=README))
    text.use_module = True
    return message


@persistent
def musclerig_save_pre(*_args):
    try:
        write_readme()
    except Exception as exc:  # never stop a save
        print(f"MuscleRig: the text '{README}' could not be written ({exc})")


HANDLERS = (
    (bpy.app.handlers.frame_change_pre, musclerig_frame_change_pre),
    (bpy.app.handlers.frame_change_post, musclerig_frame_change_post),
    (bpy.app.handlers.load_post, musclerig_load_post),
    (bpy.app.handlers.undo_post, musclerig_undo_post),
    (bpy.app.handlers.redo_post, musclerig_undo_post),
    (bpy.app.handlers.depsgraph_update_post, musclerig_depsgraph_update_post),
    (bpy.app.handlers.render_init, musclerig_render_init),
    (bpy.app.handlers.save_pre, musclerig_save_pre),
)


def _remove_by_name(handler_list, name: str) -> None:
    # After Reload Scripts the function objects are new: match by module and name, not identity.
    for h in list(handler_list):
        if getattr(h, "__name__", "") == name and getattr(h, "__module__", "").endswith("handlers"):
            handler_list.remove(h)


def register():
    for handler_list, fn in HANDLERS:
        _remove_by_name(handler_list, fn.__name__)
        handler_list.append(fn)
    try:  # the open file's armatures: renames from here on are recognised
        for data in bpy.data.armatures:
            skeleton_properties.remember_bones(data)
    except AttributeError:  # registering at start-up: no file data yet (load_post does it)
        pass


def unregister():
    for handler_list, fn in HANDLERS:
        _remove_by_name(handler_list, fn.__name__)
    runtime.clear()
    skin_runtime.clear()
    try:
        message = write_readme()
    except Exception as exc:  # restricted data (Blender quitting), or a file without MuscleRig's properties
        print(f"MuscleRig: the 'MuscleRig README' text could not be written ({exc}); a file saved now does not "
              f"say its muscles are not live")
        message = ""
    if message:  # disabled with live muscles in the file: they freeze, and the file says so from now on
        try:  # says it in the console, and in renders and the viewport from now on
            exec(compile(bpy.data.texts[README].as_string(), README, "exec"), {"__name__": README})
        except Exception as exc:
            print(f"MuscleRig: warning: {message} (the text '{README}' could not mark the file: {exc})")
