"""The key tables of ``scenes/README.md``, made from the schema.

    python -m taichi_snow.scene.tables --markdown   # print every section's table
    python -m taichi_snow.scene.tables --write      # put them in the README, between its
                                                    # <!-- keys:SECTION --> and <!-- /keys --> markers
"""
import argparse
import re
import sys
from pathlib import Path

from .schema import SECTIONS, Key

_KIND_WORDS = {"number": "number", "integer": "integer", "string": "string", "bool": "`true` / `false`",
               "vec3": "vector", "cells": "3 integers >= 1", "layers": "list, subset of `[bottom, top]`",
               "path": "list of >= 2 points (vectors)", "box": "box", "sphere": "sphere",
               "gust": "`{period, amplitude}`", "erosion": "`{threshold or friction_threshold, rate}`"}


def _num(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _yaml(v) -> str:
    if v is None:
        return "none"
    if isinstance(v, bool):
        return "`true`" if v else "`false`"
    if isinstance(v, str):
        return f"`{v!r}`".replace("'", '"') if v == "" else f"`{v}`"
    if isinstance(v, (tuple, list)):
        return "`[" + ", ".join(_num(x) for x in v) + "]`"
    return f"`{v!r}`"


def type_text(k: Key) -> str:
    """The README's type column for a key."""
    if k.kind == "choice":
        words = [f"`{o}`" for o in k.options]
        text = ", ".join(words[:-1]) + " or " + words[-1] if len(words) > 1 else words[0]
    else:
        text = _KIND_WORDS[k.kind]
    b = k.bounds()
    if "ge" in b and "le" in b:
        text += f" in [{_num(b['ge'])}, {_num(b['le'])}]"
    elif "gt" in b and "lt" in b:
        text += f" in ({_num(b['gt'])}, {_num(b['lt'])})"
    else:
        for op, name in ((">", "gt"), (">=", "ge"), ("<", "lt"), ("<=", "le")):
            if name in b:
                text += f" {op} {_num(b[name])}"
    if k.required:
        text += ", required"
    if k.note:
        text += f", {k.note}"
    if k.unit:
        text += f", {k.unit}"
    return text


def default_text(k: Key) -> str:
    if k.shown is not None:
        return k.shown
    return "-" if k.required else _yaml(k.default)


def markdown(section: str) -> str:
    """The README table of one section."""
    rows = ["| key | type | default | meaning |", "|---|---|---|---|"]
    for k in SECTIONS[section]:
        rows.append(f"| `{k.name}` | {type_text(k)} | {default_text(k)} | {k.meaning} |")
    return "\n".join(rows)


_MARKED = re.compile(r"(<!-- keys:(?P<section>[a-z]*) -->\n)(.*?)(\n<!-- /keys -->)", re.S)


def fill_readme(text: str) -> str:
    """``text`` with every marked table replaced by the one made from the schema."""
    return _MARKED.sub(lambda m: m.group(1) + markdown(m.group("section")) + m.group(4), text)


def readme_path() -> Path:
    from .. import data
    return data.scenes_dir() / "README.md"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m taichi_snow.scene.tables", description=__doc__.splitlines()[0])
    p.add_argument("--markdown", action="store_true", help="print every section's key table")
    p.add_argument("--write", action="store_true", help="rewrite the tables in scenes/README.md")
    args = p.parse_args(argv)
    if args.write:
        path = readme_path()
        path.write_text(fill_readme(path.read_text(encoding="utf-8")), encoding="utf-8")
        print(f"wrote {path}")
    if args.markdown or not args.write:
        for section in SECTIONS:
            print(f"### {section or 'top level'}\n\n{markdown(section)}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
