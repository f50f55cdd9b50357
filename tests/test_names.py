"""The layout names things once: no two modules share a name, every package's docstring lists its
modules, and the source carries no references that went stale (a file that moved, a tracker's numbers)."""
import re
from collections import Counter

from conftest import ROOT

PKG = ROOT / "taichi_snow"


def modules():
    return [p for p in PKG.rglob("*.py") if p.name != "__init__.py" and "__pycache__" not in p.parts]


def test_no_two_modules_share_a_name():
    names = Counter(p.stem for p in modules())
    assert {n: c for n, c in names.items() if c > 1} == {}
    packages = {p.parent.name for p in PKG.rglob("__init__.py") if p.parent != PKG}
    assert packages.isdisjoint(names), "a package and a module of the same name"


def test_every_package_docstring_names_its_modules():
    missing = {}
    for init in PKG.rglob("__init__.py"):
        if init.parent == PKG or "__pycache__" in init.parts:
            continue
        doc = init.read_text().split('"""')[1]
        mods = sorted(p.name for p in init.parent.glob("*.py") if p.name != "__init__.py")
        gone = [m for m in mods if m not in doc]
        if gone:
            missing[str(init.relative_to(ROOT))] = gone
    assert missing == {}


def test_no_stale_references_in_the_source_and_the_tests():
    """(test_docs.py holds the docs' own checker of these words, so it names them.)"""
    stale = re.compile(r"\bMODEL\.md\b|\bGRID\.md\b|\bissue \d+|\bissue #?\d+|\(issue\b|\bitem \d+\b")
    found = []
    for p in list(PKG.rglob("*.py")) + list((ROOT / "tests").glob("*.py")):
        if p.name in ("test_names.py", "test_docs.py") or "__pycache__" in p.parts:
            continue
        for k, line in enumerate(p.read_text().splitlines(), 1):
            if stale.search(line) and "shared/MODEL.md" not in line:
                found.append(f"{p.relative_to(ROOT)}:{k}: {line.strip()}")
    assert found == []
