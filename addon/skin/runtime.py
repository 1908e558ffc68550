"""A skin's native side while the file is open: its layout and native Skin, the frames its rays
ride on (the armature's bones, then its primitives and bone meshes), its muscles in the muscle
system, and what it was built from (when that changes it is built again)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import native, status, units
from ..muscle import drive
from ..muscle import runtime as muscle_runtime
from . import params, rig, sources


class SkinError(Exception):
    """A skin that cannot be built or run; the message names it and what to do."""


@dataclass
class SkinRuntime:
    key: str
    skin: object                 # musclerig_native.Skin
    layout: object               # drive.Layout: the armature, then primitives and bone meshes as free frames
    structure: tuple             # what it was built from (see structure())
    primitives: list             # metaball objects, in the native order
    natives: list                # their native Primitives
    element_signatures: list     # their elements as last read
    scratch: np.ndarray          # float32 [vertices, 3]
    mm: float
    extra: dict = field(default_factory=dict)


RUNTIME: dict = {}


def clear() -> None:
    """Every skin's and bound mesh's native side (a file loaded, an undo)."""
    from . import bound_stage
    RUNTIME.clear()
    bound_stage.changed()


def changed() -> None:
    """A skin's settings, a primitive's or a part's groups changed: every skin is rebuilt."""
    for name in list(RUNTIME):
        status.resume(name)
    RUNTIME.clear()


def structure(obj, scene) -> tuple:
    """What a skin is built from, cheap to compare every frame: its armature, its settings, the
    primitives, bone meshes and running muscles it uses (muscles by their system handles)."""
    s = obj.musclerig_skin
    arm = s.armature
    if arm is None:
        return ()
    muscles = []
    for m in sources.muscles_of(scene, arm):
        rt = muscle_runtime.RUNTIME.get(m.name)
        if rt is not None and not status.stopped(m.name):
            muscles.append((m.name, rt.handle))
    return (arm.name, params.signature(s), tuple(o.name for o in sources.primitives_of(scene, arm)),
            tuple(o.name for o in sources.bones_of(scene, arm)), tuple(muscles), units.mm_per_unit(scene))


def layout_for(obj, scene):
    """The native layout of a skin at its armature's rest pose."""
    s = obj.musclerig_skin
    arm = s.armature
    if arm is None:
        raise SkinError(f"skin '{obj.name}': it has no armature; choose the body it covers")
    mm = units.mm_per_unit(scene)
    try:
        rig_dict = rig.skin_rig(arm, mm)
        O, R = rig.rest_frames(arm, mm)
        p = params.to_native(s, mm)
        p.validate(f"skin '{obj.name}'")
        return native.native.build_skin_layout(rig_dict, O, R, p)
    except rig.RigError as exc:
        raise SkinError(str(exc)) from None
    except native.native.MuscleRigError as exc:
        raise SkinError(f"skin '{obj.name}': {exc}") from None


def mesh_matches(obj, layout) -> bool:
    me = obj.data
    return len(me.vertices) == layout.vertex_count and len(me.polygons) == len(layout.faces)


def build(obj, scene) -> SkinRuntime:
    s = obj.musclerig_skin
    arm = s.armature
    mm = units.mm_per_unit(scene)
    layout = layout_for(obj, scene)
    if not mesh_matches(obj, layout):
        raise SkinError(f"skin '{obj.name}': its mesh does not match its settings (changed since it was made); "
                        f"press Rebuild Skin")
    prims = sources.primitives_of(scene, arm)
    bones = sources.bones_of(scene, arm)
    lay = drive.Layout([arm], {arm.name: len(arm.pose.bones)}, prims + bones)
    joints = rig.bone_joints(arm)
    N = native.native
    try:
        natives = [sources.native_primitive(p, arm, lay.free_frame(p.name), mm, s.threshold, joints) for p in prims]
        skin = N.Skin(obj.name, layout, natives)
        for b in bones:
            V, F = sources.bone_mesh(b, mm)
            skin.add_rigid_source(b.name, sources.groups_of(b, arm, joints), lay.free_frame(b.name), V, F)
        system = muscle_runtime.system()
        for m in sources.muscles_of(scene, arm):
            rt = muscle_runtime.RUNTIME.get(m.name)
            if rt is None or status.stopped(m.name):
                continue
            skin.add_muscle(m.name, sources.groups_of(m, arm, joints), system, rt.handle)
        skin.validate(len(arm.pose.bones) + len(prims) + len(bones))
    except sources.SourceError as exc:
        raise SkinError(f"skin '{obj.name}': {exc}") from None
    except N.MuscleRigError as exc:
        message = str(exc)
        raise SkinError(message if message.startswith("skin '") else f"skin '{obj.name}': {message}") from None
    return SkinRuntime(obj.name, skin, lay, structure(obj, scene), prims, natives,
                       [sources.element_signature(p) for p in prims],
                       np.empty((layout.vertex_count, 3), dtype=np.float32), mm)


def runtime_for(obj, scene) -> SkinRuntime:
    rt = RUNTIME.get(obj.name)
    now = structure(obj, scene)
    if rt is not None and rt.structure == now:
        return rt
    RUNTIME.pop(obj.name, None)
    rt = build(obj, scene)
    RUNTIME[obj.name] = rt
    return rt


def refresh_primitives(rt: SkinRuntime, obj) -> None:
    """Elements edited since the last frame (the artist dragged one): new shapes natively."""
    now = [sources.element_signature(p) for p in rt.primitives]
    if now == rt.element_signatures:
        return
    s = obj.musclerig_skin
    arm = s.armature
    joints = rig.bone_joints(arm)
    try:
        natives = [sources.native_primitive(p, arm, rt.layout.free_frame(p.name), rt.mm, s.threshold, joints)
                   for p in rt.primitives]
        rt.skin.set_primitives(natives)
        rt.natives = natives
    except sources.SourceError as exc:
        raise SkinError(f"skin '{obj.name}': {exc}") from None
    except native.native.MuscleRigError as exc:
        raise SkinError(f"skin '{obj.name}': {exc}") from None
    rt.element_signatures = now
