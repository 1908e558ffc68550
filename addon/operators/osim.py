"""File > Import > OpenSim Model (.osim) and OpenSim Motion (.mot/.sto); the OpenSim panel's buttons.
Thin: the work is in io/osim_import.py and skeleton/osim_rig.py."""

import os
import time

import bpy
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from .. import native, status
from ..io import osim_import
from ..skeleton import osim_rig


def _report_warnings(op, warnings, limit: int = 12) -> None:
    for w in warnings[:limit]:
        op.report({"WARNING"}, w)
    if len(warnings) > limit:
        op.report({"WARNING"}, f"... and {len(warnings) - limit} more warning(s) (see the system console)")
    for w in warnings:
        print(f"MuscleRig: warning: {w}")


class MUSCLERIG_OT_import_osim(bpy.types.Operator, ImportHelper):
    """Import an OpenSim model: an armature posed by its coordinates, its bone meshes, and a
    simulated muscle per OpenSim muscle"""

    bl_idname = "musclerig.import_osim"
    bl_label = "Import OpenSim Model (.osim)"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".osim"
    filter_glob: StringProperty(default="*.osim", options={"HIDDEN"})
    import_meshes: BoolProperty(name="Bone Meshes", default=True,
                                description="Import each body's meshes (.vtp), parented to its bone")
    import_muscles: BoolProperty(name="Muscles", default=True,
                                 description="Make a quasi-static MuscleRig muscle for each OpenSim muscle")
    specific_tension: FloatProperty(
        name="Specific Tension (MPa)", default=osim_import.SPECIFIC_TENSION_MPA, min=0.01, soft_min=0.1,
        soft_max=1.0, precision=3,
        description="Force per unit of physiological cross-section: a muscle's rest volume is its max isometric "
                    "force / this x its optimal fibre length. Published values for human muscle are about "
                    "0.25-0.6 MPa")

    contact_thickness: FloatProperty(
        name="Bone Contact (mm)", default=osim_import.CONTACT_THICKNESS_MM, min=0.0, soft_max=5.0, precision=2,
        description="Each muscle's Contact Thickness against the bone meshes, which are colliders: the bellies are "
                    "kept this far outside the bones as the model moves (0: no contact). Muscles do not collide with "
                    "each other (Against Other Muscles off)")

    @classmethod
    def poll(cls, context):
        return native.poll_object_mode(cls, context)

    def execute(self, context):
        t0 = time.perf_counter()
        notes = []
        try:
            arm, warnings = osim_import.import_model(context, self.filepath, self.specific_tension,
                                                     self.import_meshes, self.import_muscles,
                                                     contact_thickness=self.contact_thickness, belly_notes=notes)
        except osim_import.OsimImportError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        _report_warnings(self, warnings)
        for note in notes:  # bellies not quite clear of the bones at rest: the console only
            print(f"MuscleRig: note: belly {note}")
        n = sum(1 for o in context.scene.objects if o.type == "MESH" and o.musclerig_muscle.armature == arm)
        self.report({"INFO"}, f"imported {bpy.path.basename(self.filepath)}: {len(arm.data.bones)} bones, "
                              f"{len(arm.musclerig_osim.coordinates)} coordinates, {n} muscles "
                              f"in {time.perf_counter() - t0:.1f} s")
        return {"FINISHED"}




class OsimOperator:
    """An operator on the active OpenSim armature (or an object on it)."""
    missing = "the active object is not (on) an OpenSim armature"  # the poll's message without one

    @classmethod
    def poll(cls, context):
        if osim_import.osim_armature_of(context.active_object) is None:
            cls.poll_message_set(cls.missing)
            return False
        return True


class OntoOsimArmature(OsimOperator):
    """An import onto the active OpenSim armature (a file keyed or shown on it), in Object or Pose Mode."""
    missing = "make an OpenSim armature (File > Import > OpenSim Model) the active object"

    @classmethod
    def poll(cls, context):
        return super().poll(context) and context.mode in ("OBJECT", "POSE")


class MUSCLERIG_OT_import_osim_motion(OntoOsimArmature, bpy.types.Operator, ImportHelper):
    """Key the active OpenSim armature's coordinates from an OpenSim motion (.mot or .sto)"""

    bl_idname = "musclerig.import_osim_motion"
    bl_label = "Import OpenSim Motion (.mot/.sto)"
    bl_options = {"REGISTER", "UNDO"}

    filter_glob: StringProperty(default="*.mot;*.sto", options={"HIDDEN"})
    start_frame: IntProperty(name="Start Frame", default=1,
                             description="The scene frame the motion's first row is keyed at")
    set_frame_range: BoolProperty(name="Set Frame Range", default=True,
                                  description="Make the scene's frame range the motion's frames")


    def invoke(self, context, event):
        self.start_frame = context.scene.frame_start
        return ImportHelper.invoke(self, context, event)

    def execute(self, context):
        arm = osim_import.osim_armature_of(context.active_object)
        try:
            keyed, warnings = osim_import.import_motion(context, arm, self.filepath, self.start_frame,
                                                        self.set_frame_range)
        except osim_import.OsimImportError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        _report_warnings(self, warnings)
        context.scene.frame_set(context.scene.frame_current)  # muscles and skin at the new pose
        n_states = sum(1 for k in keyed if "/" in k)
        what = f"{len(keyed) - n_states} coordinates" + (f" and {n_states} muscle states" if n_states else "")
        self.report({"INFO"}, f"keyed {what} of '{arm.name}' from {os.path.basename(self.filepath)}")
        return {"FINISHED"}


class MUSCLERIG_OT_import_osim_markers(OntoOsimArmature, bpy.types.Operator, ImportHelper):
    """Show an experimental marker file (.trc) as animated empties beside the active OpenSim model, on the clock
    of the motion keyed on it"""

    bl_idname = "musclerig.import_osim_markers"
    bl_label = "Import OpenSim Markers (.trc)"
    bl_options = {"REGISTER", "UNDO"}

    filter_glob: StringProperty(default="*.trc", options={"HIDDEN"})


    def execute(self, context):
        arm = osim_import.osim_armature_of(context.active_object)
        try:
            made, warnings = osim_import.import_markers(context, arm, self.filepath)
        except osim_import.OsimImportError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        _report_warnings(self, warnings)
        self.report({"INFO"}, f"{len(made)} markers of {os.path.basename(self.filepath)} beside '{arm.name}'")
        return {"FINISHED"}




class MUSCLERIG_OT_osim_default_pose(OsimOperator, bpy.types.Operator):
    """Set every coordinate to the model's default value (animated coordinates return to their keys on the next
    frame change)"""

    bl_idname = "musclerig.osim_default_pose"
    bl_label = "Default Pose"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        arm = osim_import.osim_armature_of(context.active_object)
        with osim_rig.quiet():
            for c in arm.musclerig_osim.coordinates:
                c.value = c.default
        try:
            osim_rig.pose(arm, osim_rig.coordinate_values(arm))
        except (osim_rig.OsimRigError, osim_rig.osim.OsimError) as exc:
            from .. import pipeline
            pipeline.stop(arm, str(exc))
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        osim_rig.refresh_now(context)
        return {"FINISHED"}


class MUSCLERIG_OT_osim_retry(OsimOperator, bpy.types.Operator):
    """Clear the OpenSim armature's error, read its model file again and pose it"""

    bl_idname = "musclerig.osim_retry"
    bl_label = "Retry"

    def execute(self, context):
        arm = osim_import.osim_armature_of(context.active_object)
        arm.musclerig_osim.error = ""
        status.resume(arm.name)
        osim_rig.clear()
        return _pose_now(self, arm)


def _pose_now(op, arm):
    try:
        osim_rig.pose_at(arm, bpy.context.scene.frame_current + bpy.context.scene.frame_subframe)
    except (osim_rig.OsimRigError, osim_rig.osim.OsimError) as exc:
        from .. import pipeline
        pipeline.stop(arm, str(exc))
        op.report({"ERROR"}, str(exc))
        return {"CANCELLED"}
    bpy.context.scene.frame_set(bpy.context.scene.frame_current)
    return {"FINISHED"}


def menu_import(self, context):
    self.layout.operator(MUSCLERIG_OT_import_osim.bl_idname, text="OpenSim Model (.osim)")
    self.layout.operator(MUSCLERIG_OT_import_osim_motion.bl_idname, text="OpenSim Motion (.mot/.sto)")
    self.layout.operator(MUSCLERIG_OT_import_osim_markers.bl_idname, text="OpenSim Markers (.trc)")


CLASSES = (MUSCLERIG_OT_import_osim, MUSCLERIG_OT_import_osim_motion, MUSCLERIG_OT_import_osim_markers,
           MUSCLERIG_OT_osim_default_pose,
           MUSCLERIG_OT_osim_retry)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.TOPBAR_MT_file_import.append(menu_import)


def unregister():
    bpy.types.TOPBAR_MT_file_import.remove(menu_import)
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
