"""The sidebar panels drawn against the real add-on data: every property, operator, menu and icon
they name exists, for the states an artist meets (no muscle yet, a running muscle with two heads,
a stopped one, a baked one, a mapped armature).

bpy has no window in these tests, so no real UILayout: a recording layout stands in for it and
checks each name against the real RNA of the data and the registered operators."""

import pytest

from conftest import require_bpy  # noqa: E402

bpy = require_bpy()  # bpy is part of the environment: its absence is an error (MUSCLERIG_NO_BPY=1: a skip)

from muscle_scenes import rigify_biceps  # noqa: E402
from recording_layout import RecordingLayout, draw  # noqa: E402

def test_muscle_panel_in_every_state(addon):
    from addon.ui import panels
    from addon.muscle import runtime
    bpy.ops.mesh.primitive_uv_sphere_add()
    log = draw(panels.MUSCLERIG_PT_muscle)  # a mesh that is no muscle yet
    assert ("operator", "musclerig.make_muscle") in log and ("operator", "musclerig.add_ellipsoid_muscle") in log

    arm, obj = rigify_biceps()
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.musclerig.add_head() == {"FINISHED"}
    bpy.context.scene.frame_set(1)
    bpy.context.scene.frame_set(2)
    log = draw(panels.MUSCLERIG_PT_muscle)
    assert ("label", "Head 2") in log and ("prop", "drives_shape") in log
    assert any(kind == "label" and text.startswith("Solver: ") for kind, text in log)
    assert ("menu", "MUSCLERIG_MT_muscle_presets") in log and ("operator", "musclerig.bake") in log

    message = "muscle 'biceps', action line 1, point 2: bone 'forearm.R' of armature 'metarig' is missing"
    obj.musclerig_muscle.error = message
    log = draw(panels.MUSCLERIG_PT_muscle)
    first = log.index(("label", "muscle 'biceps', action line 1, point 2:"))
    shown = [text for kind, text in log[first:first + 6:2]]
    assert " ".join(shown) == message and all(len(t) <= 44 for t in shown)  # wrapped to the sidebar
    assert log[first + 1] == ("icon", "ERROR") and log[first + 3] == ("icon", "BLANK1")
    assert ("operator", "musclerig.retry") in log

    obj.musclerig_muscle.error = ""
    obj.musclerig_muscle.baked, obj.musclerig_muscle.bake_start, obj.musclerig_muscle.bake_end = True, 1, 9
    runtime.RUNTIME[obj.name].bake_stale = True
    log = draw(panels.MUSCLERIG_PT_muscle)
    assert ("label", "Baked 1-9 (stale: rig or parameters changed)") in log
    assert ("operator", "musclerig.free_bake") in log


def test_main_and_mapping_panels(addon):
    from addon.ui import panels
    log = draw(panels.MUSCLERIG_PT_main)
    assert log == [("operator", "musclerig.add_body_skeleton")]  # the native module is loaded
    arm, obj = rigify_biceps()
    bpy.context.view_layer.objects.active = arm
    assert bpy.ops.musclerig.map_armature() == {"FINISHED"}
    log = draw(panels.MUSCLERIG_PT_mapping)
    assert ("operator", "musclerig.map_armature") in log and ("list", "joint_map") in log
    item = arm.data.musclerig.joint_map[0]
    row_log = []
    panels.MUSCLERIG_UL_joint_map.draw_item(None, bpy.context, RecordingLayout(row_log), arm.data.musclerig, item,
                                            0, None, "", 0)
    assert row_log == [("label", item.name), ("icon", "BONE_DATA" if item.bone else "ERROR"), ("prop_search", "bone")]


class SearchLayout(RecordingLayout):
    """A recording layout that also notes where each prop_search searches: ("searched", name, data, collection)."""

    def prop_search(self, data, name, search_data, search_name, **kw):
        super().prop_search(data, name, search_data, search_name, **kw)
        self.log.append(("searched", name, search_data, search_name))


def _dialog(op_class, context, **values):
    """Draws an operator's dialog (its draw()) with a recording layout; returns the log."""
    log = []
    rna = getattr(bpy.ops.musclerig, op_class.bl_idname.split(".")[1]).get_rna_type()
    fields = {p.identifier: getattr(p, "default", "") for p in rna.properties if p.identifier != "rna_type"}
    fields.update(values)
    fake = type("Dialog", (), {"layout": SearchLayout(log), "bl_rna": rna, **fields})()
    op_class.draw(fake, context)
    return log


def test_operator_dialogs_search_the_armatures_bones(addon):
    from addon.operators import muscles as ops
    arm, obj = rigify_biceps()
    bpy.context.view_layer.objects.active = obj
    assert obj.musclerig_muscle.armature == arm
    scene = bpy.context.scene
    # Each dialog's fields that search, and where: the armature among the scene's objects, each bone among
    # the bones of the armature (the chosen one; the muscle's own for points and wraps added to it).
    in_scene, in_rig = (scene, "objects"), (arm.data, "bones")
    expected = {ops.MUSCLERIG_OT_make_muscle: [("armature", in_scene), ("origin_bone", in_rig),
                                               ("insertion_bone", in_rig)],
                ops.MUSCLERIG_OT_add_ellipsoid_muscle: [("armature", in_scene), ("origin_bone", in_rig),
                                                        ("insertion_bone", in_rig)],
                ops.MUSCLERIG_OT_add_control_point: [("bone", in_rig)],
                ops.MUSCLERIG_OT_add_wrap_surface: [("bone", in_rig)]}
    for cls, values in ((ops.MUSCLERIG_OT_make_muscle, {"armature": arm.name}),
                        (ops.MUSCLERIG_OT_add_ellipsoid_muscle, {"armature": arm.name}),
                        (ops.MUSCLERIG_OT_add_control_point, {}), (ops.MUSCLERIG_OT_add_wrap_surface, {})):
        assert hasattr(cls, "invoke"), cls.bl_idname  # a click opens the dialog instead of failing at once
        log = _dialog(cls, bpy.context, **values)
        searched = [(e[1], (e[2], e[3])) for e in log if e[0] == "searched"]
        assert searched == expected[cls], (cls.bl_idname, searched)


def test_the_overlay_draws_lines_round_their_wraps(addon):
    from addon.ui import overlay
    from mathutils import Vector
    arm, obj = rigify_biceps()
    bpy.context.view_layer.objects.active = obj
    ends = [p.target.matrix_world.translation.copy() for p in obj.musclerig_muscle.lines[0].points]
    across = (ends[1] - ends[0]).cross(Vector((0, 0, 1))).normalized()
    assert bpy.ops.musclerig.add_wrap_surface(bone="upper_arm.R", kind="CYLINDER", radius=0.03, use_location=True,
                                              location=(ends[0] + ends[1]) / 2, axis=across) == {"FINISHED"}
    bpy.context.scene.frame_set(1)
    lines = overlay.overlay_geometry(bpy.context.scene)["lines"]
    assert len(lines) > 4  # several segments: the arc round the cylinder
    mid = (ends[0] + ends[1]) / 2
    assert max((Vector(p) - mid).length for p in lines) < (ends[1] - ends[0]).length  # near the line
    assert min((Vector(p) - mid).length for p in lines) == pytest.approx(0.03, abs=2e-3)  # on the cylinder
