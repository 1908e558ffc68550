"""Builds the Blender extension zip: blender_manifest.toml, the add-on, bundled samples and the
native core's wheel under wheels/. Installable by drag-and-drop in Blender 4.2+ (and the add-on
keeps a legacy bl_info)."""

from __future__ import annotations

import argparse
import glob
import os
import re
import subprocess
import sys
import zipfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ADDON = os.path.join(ROOT, "addon")
BUNDLED_SAMPLES = ("newton.tpl", "newton.jts")


def build_wheel(out_dir: str) -> str:
    os.makedirs(out_dir, exist_ok=True)
    for old in glob.glob(os.path.join(out_dir, "musclerig-*.whl")):
        os.remove(old)
    env = dict(os.environ, PATH=os.path.dirname(sys.executable) + os.pathsep + os.environ.get("PATH", ""))
    subprocess.run([sys.executable, "-m", "pip", "wheel", ROOT, "--no-deps", "--no-build-isolation", "-q",
                    "-w", out_dir], check=True, env=env)
    wheels = glob.glob(os.path.join(out_dir, "musclerig-*.whl"))
    if len(wheels) != 1:
        raise SystemExit(f"expected one wheel in {out_dir}, found {wheels}")
    return wheels[0]


def manifest_text(wheel_name: str) -> str:
    text = open(os.path.join(ADDON, "blender_manifest.toml"), encoding="utf-8").read()
    return re.sub(r"^wheels = \[\]$", f'wheels = ["./wheels/{wheel_name}"]', text, flags=re.MULTILINE)


def add_tree(zf: zipfile.ZipFile, src: str, arc: str) -> None:
    for folder, dirs, files in os.walk(src):
        dirs[:] = [d for d in dirs if d != "__pycache__"]
        for f in sorted(files):
            if f.endswith(".pyc") or f == "blender_manifest.toml":
                continue
            path = os.path.join(folder, f)
            zf.write(path, os.path.join(arc, os.path.relpath(path, src)))


def build_package(out_dir: str, wheel: str | None = None) -> str:
    wheel = wheel or build_wheel(os.path.join(ROOT, "build", "wheel"))
    wheel_name = os.path.basename(wheel)
    version = re.search(r'^version = "([^"]+)"', open(os.path.join(ADDON, "blender_manifest.toml")).read(),
                        re.MULTILINE).group(1)
    os.makedirs(out_dir, exist_ok=True)
    zip_path = os.path.join(out_dir, f"musclerig-{version}-linux-x64.zip")
    with zipfile.ZipFile(zip_path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("blender_manifest.toml", manifest_text(wheel_name))
        add_tree(zf, ADDON, "")
        for name in BUNDLED_SAMPLES:
            zf.write(os.path.join(ROOT, "samples", name), f"data/{name}")
        zf.write(wheel, f"wheels/{wheel_name}")
    return zip_path


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", default=os.path.join(ROOT, "dist"))
    args = p.parse_args()
    path = build_package(args.out)
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
