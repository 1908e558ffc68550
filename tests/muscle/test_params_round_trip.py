"""Every row of the parameter table, declared once natively, reaches every place that reads or
writes parameters: .mms files, Blender presets, .M model files and the panel (real bpy).
Nothing here names a parameter: the rows come from musclerig_native.muscle_parameters()."""

import pytest

bpy = pytest.importorskip("bpy", reason="bpy (Blender as a module) is part of the dev environment; see make setup")

import musclerig_native as native  # noqa: E402
from muscle_scenes import body_biceps, rigify_biceps  # noqa: E402


def _rows():
    from addon.muscle import params
    return params.table()


def _odd_values() -> dict:
    """A valid value for every parameter other than the thesis's (what a missing key means, so every
    writer must write it), and for all but the two-choice enums other than the default, in
    Blender's units."""
    from addon.muscle import params
    out = {}
    for r in _rows():
        if r["kind"] == "enum":  # two choices: the one that is not the thesis's, so every writer writes it
            choice = int(r["default"]) if r["default"] != r["thesis"] else 1 - int(r["default"])
            out[r["name"]] = params.enum_id(r["choices"][choice])
            continue
        top = min(r["max"], max(r["soft_max"], r["default"] + 1))
        v = round(r["default"] + 0.37 * (top - r["default"]), 3)
        v = int(round(v)) if r["kind"] == "int" else v
        if v in (r["default"], r["thesis"]):
            v = v + 1 if r["kind"] == "int" else round(v * 0.9 + 0.01, 3)
        assert r["min"] < v <= r["max"] and v != r["thesis"], r["name"]
        out[r["name"]] = v / 1000.0 if r["unit"] == "mm" else v
    return out


def _apply(settings, values):
    for name, v in values.items():
        setattr(settings, name, v)


def _assert_same(settings, values, skip=()):
    for name, v in values.items():
        if name in skip:
            continue
        got = getattr(settings, name)
        assert got == (v if isinstance(v, str) else pytest.approx(v, rel=1e-5)), name


def test_every_parameter_round_trips_through_mms_presets_and_model_files(addon, tmp_path, monkeypatch):
    from addon.muscle import params
    values = _odd_values()
    assert set(values) == {r["name"] for r in _rows()} and len(values) >= 19
    arm, obj = body_biceps()
    _apply(obj.musclerig_muscle, values)
    bpy.context.view_layer.objects.active = obj

    # .mms
    mms = tmp_path / "all.mms"
    assert bpy.ops.musclerig.save_mms(filepath=str(mms)) == {"FINISHED"}
    text = mms.read_text()
    assert all(r["mms_key"] + " = " in text for r in _rows()), text
    arm2, other = rigify_biceps(name="other")
    bpy.context.view_layer.objects.active = other
    assert bpy.ops.musclerig.load_mms(filepath=str(mms)) == {"FINISHED"}
    _assert_same(other.musclerig_muscle, values)

    # a Blender preset: every parameter but the animatable ones
    monkeypatch.setenv("BLENDER_USER_SCRIPTS", str(tmp_path / "scripts"))
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.musclerig.add_muscle_preset(name="All Of Them") == {"FINISHED"}
    third = bpy.data.objects["other"]
    params.from_native(third.musclerig_muscle, native.thesis_params())  # all back to the thesis's values
    bpy.context.view_layer.objects.active = third
    assert bpy.ops.musclerig.apply_preset(preset="All_Of_Them") == {"FINISHED"}
    animated = {r["name"] for r in _rows() if params.flag(r, "animated")}
    assert animated == {"activation"} and set(params.preset_names()) == set(values) - animated
    _assert_same(third.musclerig_muscle, values, skip=animated)

    # the .M model file
    model = tmp_path / "arm.M"
    bpy.context.view_layer.objects.active = obj
    for o in list(bpy.data.objects):  # only the BODY skeleton's muscle is exported
        if o.name in ("other", "metarig") or o.name.startswith("other."):
            bpy.data.objects.remove(o)
    assert bpy.ops.musclerig.export_model(filepath=str(model)) == {"FINISHED"}
    text = model.read_text()
    assert all(f"{r['model_key']} " in text for r in _rows()), text
    from blender_env import reset_scene
    reset_scene()
    assert bpy.ops.musclerig.import_model(filepath=str(model)) == {"FINISHED"}
    _assert_same(bpy.data.objects["biceps"].musclerig_muscle, values)


def test_every_parameter_is_shown_in_the_panel(addon):
    from recording_layout import draw
    from addon.ui import panels
    arm, obj = rigify_biceps()
    bpy.context.view_layer.objects.active = obj
    log = draw(panels.MUSCLERIG_PT_muscle)
    shown = {name for kind, name in log if kind == "prop"}
    missing = [r["name"] for r in _rows() if r["name"] not in shown]
    assert not missing, missing
