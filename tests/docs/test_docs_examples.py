"""The docs' examples run as written, as a reader runs them (tools/doc_examples.py says how each kind
of block runs).

Per Markdown file, in one scratch folder holding the repository's samples/ (a copy), docs/ and tools/, with
.venv/bin (`python` with the bpy module, `musclerig`) on PATH:

- first the file's Python blocks, as one script (each block continues the one before, as steps of a
  guide do), run as `python .examples.py` in a fresh process, which must end by itself within the
  timeout with status 0 and no traceback. Nothing is added to the script: no add-on registered for it,
  no os._exit. It runs twice: with an empty Blender user folder (load_addon registers the add-on copy
  installed with the musclerig package), then with the extension zip installed in a Blender user
  folder as an artist installs it (load_addon enables `bl_ext.user_default.musclerig`), last, so the
  shell blocks use the files it wrote;
- then its shell and console blocks in order, with the installed extension; a console block's
  output is stdout and stderr as a terminal shows them, in the order written.

`blender` in a shell block is Blender's own executable, which this test does not have: it puts a
stand-in on PATH (tests/docs/blender_command.py: the bpy module with the installed extension, taking
the options the docs use), and says so to the reader in install.md's section on the `blender`
command, which every page that runs `blender` must link to (test_a_page_that_runs_blender_says_what_it_is)."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT
from tools import doc_examples

FILES = doc_examples.doc_files(str(ROOT))
TIMEOUT = int(os.environ.get("MUSCLERIG_DOCS_TIMEOUT", "600"))  # seconds per command
BLENDER_NOTE = "install.md#the-blender-command"  # where the docs say what `blender` is, and the stand-in
CALLS_BLENDER = re.compile(r"(?:^|[;&|(]|\$\(|\bthen|\bdo)\s*blender\s", re.M)
# Pages that run `blender` and do not link to the note yet, with why; each must still need it.
PENDING_NOTE: dict = {}


def test_every_code_block_says_what_it_is():
    for example in doc_examples.all_examples(str(ROOT)):
        assert example.lang in doc_examples.RUN + doc_examples.SHOWN, (
            f"{example.where}: a code block tagged '{example.lang}': tag it sh, console or python (run by "
            f"this test) or text (shown only); see tools/doc_examples.py")


def runs_blender(doc) -> bool:
    return any(e.lang in ("sh", "console") and not e.not_run and CALLS_BLENDER.search(
        e.code if e.lang == "sh" else "\n".join(c for c, _ in doc_examples.console_steps(e.code)))
        for e in doc_examples.examples(doc, str(ROOT)))


def test_a_page_that_runs_blender_says_what_it_is():
    """`blender` is Blender's executable; the test runs a stand-in for it, and the page says so (by
    linking to install.md's note, which names the stand-in)."""
    install = (ROOT / "docs" / "install.md").read_text()
    assert "## The `blender` command" in install and "tests/docs/blender_command.py" in install
    calling = [doc for doc in FILES if runs_blender(doc)]
    assert calling, "no page runs `blender`: drop the stand-in (scratch) and this test"
    for doc in calling:
        text = (ROOT / doc).read_text()
        says = BLENDER_NOTE in text or (doc == "docs/install.md" and "#the-blender-command" in text)
        if doc in PENDING_NOTE:
            assert not says, f"{doc} links to {BLENDER_NOTE} now: take it out of PENDING_NOTE"
            continue
        assert says, (f"{doc} runs `blender` in a shell block: say it is Blender's executable (and that the "
                      f"docs test runs a stand-in) by linking to {BLENDER_NOTE}, or use a musclerig command")
    for doc in PENDING_NOTE:
        assert doc in calling, f"{doc} no longer runs `blender`: take it out of PENDING_NOTE"


def test_the_cli_commands_the_docs_use_exist():
    """The quick start's render step is a command the reader has."""
    from musclerig import cli
    text = (ROOT / "docs" / "quickstart.md").read_text()
    assert "musclerig render shot.blend" in text
    cli.build_parser().parse_args(["render", "shot.blend", "--frames", "24", "--out", "renders"])


@pytest.fixture
def scratch(tmp_path, installed_extension):
    # samples/ copied, as a checkout holds it: a model reads the files it names only from its own folder
    # (a symlink out of it is refused); docs/ and tools/ only read.
    shutil.copytree(ROOT / "samples", tmp_path / "samples")
    for name in ("docs", "tools"):
        (tmp_path / name).symlink_to(ROOT / name)
    bin_dir = tmp_path / ".bin"  # the stand-in for Blender's executable (install.md#the-blender-command)
    bin_dir.mkdir()
    blender = bin_dir / "blender"
    blender.write_text(f"#!/bin/sh\nexec {sys.executable} {ROOT / 'tests' / 'docs' / 'blender_command.py'} \"$@\"\n")
    blender.chmod(0o755)
    path = f"{bin_dir}{os.pathsep}{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"
    extension = dict(installed_extension, PATH=path)
    extension.pop("PYTHONPATH", None)
    empty = tmp_path / ".blender_user_empty"  # a Blender without the extension: the package's copy
    empty.mkdir()
    package = dict(extension, BLENDER_USER_RESOURCES=str(empty))
    return tmp_path, {"the extension installed": extension, "the musclerig package's add-on": package}


def shell(command, cwd, env):
    """Exit status and output, stdout and stderr in one stream in the order written, as a terminal shows them."""
    try:
        proc = subprocess.run(["bash", "-e", "-o", "pipefail", "-c", command], cwd=cwd, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=TIMEOUT)
    except subprocess.TimeoutExpired as exc:  # killed: it did not end by itself
        out = exc.stdout.decode(errors="replace") if isinstance(exc.stdout, bytes) else (exc.stdout or "")
        pytest.fail(f"`{command}` did not end by itself within {TIMEOUT} s:\n{out[-3000:]}")
    return proc.returncode, proc.stdout


@pytest.mark.parametrize("doc", FILES)
def test_docs_examples_run_as_written(doc, scratch):
    cwd, envs = scratch
    script = doc_examples.python_script(doc, str(ROOT))
    if script:  # first: the shell blocks may use what the script made (a saved shot)
        (cwd / ".examples.py").write_text(script)
        for label in ("the musclerig package's add-on", "the extension installed"):  # the extension's last
            code, out = shell("python .examples.py", cwd, envs[label])
            assert code == 0 and "Traceback" not in out, f"{doc}'s Python blocks ({label}): exit {code}\n{out[-3000:]}"
    env = envs["the extension installed"]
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
    assert CALLS_BLENDER.search("ls\nblender -b shot.blend -a\n") and CALLS_BLENDER.search("x && blender -b")
    assert not CALLS_BLENDER.search("musclerig render shot.blend\nls blender/\n")
