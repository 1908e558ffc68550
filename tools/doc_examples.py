"""The examples in README.md and docs/*.md, as the docs test runs them (no bpy).

Every fenced block says what it is:
- ```sh: shell commands, run as written (bash -e) from a scratch folder that holds the repository's
  `samples/`, `docs/` and `tools/`, with `.venv/bin` (musclerig, python) on PATH and, for `blender`
  (Blender's executable, which the test does not have), the stand-in that install.md's "The
  `blender` command" names;
- ```console: `$ command` lines, each followed by the output it must print (a `...` line stands for
  any lines); figures the docs quote from a command are quoted from one of these;
- ```python: steps of one script per file (each block continues the blocks before it), run as
  written by a fresh `python` with the bpy module (nothing added: the script loads MuscleRig itself
  and must end by itself), before the file's shell blocks (which may use what it saved);
- ```text (or another language: ini, toml, cpp): shown, not run (file contents, synopses).
A block preceded by `<!-- not run: reason -->` is shown and not run; the test lists those reasons.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RUN = ("sh", "console", "python")
SHOWN = ("text", "ini", "toml", "cpp", "json", "xml", "obj")
_FENCE = re.compile(r"^```(\S*)\s*$")
_NOT_RUN = re.compile(r"^<!--\s*not run:\s*(.+?)\s*-->\s*$")


@dataclass
class Example:
    path: str        # relative to the repository
    line: int        # the fence's line (1-based)
    lang: str
    code: str
    not_run: str = ""

    @property
    def where(self) -> str:
        return f"{self.path}:{self.line}"


def doc_files(root: str = ROOT) -> list[str]:
    docs = os.path.join(root, "docs")
    return ["README.md"] + sorted(os.path.join("docs", f) for f in os.listdir(docs) if f.endswith(".md"))


def examples(path: str, root: str = ROOT) -> list[Example]:
    """The fenced blocks of one Markdown file; an unclosed fence is an error naming its line."""
    out, lines = [], open(os.path.join(root, path), encoding="utf-8").read().splitlines()
    i, reason = 0, ""
    while i < len(lines):
        m = _FENCE.match(lines[i])
        skip = _NOT_RUN.match(lines[i])
        if skip:
            reason = skip.group(1)
        elif m:
            start, lang, body = i + 1, m.group(1), []
            i += 1
            while i < len(lines) and not lines[i].startswith("```"):
                body.append(lines[i])
                i += 1
            if i == len(lines):
                raise ValueError(f"{path}:{start}: the code block is not closed")
            out.append(Example(path, start, lang, "\n".join(body) + "\n", reason))
            reason = ""
        elif lines[i].strip():
            reason = ""
        i += 1
    return out


def all_examples(root: str = ROOT) -> list[Example]:
    return [e for p in doc_files(root) for e in examples(p, root)]


def python_script(path: str, root: str = ROOT) -> str:
    """A file's Python blocks as one script, each block marked with its place (for tracebacks)."""
    parts = [f"# --- {e.where}\n{e.code}" for e in examples(path, root) if e.lang == "python" and not e.not_run]
    return "\n".join(parts)


def console_steps(code: str) -> list[tuple[str, list[str]]]:
    """(command, expected output lines) per `$ ` line of a console block."""
    steps = []
    for line in code.splitlines():
        if line.startswith("$ "):
            steps.append((line[2:], []))
        elif steps:
            steps[-1][1].append(line)
        elif line.strip():
            raise ValueError(f"output before any '$ ' command: {line!r}")
    return steps


def matches(expected: list[str], actual: list[str]) -> bool:
    """Whether the output lines match, `...` standing for any run of lines (trailing spaces ignored)."""
    exp = [e.rstrip() for e in expected]
    act = [a.rstrip() for a in actual]
    while exp and not exp[-1]:
        exp.pop()
    while act and not act[-1]:
        act.pop()

    def walk(i, j):
        if i == len(exp):
            return j == len(act)
        if exp[i] == "...":
            return any(walk(i + 1, k) for k in range(j, len(act) + 1))
        return j < len(act) and exp[i] == act[j] and walk(i + 1, j + 1)
    return walk(0, 0)
