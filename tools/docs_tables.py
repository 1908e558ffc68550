"""Tables in the docs written from the product's own parameter tables (declared once, in the
native core), between `<!-- table:NAME -->` and `<!-- /table:NAME -->` markers.

    python tools/docs_tables.py          # rewrite the tables in docs/
    python tools/docs_tables.py --check  # exit 1 naming any table that is out of date
"""

from __future__ import annotations

import argparse
import os
import re
import sys

import musclerig_native as native

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _value(row, key):
    v = row[key]
    if row["kind"] == "enum":
        return row["choices"][int(v)]
    if row["kind"] == "int":
        return str(int(v))
    return f"{v:g}"


def muscle_parameters() -> str:
    lines = ["| parameter | `.mms` key | range | default | thesis | what it does |", "| --- | --- | --- | --- | --- | --- |"]
    for row in native.muscle_parameters():
        unit = f" {row['unit']}" if row["unit"] and row["unit"] not in ("stiffness", "mass", "mass/s") else ""
        doc = row["doc"].replace("|", "/")
        if row["kind"] == "enum":
            doc += ": " + "; ".join(f"`{c}`: {d}" for c, d in zip(row["choices"], row["choice_docs"]))
        if row["flags"] & native.PARAM_DYNAMIC_ONLY:
            doc += " (dynamic mode only)"
        if row["flags"] & native.PARAM_ANIMATED:
            doc += " (animatable)"
        lines.append(f"| {row['label']} (`{row['name']}`) | `{row['mms_key']}` | {row['range']} | "
                     f"{_value(row, 'default')}{unit} | {_value(row, 'thesis')} | {doc} |")
    return "\n".join(lines)


def skin_parameters() -> str:
    lines = ["| setting | `.M` key | range | default | what it does |", "| --- | --- | --- | --- | --- |"]
    for row in native.skin_parameters():
        unit = f" {row['unit']}" if row.get("unit") else ""
        span = row.get("range") or f"{_value(row, 'min')} to {_value(row, 'max')}"
        lines.append(f"| {row['label']} (`{row['name']}`) | `{row.get('model_key', row['name'])}` | {span} | "
                     f"{_value(row, 'default')}{unit} | {row['doc'].replace('|', '/')} |")
    return "\n".join(lines)


TABLES = {"muscle-parameters": muscle_parameters, "skin-parameters": skin_parameters}
_BLOCK = re.compile(r"(<!-- table:(?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- /table:(?P=name) -->)", re.S)


def rewrite(text: str) -> str:
    return _BLOCK.sub(lambda m: m.group(1) + TABLES[m.group("name")]() + "\n" + m.group(4), text)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true")
    args = p.parse_args(argv)
    stale = []
    docs = os.path.join(ROOT, "docs")
    for name in sorted(os.listdir(docs)):
        if not name.endswith(".md"):
            continue
        path = os.path.join(docs, name)
        text = open(path, encoding="utf-8").read()
        new = rewrite(text)
        if new != text:
            stale.append(f"docs/{name}")
            if not args.check:
                open(path, "w", encoding="utf-8").write(new)
    if args.check and stale:
        print(f"out of date (run python tools/docs_tables.py): {', '.join(stale)}")
        return 1
    for name in stale:
        print(f"rewrote the tables in {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
