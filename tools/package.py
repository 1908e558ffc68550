"""Builds the Blender extension zip: blender_manifest.toml, the add-on, bundled samples and the
native core's wheels under wheels/, one per CPython the supported Blenders run (3.11 for Blender 4.5
LTS, 3.13 for Blender 5.2; Blender installs the one whose tags match its own Python). The wheels are
those `make setup` built once per Python into build/wheels/cp311 and build/wheels/cp313 (the same
modules the venvs run); a missing one is an error naming the command that builds it. Installable by
drag-and-drop in Blender (and the add-on keeps a legacy bl_info)."""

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
# The wheel folders `make setup` fills, one per supported CPython (Makefile: venv_rules).
WHEEL_DIRS = tuple(os.path.join(ROOT, "build", "wheels", tag) for tag in ("cp311", "cp313"))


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


def setup_wheels(dirs=WHEEL_DIRS) -> list[str]:
    """The native wheel in each of dirs (exactly one each), as `make setup` built them."""
    wheels = []
    for d in dirs:
        found = glob.glob(os.path.join(d, "musclerig-*.whl"))
        if len(found) != 1:
            raise SystemExit(f"expected one musclerig wheel in {d}, found {found or 'none'}: run `make setup`, "
                             "which builds the native module for CPython 3.11 (.venv) and 3.13 (.venv313)")
        wheels.append(found[0])
    return wheels


def manifest_text(wheel_names) -> str:
    if isinstance(wheel_names, str):
        wheel_names = [wheel_names]
    text = open(os.path.join(ADDON, "blender_manifest.toml"), encoding="utf-8").read()
    listed = ", ".join(f'"./wheels/{name}"' for name in wheel_names)
    return re.sub(r"^wheels = \[\]$", f"wheels = [{listed}]", text, flags=re.MULTILINE)


def add_tree(zf: zipfile.ZipFile, src: str, arc: str) -> None:
    for folder, dirs, files in os.walk(src):
        dirs[:] = [d for d in dirs if d != "__pycache__"]
        for f in sorted(files):
            if f.endswith(".pyc") or f == "blender_manifest.toml":
                continue
            path = os.path.join(folder, f)
            zf.write(path, os.path.join(arc, os.path.relpath(path, src)))


def build_package(out_dir: str, wheels=None) -> str:
    """The extension zip in out_dir with the given native wheels (a path or a list; by default the
    ones `make setup` built, setup_wheels())."""
    if isinstance(wheels, str):
        wheels = [wheels]
    wheels = list(wheels) if wheels else setup_wheels()
    wheel_names = [os.path.basename(w) for w in wheels]
    version = re.search(r'^version = "([^"]+)"', open(os.path.join(ADDON, "blender_manifest.toml")).read(),
                        re.MULTILINE).group(1)
    os.makedirs(out_dir, exist_ok=True)
    zip_path = os.path.join(out_dir, f"musclerig-{version}-linux-x64.zip")
    with zipfile.ZipFile(zip_path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("blender_manifest.toml", manifest_text(wheel_names))
        add_tree(zf, ADDON, "")
        for name in BUNDLED_SAMPLES:
            zf.write(os.path.join(ROOT, "samples", name), f"data/{name}")
        for wheel, name in zip(wheels, wheel_names):
            zf.write(wheel, f"wheels/{name}")
    return zip_path


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", default=os.path.join(ROOT, "dist"))
    p.add_argument("--wheels", nargs="+", metavar="DIR", default=list(WHEEL_DIRS),
                   help="folders holding one native wheel each (default: build/wheels/cp311 and cp313)")
    p.add_argument("--build-wheel", action="store_true",
                   help="build the wheel for this Python only (sys.executable) instead of taking --wheels")
    args = p.parse_args()
    wheels = [build_wheel(os.path.join(ROOT, "build", "wheel"))] if args.build_wheel else setup_wheels(args.wheels)
    path = build_package(args.out, wheels)
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
