"""`make demo`: the two demo shots on the bundled samples, in background Blender (bpy).

1. The arm (tools/demo_arm.py): the anatomical arm sample, its elbow flexing and extending, baked,
   rendered with Cycles, and each muscle head's length, volume and mid cross-section plotted.
2. The full body (tools/demo_body.py): the 105-part body sample walking under its skin, baked and
   rendered, with the muscles also shown without the skin.

Then a contact sheet of every rendered frame. Everything goes into --out (out/demo by default):
the `.blend` files (open them in Blender with MuscleRig installed), the PNGs and the JSON figures;
the paths are printed at the end.

    python tools/demo.py [--out DIR] [--quick]

--quick renders small pictures with few samples (what the tests run).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

FULL = {"resolution": (960, 540), "samples": 24}
QUICK = {"resolution": (320, 180), "samples": 2}


def run(out_dir: str, quick: bool = False, shots=("arm", "body")) -> dict:
    from tools import demo_arm, demo_body
    from tools.render_kit import contact_sheet
    settings = QUICK if quick else FULL
    os.makedirs(out_dir, exist_ok=True)
    t0 = time.perf_counter()
    result, sheet = {}, []
    if "arm" in shots:
        arm = demo_arm.arm_shot(out_dir, resolution=settings["resolution"], samples=settings["samples"],
                                render_frames=(1, 13, 25) if quick else demo_arm.RENDER_FRAMES)
        result["arm"] = {k: arm[k] for k in ("blend", "pictures", "plot", "json", "bake_seconds", "render_seconds")}
        sheet += [(p, f"arm, frame {int(os.path.basename(p)[4:6])}") for p in arm["pictures"]]
    if "body" in shots:
        body = demo_body.body_shot(out_dir, resolution=settings["resolution"], samples=settings["samples"],
                                   **({"skin_frames": (1, 13), "muscle_frames": (13,)} if quick else {}))
        result["body"] = body
        for p in body["pictures"]:
            label = os.path.splitext(os.path.basename(p))[0].split("_")
            sheet.append((p, f"walk, {'under the skin' if label[2] == 'skin' else 'the muscles'}, "
                             f"frame {int(label[3])}"))
    if sheet:
        result["contact_sheet"] = contact_sheet(sheet, os.path.join(out_dir, "contact_sheet.png"), columns=4,
                                                title="MuscleRig demo")
    result["seconds"] = round(time.perf_counter() - t0, 1)
    with open(os.path.join(out_dir, "demo.json"), "w", encoding="utf-8") as fh:
        json.dump(result, fh, indent=1, default=str)
    return result


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=os.path.join(ROOT, "out", "demo"))
    p.add_argument("--quick", action="store_true", help="small pictures, few samples (for tests)")
    p.add_argument("--only", choices=("arm", "body"), help="one shot only")
    args = p.parse_args()
    out = os.path.abspath(args.out)
    result = run(out, args.quick, (args.only,) if args.only else ("arm", "body"))
    print(f"\nMuscleRig demo: done in {result['seconds']:.0f} s. Open in Blender (with MuscleRig installed):")
    for shot in ("arm", "body"):
        if shot in result:
            print(f"  {result[shot]['blend']}")
    print("Pictures:")
    if "arm" in result:
        print(f"  {result['arm']['plot']}  (each arm muscle's length, volume and mid cross-section)")
    if "contact_sheet" in result:
        print(f"  {result['contact_sheet']}  (every rendered frame)")
    for shot in ("arm", "body"):
        for picture in result.get(shot, {}).get("pictures", []):
            print(f"  {picture}")
    return 0


if __name__ == "__main__":
    from tools.render_kit import exit_with
    exit_with(main)
