"""`make demo` end to end, quick (small pictures, few samples), in a separate background-Blender
process: both shots baked and rendered, the plot, the contact sheet, the .blend files, the paths
printed; the figures measured on the baked meshes say the arm works (the full-size run is the
same code at 960x540)."""

import json
import subprocess
import sys

import pytest

from conftest import ROOT

pytest.importorskip("bpy", reason="bpy (Blender as a module) is part of the dev environment; see make setup")

PNG = b"\x89PNG\r\n\x1a\n"


def test_demo_bakes_renders_and_says_where(tmp_path):
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "demo.py"), "--out", str(tmp_path), "--quick"],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    data = json.loads((tmp_path / "demo.json").read_text())
    for path in [data["arm"]["blend"], data["body"]["blend"], data["arm"]["plot"], data["contact_sheet"],
                 *data["arm"]["pictures"], *data["body"]["pictures"]]:
        assert path in proc.stdout  # every path printed at the end
        if path.endswith(".png"):
            assert open(path, "rb").read(8) == PNG
    assert len(data["arm"]["pictures"]) == 3 and len(data["body"]["pictures"]) == 3
    # The arm, from its baked meshes: each biceps head thicker at full flexion than extended.
    arm = json.loads((tmp_path / "arm.json").read_text())
    frames = arm["frames"]
    flexed = max(frames, key=lambda f: f["elbow_flexion_deg"])
    for name, (muscle, *_rest) in arm["heads"].items():
        if muscle == "r_biceps_brachii":
            assert flexed["muscles"][name]["mid_area"] > 1.2 * frames[0]["muscles"][name]["mid_area"], name
    # The body: every part of the sample baked, none stopped.
    body = data["body"]
    assert body["parts"] == 105 and body["muscles"] == 33 and body["action_lines"] == 186
    assert body["errors"] == {}
