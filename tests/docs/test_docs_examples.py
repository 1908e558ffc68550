"""The docs' examples run as written (tools/doc_examples.py says how each kind of block runs).

Per Markdown file, in one scratch folder holding the repository's samples/, docs/ and tools/, with
.venv/bin and a `blender` command (the bpy module, tests/docs/blender_command.py) on PATH, and the
extension zip installed in a Blender user folder as an artist installs it: first the file's Python
blocks, as one script (each block continues the one before, as steps of a guide do), then its shell
blocks in order. The script runs twice: with the checkout's `addon` package, then in that Blender
with the installed extension (`bl_ext.user_default.musclerig`, not importable as `addon`), so the
import path the docs give works from both. Shell blocks run with the installed extension, as on a
farm."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT
from tools import doc_examples

FILES = doc_examples.doc_files(str(ROOT))
TIMEOUT = int(os.environ.get("MUSCLERIG_DOCS_TIMEOUT", "600"))  # seconds per command


def test_every_code_block_says_what_it_is():
    for example in doc_examples.all_examples(str(ROOT)):
        assert example.lang in doc_examples.RUN + doc_examples.SHOWN, (
            f"{example.where}: a code block tagged '{example.lang}': tag it sh, console or python (run by "
            f"this test) or text (shown only); see tools/doc_examples.py")


@pytest.fixture
def scratch(tmp_path, installed_extension):
    for name in ("samples", "docs", "tools"):
        (tmp_path / name).symlink_to(ROOT / name)
    bin_dir = tmp_path / ".bin"
    bin_dir.mkdir()
    blender = bin_dir / "blender"
    blender.write_text(f"#!/bin/sh\nexec {sys.executable} {ROOT / 'tests' / 'docs' / 'blender_command.py'} \"$@\"\n")
    blender.chmod(0o755)
    env = dict(installed_extension, PATH=f"{bin_dir}{os.pathsep}{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
               PYTHONPATH="")
    env.pop("PYTHONPATH")
    return tmp_path, env


def shell(command, cwd, env):
    proc = subprocess.run(["bash", "-e", "-o", "pipefail", "-c", command], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=TIMEOUT)
    return proc.returncode, proc.stdout + proc.stderr


CHECKOUT_RUNNER = """import os, sys
sys.path.insert(0, {root!r})
import addon
addon.register()
path = sys.argv[1]
code = 1
try:
    exec(compile(open(path).read(), path, "exec"), {{"__name__": "__main__", "__file__": path}})
    code = 0
except BaseException:  # said, then out: the bpy module can hang at a normal interpreter exit
    import traceback
    traceback.print_exc()
finally:
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
"""


@pytest.mark.parametrize("doc", FILES)
def test_docs_examples_run_as_written(doc, scratch):
    cwd, env = scratch
    script = doc_examples.python_script(doc, str(ROOT))
    if script:  # first: the shell blocks may use what the script made (a saved shot)
        runner = cwd / ".checkout_runner.py"
        runner.write_text(CHECKOUT_RUNNER.format(root=str(ROOT)))
        path = cwd / ".examples.py"
        path.write_text(script)
        code, out = shell(f"{sys.executable} {runner} {path}", cwd, env)
        assert code == 0 and "Traceback" not in out, f"{doc}'s Python blocks (checkout add-on):\n{out[-3000:]}"
        code, out = shell(f"blender -b --python {path}", cwd, env)  # last, so its files are the ones used
        assert code == 0 and "Traceback" not in out, f"{doc}'s Python blocks (installed add-on):\n{out[-3000:]}"
        assert "blender: MuscleRig add-on bl_ext.user_default.musclerig" in out, out[-3000:]
    for example in doc_examples.examples(doc, str(ROOT)):
        if example.lang not in ("sh", "console") or example.not_run:
            continue
        if example.lang == "sh":
            code, out = shell(example.code, cwd, env)
            assert code == 0, f"{example.where}: exit {code}\n{example.code}\n{out[-3000:]}"
        else:
            for command, expected in doc_examples.console_steps(example.code):
                code, out = shell(command, cwd, env)
                assert code == 0, f"{example.where}: `{command}` exit {code}\n{out[-3000:]}"
                assert doc_examples.matches(expected, out.splitlines()), (
                    f"{example.where}: `{command}` printed\n{out}\nand the docs say\n" + "\n".join(expected))


def test_doc_examples_helpers():
    """The console matcher: exact lines, `...` for any run of lines, trailing blanks ignored."""
    assert doc_examples.matches(["a", "...", "d"], ["a", "b", "c", "d", ""])
    assert doc_examples.matches(["a", "..."], ["a"])
    assert not doc_examples.matches(["a", "d"], ["a", "b", "d"])
    assert not doc_examples.matches(["a"], ["a", "b"])
    assert doc_examples.console_steps("$ x\n1\n2\n$ y\n") == [("x", ["1", "2"]), ("y", [])]
