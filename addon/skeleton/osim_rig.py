"""OpenSim armatures (bpy side): what MuscleRig saves on an armature imported from an OpenSim model
(`object.musclerig_osim`), and the "osim" stage of the frame pipeline, which poses its bones.

The model stays OpenSim's: its coordinates (radians, metres) are animatable properties of the
armature object, and each frame its bones are placed where musclerig.osim's kinematics puts the
bodies (one `body_frames` per armature per frame, couplers applied). The armature object's local
space is OpenSim's ground (Y up; the object is turned +90 degrees about X), in scene units.

The stage runs in `frame_change_pre`, before Blender evaluates the new frame: bones, bone meshes
and muscles are then evaluated by the depsgraph at the new pose, and the frame_change_post
pipeline (muscles, skin) sees it. At that moment the coordinate properties still hold the previous
frame's values (the animation system writes them during that evaluation), so the stage evaluates
the coordinates' F-Curves of the armature's action at the new frame (and subframe) itself; a
coordinate without an F-Curve keeps its stored value. NLA strips and drivers on the coordinates
are not evaluated by the stage (they would show one frame late).

Path points that move with the coordinates are empties on their bones, moved by the stage too:
a MovingPathPoint's empty to its functions' place in its body, a ConditionalPathPoint's empty,
while the point is inactive, to the previous active point's place, so that its segment has zero
length and the action line's length is OpenSim's path length.
"""

from __future__ import annotations

import math
import os
import re
import time
import traceback
from dataclasses import dataclass

import bpy
import numpy as np
from bpy.props import BoolProperty, CollectionProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, \
    StringProperty
from mathutils import Matrix, Vector

from musclerig import file_refs, osim

from .. import paths, status


class OsimRigError(Exception):
    """An OpenSim armature that cannot be posed, worded for the artist (names the armature and file)."""


# ---- saved settings -----------------------------------------------------------------------------

def _value_changed(self, context):
    """A coordinate moved in the panel (or by a script): the bones follow at once."""
    arm = self.id_data
    if _QUIET["depth"] or not isinstance(arm, bpy.types.Object):
        return
    s = arm.musclerig_osim
    if not s.is_model or s.error or status.stopped(arm.name) or status.is_running():
        return
    try:
        pose(arm, coordinate_values(arm))
    except (OsimRigError, osim.OsimError) as exc:
        from .. import pipeline
        pipeline.stop(arm, str(exc))
        return
    except Exception as exc:  # never into Blender
        traceback.print_exc()
        from .. import pipeline
        pipeline.stop(arm, f"OpenSim armature '{arm.name}': internal error while posing: {exc}")
        return
    schedule_refresh()


def _error_changed(self, context):
    if not self.error:
        status.resume(self.id_data.name)


MOTIONS = [("ROTATIONAL", "Rotational", "An angle (radians)"),
           ("TRANSLATIONAL", "Translational", "A distance (metres)"),
           ("COUPLED", "Coupled", "Follows other coordinates through a CoordinateCouplerConstraint")]


class MuscleRigOsimCoordinate(bpy.types.PropertyGroup):
    """One OpenSim coordinate (name = the coordinate's name)."""
    value: FloatProperty(name="Value", default=0.0, precision=4, step=1, soft_min=-math.pi, soft_max=math.pi,
                         update=_value_changed,
                         description="The coordinate's value in the model's units (radians for rotations, metres "
                                     "for translations); animatable. Not clamped to its range, as in OpenSim")
    default: FloatProperty(name="Default", precision=4, description="The model's default value")
    range_min: FloatProperty(name="Range Min", precision=4, description="The low end of the model's range (not "
                                                                          "enforced: OpenSim does not clamp)")
    range_max: FloatProperty(name="Range Max", precision=4, description="The high end of the model's range (not "
                                                                          "enforced: OpenSim does not clamp)")
    motion: EnumProperty(name="Motion", items=MOTIONS, default="ROTATIONAL", description="The coordinate's kind")
    locked: BoolProperty(name="Locked", description="Locked in the model (held at its value in OpenSim's "
                                                    "simulations)")
    joint: StringProperty(name="Joint", description="The joint the coordinate belongs to")


class MuscleRigOsimPoint(bpy.types.PropertyGroup):
    """A path point the stage moves each frame (a MovingPathPoint or a ConditionalPathPoint)."""
    muscle: StringProperty(name="Muscle", description="The OpenSim muscle the point belongs to")
    index: IntProperty(name="Index", description="The point's place in the muscle's path (from 0)")
    target: PointerProperty(name="Point", type=bpy.types.Object, description="The action-line empty that shows it")


class MuscleRigOsimNote(bpy.types.PropertyGroup):
    """A line of text (name)."""


# A path that may start with "//" (relative to the .blend); Blender 4.5 asks for it to be declared.
_RELATIVE_PATH = paths.relative_path_options()


_COLOUR_ITEMS: list = []  # kept alive for Blender (dynamic enum items)


def _colour_items(_self, _context):
    """The states the bellies' colour can show: osim_import.SHOWN_STATES, in its order."""
    if not _COLOUR_ITEMS:
        from ..io.osim_import import SHOWN_STATES
        _COLOUR_ITEMS.extend((k.upper(), v.label, f"The bellies' colour shows each muscle's {v.label.lower()} from the "
                              f"states or analysis file keyed on them ({v.low:g} to {v.high:g}"
                              f"{' of ' + v.of if v.of else ''})", i)
                             for i, (k, v) in enumerate(SHOWN_STATES.items()))
    return _COLOUR_ITEMS


def _colour_changed(self, _context):
    from ..io import osim_import
    arm = self.id_data
    if isinstance(arm, bpy.types.Object) and self.is_model:
        osim_import.show_state(arm, self.colour_by.lower())


class MuscleRigOsim(bpy.types.PropertyGroup):
    """An armature imported from an OpenSim model: its source, coordinates and moving path points."""
    is_model: BoolProperty(name="OpenSim Model", description="Posed from an OpenSim model's coordinates")
    source: StringProperty(name="Model File", subtype="FILE_PATH", options=_RELATIVE_PATH,
                           description="The .osim file the armature was imported from (read again when it changes)")
    model_name: StringProperty(name="Model", description="The model's name in the file")
    units_per_metre: FloatProperty(name="Units per Metre", default=1.0,
                                   description="Blender units per metre the bones were built in (the scene's unit "
                                               "scale at import)")
    coordinates: CollectionProperty(type=MuscleRigOsimCoordinate, description="The model's coordinates")
    coordinates_index: IntProperty(name="Active Coordinate")
    moved_points: CollectionProperty(type=MuscleRigOsimPoint,
                                     description="Path points moved by the coordinates (moving and conditional)")
    unsupported: CollectionProperty(type=MuscleRigOsimNote,
                                    description="What the model has that MuscleRig does not import")
    colour_by: EnumProperty(name="Colour By", items=_colour_items, default=0, update=_colour_changed,
                            description="What the bellies' colour shows (on bellies with the importer's materials)")
    error: StringProperty(name="Error", update=_error_changed,
                          description="Why the armature stopped following its coordinates (empty: running)")


CLASSES = (MuscleRigOsimCoordinate, MuscleRigOsimPoint, MuscleRigOsimNote, MuscleRigOsim)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Object.musclerig_osim = PointerProperty(type=MuscleRigOsim)


def unregister():
    del bpy.types.Object.musclerig_osim
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
    clear()


# ---- the model behind an armature ---------------------------------------------------------------

_MODELS: dict[str, tuple[float, osim.OsimModel]] = {}   # absolute path -> (mtime, parsed model)
_QUIET = {"depth": 0}


def clear() -> None:
    """Forgets the parsed models (a file was loaded): they are read again when needed."""
    _MODELS.clear()


def source_path(settings) -> str:
    return os.path.normpath(bpy.path.abspath(settings.source)) if settings.source else ""


def remember(path: str, model: osim.OsimModel) -> None:
    """Keeps a model just read (by the importer) so the first frame does not read it again."""
    try:
        _MODELS[os.path.normpath(os.path.abspath(path))] = (os.path.getmtime(path), model)
    except OSError:
        pass


def model_of(arm) -> osim.OsimModel:
    """The armature's OpenSim model, parsed once per file version (path and modification time)."""
    s = arm.musclerig_osim
    path = source_path(s)
    if not path:
        raise OsimRigError(f"OpenSim armature '{arm.name}': no model file is set (Model File in the OpenSim Model "
                           f"panel)")
    try:
        mtime = os.path.getmtime(path)
    except OSError:
        raise OsimRigError(f"OpenSim armature '{arm.name}': its model file '{path}' is missing; put it back or point "
                           f"Model File at it") from None
    hit = _MODELS.get(path)
    if hit is not None and hit[0] == mtime:
        return hit[1]
    try:  # a path from the .blend: a regular .osim file, never a pipe or device that would block
        file_refs.regular_file(path, (".osim",), f"OpenSim armature '{arm.name}': Model File")
    except file_refs.NotAFile as exc:
        raise OsimRigError(f"{exc}; point Model File at the model") from None
    try:
        model = osim.read_model(path)
    except osim.OsimError as exc:
        raise OsimRigError(f"OpenSim armature '{arm.name}': {exc}") from None
    _MODELS[path] = (mtime, model)
    return model


class quiet:
    """Coordinate edits inside do not pose the bones one by one (pose once after)."""

    def __enter__(self):
        _QUIET["depth"] += 1

    def __exit__(self, *exc):
        _QUIET["depth"] -= 1


# ---- the coordinates at a frame -----------------------------------------------------------------

_PATH = re.compile(r'^musclerig_osim\.coordinates\[(?:(\d+)|"((?:[^"\\]|\\.)*)")\]\.value$')
_PATHS: dict[str, tuple] = {}


def _parse(data_path: str):
    hit = _PATHS.get(data_path)
    if hit is None:
        m = _PATH.match(data_path)
        hit = _PATHS[data_path] = ((int(m.group(1)) if m.group(1) is not None else m.group(2)),) if m else (None,)
    return hit[0]


def coordinate_fcurves(arm) -> list:
    """The F-Curves of the armature's action (its own slot) that animate coordinate values."""
    from .. import compat
    return [fc for fc in compat.fcurves(arm) if fc.data_path.startswith("musclerig_osim.coordinates[")]


def coordinate_values(arm, frame: float | None = None) -> dict:
    """name -> value: each coordinate's F-Curve evaluated at `frame` when it has one (and frame is
    given), else its stored value."""
    s = arm.musclerig_osim
    coords = s.coordinates
    values = {c.name: c.value for c in coords}
    if frame is None:
        return values
    for fc in coordinate_fcurves(arm):
        if fc.mute or not len(fc.keyframe_points):
            continue
        key = _parse(fc.data_path)
        if key is None:
            continue
        k = key if isinstance(key, int) else coords.find(key)
        if 0 <= k < len(coords):
            values[coords[k].name] = fc.evaluate(frame)
    return values


# ---- posing ---------------------------------------------------------------------------------------



# Points of a wrapping path's surface stretch between its tangent points, in the action line.
WRAP_ARC = 16


def slot_polyline(model: osim.OsimModel, muscle: osim.Muscle, frames: dict, q: dict) -> np.ndarray:
    """A wrapping muscle's action-line points in ground (metres): its path's polyline (active points,
    tangent points, the surface path between them) padded to a fixed count, the unused slots on the
    insertion (zero-length segments), so the line's length is the path's length."""
    poly = osim.path_polyline(model, muscle, frames, q, WRAP_ARC)
    count = len(muscle.points) + len(muscle.wraps) * (WRAP_ARC + 2)
    if len(poly) > count:  # more wraps engaged than slots: should not happen; keep the ends
        poly = np.vstack([poly[:count - 1], poly[-1:]])
    return np.vstack([poly[:-1], np.repeat(poly[-1:], count - len(poly) + 1, axis=0)])


def point_places(model: osim.OsimModel, muscle: osim.Muscle, frames: dict, q: dict) -> list:
    """Where each of a muscle's path points is shown (see osim.shown_points), as (body, local [3] metres in
    that point's own body, active)."""
    out = []
    shown = osim.shown_points(model, muscle, q)
    for k, p in enumerate(muscle.points):
        X = frames[p.body]
        active = p.condition is None or p.condition[1] - osim.CONDITION_TOLERANCE <= q[p.condition[0]] <= \
            p.condition[2] + osim.CONDITION_TOLERANCE
        out.append((p.body, X[:3, :3].T @ (shown[k] - X[:3, 3]), active))
    return out


@dataclass
class Timing(status.StageTiming):
    """Where the stage's time went (ms): reading the coordinates, the kinematics, writing bones and points."""
    armatures: int = 0


LAST_TIMING = Timing()


def _scaled(X: np.ndarray, u: float) -> np.ndarray:
    Y = np.array(X, dtype=np.float64)
    Y[:3, 3] *= u
    return Y


def pose(arm, values: dict, timing: Timing | None = None, model: osim.OsimModel | None = None) -> dict:
    """Places the armature's bones at the bodies' frames for these coordinate values (others at
    their defaults) and moves its moving and conditional path points; returns body -> its frame
    in the armature's space (scene units). Raises OsimRigError naming what is missing."""
    t0 = time.perf_counter()
    model = model if model is not None else model_of(arm)
    s = arm.musclerig_osim
    u = s.units_per_metre or 1.0
    q = osim.resolve(model, {k: v for k, v in values.items() if k in model.coordinates})
    frames = osim.body_frames(model, q)
    t1 = time.perf_counter()
    bones = arm.pose.bones
    targets = {"ground": np.eye(4)}
    for body in model.bodies[1:]:
        pb = bones.get(body)
        if pb is None:
            raise OsimRigError(f"OpenSim armature '{arm.name}': bone '{body}' (the model's body) is missing; it was "
                               f"renamed or deleted: give it its name back or import the model again")
        T = _scaled(frames[body], u)
        targets[body] = T
        rest = np.array(pb.bone.matrix_local, dtype=np.float64)
        if pb.parent is None:
            basis = osim.rigid_inverse(rest) @ T
        else:
            parent_T = targets.get(pb.parent.name)
            if parent_T is None:
                raise OsimRigError(f"OpenSim armature '{arm.name}': bone '{body}' is parented to '{pb.parent.name}', "
                                   f"which is not a body of the model placed before it")
            basis = osim.rigid_inverse(rest) @ np.array(pb.parent.bone.matrix_local, dtype=np.float64) \
                @ osim.rigid_inverse(parent_T) @ T
        pb.matrix_basis = Matrix(basis.tolist())
    _move_points(arm, model, frames, q, targets, u)
    t2 = time.perf_counter()
    if timing is not None:
        timing.solve += 1000 * (t1 - t0)
        timing.write += 1000 * (t2 - t1)
    return targets


def _move_points(arm, model, frames, q, targets, u) -> None:
    s = arm.musclerig_osim
    if not len(s.moved_points):
        return
    muscles = {m.name: m for m in model.muscles}
    inverses = {}
    bones = arm.data.bones
    slots = {}
    for item in s.moved_points:
        m = muscles.get(item.muscle)
        if m is None or not -(len(m.points) + len(m.wraps) * (WRAP_ARC + 2)) < item.index < len(m.points):
            continue  # the model file changed: that point is no longer there
        t = item.target
        if t is None:
            raise OsimRigError(f"OpenSim armature '{arm.name}': the empty of muscle '{item.muscle}' point "
                               f"{item.index + 1} was deleted; import the model again")
        if t.parent != arm or t.parent_type != "BONE":
            raise OsimRigError(f"OpenSim armature '{arm.name}': '{t.name}' (muscle '{item.muscle}' point "
                               f"{item.index + 1}) is no longer parented to one of its bones")
        name = t.parent_bone
        inv = inverses.get(name)
        if inv is None:
            parent_T, bone = targets.get(name), bones.get(name)
            if parent_T is None or bone is None:
                raise OsimRigError(f"OpenSim armature '{arm.name}': '{t.name}' rides on bone '{name}', which is "
                                   f"not a body of the model")
            inv = inverses[name] = osim.rigid_inverse(parent_T)
            inv[1, 3] -= bone.length                                # Blender parents to the bone's tail
        if item.index < 0:  # a slot of a wrapping path's polyline
            if m.name not in slots:
                slots[m.name] = slot_polyline(model, m, frames, q)
            p = slots[m.name][-item.index] * u
        else:
            if m.name not in slots:
                slots[m.name] = osim.shown_points(model, m, q)
            p = slots[m.name][item.index] * u                            # armature space (ground)
        v = Vector(inv[:3, :3] @ p + inv[:3, 3])
        pinv = t.matrix_parent_inverse
        if pinv != _IDENTITY:
            v = pinv.inverted() @ v
        if (t.location - v).length_squared > 0.0:
            t.location = v


_IDENTITY = Matrix.Identity(4)


def pose_at(arm, frame: float, timing: Timing | None = None) -> dict:
    """Poses the armature at a scene (sub)frame: its coordinates' F-Curves evaluated there."""
    t0 = time.perf_counter()
    values = coordinate_values(arm, frame)
    if timing is not None:
        timing.read += 1000 * (time.perf_counter() - t0)
    return pose(arm, values, timing)


def osim_armatures(scene) -> list:
    return [o for o in scene.objects if o.type == "ARMATURE" and o.musclerig_osim.is_model]


class OsimStage:
    """The pipeline's pre-frame stage (pipeline.PRE_STAGES): OpenSim armatures posed at the new frame."""
    name = "osim"

    def objects(self, scene) -> list:
        return [o for o in osim_armatures(scene) if not o.musclerig_osim.error and not status.stopped(o.name)]

    def run(self, scene, depsgraph, on_error) -> Timing:
        global LAST_TIMING
        timing = Timing()
        frame = scene.frame_current + scene.frame_subframe
        for arm in self.objects(scene):
            try:
                pose_at(arm, frame, timing)
                timing.armatures += 1
            except (OsimRigError, osim.OsimError) as exc:
                on_error(arm, str(exc))
            except Exception as exc:  # a bug must not take Blender down
                traceback.print_exc()
                on_error(arm, f"OpenSim armature '{arm.name}': internal error while posing: {exc}")
        LAST_TIMING = timing
        return timing


# ---- after a slider moved: the muscles follow without a frame change --------------------------------

_REFRESH = {"pending": False}


def schedule_refresh() -> None:
    """Runs the frame pipeline (muscles, skin) once on the new pose, soon, from the event loop (a
    dragged slider sends many updates; they make one refresh)."""
    if _REFRESH["pending"] or bpy.app.background:
        return
    _REFRESH["pending"] = True
    bpy.app.timers.register(_refresh, first_interval=0.05)


def _refresh():
    _REFRESH["pending"] = False
    try:
        refresh_now(bpy.context)
    except Exception:  # a timer must not raise into Blender
        traceback.print_exc()
    return None


def refresh_now(context) -> None:
    """Runs the frame pipeline (muscles, skin) on the pose as it is now, without a frame change."""
    from .. import pipeline
    scene = context.scene
    if scene is None or status.is_suspended():
        return
    with status.running() as fresh:
        if fresh:
            pipeline.evaluate(scene, context.evaluated_depsgraph_get())
