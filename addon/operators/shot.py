"""Shot operators: bake a whole shot (the Blender-side twin of `musclerig bake`), pack and unpack
bakes. Thin wrappers over io/shot.py and muscle/bake.py."""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, StringProperty

from .. import native, paths
from ..io import shot
from ..muscle import bake, runtime
from ..muscle.runtime import MuscleError


class MUSCLERIG_OT_bake_shot(bpy.types.Operator):
    """Bake every muscle of the scene (or those named) over a frame range, optionally pack the bakes and export a cache; for farms: blender -b SHOT.blend --python-expr "import bpy; bpy.ops.musclerig.bake_shot(); bpy.ops.wm.save_mainfile()\""""

    bl_idname = "musclerig.bake_shot"
    bl_label = "Bake Shot"
    bl_options = {"REGISTER"}

    frames: StringProperty(name="Frames", description="A-B; empty: the scene's range")
    objects: StringProperty(name="Muscles", description="Comma-separated muscle names; empty: every muscle")
    export: EnumProperty(name="Export", items=[("none", "None", "No cache"), ("abc", "Alembic", "An .abc beside the .blend"),
                                               ("usd", "USD", "A .usd beside the .blend")], default="none",
                     description="Also write the baked objects as a cache beside the .blend (or in the folder)")
    directory: StringProperty(name="Folder", subtype="DIR_PATH", options=paths.relative_path_options(),
                              description="Bake files and the cache go here; empty: next to the .blend")
    pack: BoolProperty(name="Pack", description="Pack the bakes into the .blend")

    @classmethod
    def poll(cls, context):
        return native.poll_native(cls)

    def execute(self, context):
        scene = context.scene
        try:
            names = [n.strip() for n in self.objects.split(",") if n.strip()]
            frames = shot.parse_frames(self.frames) if self.frames.strip() else None
            report = shot.bake_shot(scene, shot.shot_muscles(scene, names), frames,
                                    "" if self.export == "none" else self.export,
                                    bpy.path.abspath(self.directory) if self.directory else "", self.pack,
                                    progress=lambda i, n: print(f"MuscleRig: baked frame {i}/{n}", flush=True))
        except (MuscleError, native.native.MuscleRigError) as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        for name, message in report.failed.items():
            self.report({"ERROR"}, message)
        for name, why in report.skipped.items():
            self.report({"WARNING"}, f"'{name}' left out of the cache: {why}")
        self.report({"INFO"}, f"baked {len(report.baked)} muscle(s), frames {report.frame_start}-{report.frame_end}"
                              + (f"; cache {report.export}" if report.export else ""))
        return {"FINISHED"} if report.ok else {"CANCELLED"}


class _BakesOperator:
    """Pack or unpack: over every baked muscle of the scene, or the selected ones."""

    bl_options = {"REGISTER", "UNDO"}

    selected_only: BoolProperty(name="Selected Only", default=False,
                                description="Only the selected muscles' bakes (else every baked muscle's)")

    def baked_muscles(self, context):
        return [o for o in runtime.muscle_objects(context.scene)
                if o.musclerig_muscle.baked and (not self.selected_only or o.select_get())]


class MUSCLERIG_OT_pack_bakes(_BakesOperator, bpy.types.Operator):
    """Pack the muscles' bakes into the .blend, so the one file renders the same frames anywhere"""

    bl_idname = "musclerig.pack_bakes"
    bl_label = "Pack Muscle Bakes"

    def execute(self, context):
        muscles = self.baked_muscles(context)
        if not muscles:
            self.report({"WARNING"}, "no baked muscles to pack")
            return {"CANCELLED"}
        size = 0
        for obj in muscles:
            try:
                size += bake.pack(obj)
            except MuscleError as exc:
                self.report({"ERROR"}, str(exc))
                return {"CANCELLED"}
        self.report({"INFO"}, f"packed {len(muscles)} bake(s), {size / 1e6:.1f} MB")
        return {"FINISHED"}


class MUSCLERIG_OT_unpack_bakes(_BakesOperator, bpy.types.Operator):
    """Write packed muscle bakes back to their files in the bake folder and remove them from the .blend"""

    bl_idname = "musclerig.unpack_bakes"
    bl_label = "Unpack Muscle Bakes"

    overwrite: BoolProperty(name="Overwrite", default=False,
                            description="Replace a different bake already at a muscle's bake file (else that muscle's "
                                        "bake stays packed and is named)")

    def packed(self, context):
        return [o for o in self.baked_muscles(context) if bake.is_packed(o)]

    def invoke(self, context, event):
        """Asks first when a different bake is already where a packed one would go."""
        self.conflicts = [(o.name, bake.unpack_conflict(o)) for o in self.packed(context)]
        self.conflicts = [(n, p) for n, p in self.conflicts if p]
        if self.conflicts:
            return context.window_manager.invoke_props_dialog(self, width=480, title="Unpack Muscle Bakes")
        return self.execute(context)

    def draw(self, context):
        layout = self.layout
        for name, path in getattr(self, "conflicts", []):
            layout.label(text=f"'{name}': a different bake is at {path}", icon="ERROR")
        layout.prop(self, "overwrite", text="Replace Them with the Packed Bakes")

    def execute(self, context):
        muscles = self.packed(context)
        if not muscles:
            self.report({"WARNING"}, "no packed bakes")
            return {"CANCELLED"}
        done = 0
        for obj in muscles:  # each on its own: one refused leaves the others unpacked
            try:
                path = bake.unpack(obj, overwrite=self.overwrite)
            except (MuscleError, OSError) as exc:
                self.report({"ERROR"}, f"unpacking '{obj.name}': {exc}")
                continue
            done += 1
            self.report({"INFO"}, f"'{obj.name}': {path}")
        return {"FINISHED"} if done else {"CANCELLED"}


def _external_data_menu(self, context):
    self.layout.separator()
    self.layout.operator(MUSCLERIG_OT_pack_bakes.bl_idname, icon="PACKAGE")
    self.layout.operator(MUSCLERIG_OT_unpack_bakes.bl_idname, icon="UGLYPACKAGE")


CLASSES = (MUSCLERIG_OT_bake_shot, MUSCLERIG_OT_pack_bakes, MUSCLERIG_OT_unpack_bakes)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.TOPBAR_MT_file_external_data.append(_external_data_menu)


def unregister():
    bpy.types.TOPBAR_MT_file_external_data.remove(_external_data_menu)
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
