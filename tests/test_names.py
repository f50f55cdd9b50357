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


def test_the_readmes_layout_is_the_map_of_the_folders():
    """Every .py and folder the README's Layout block names exists (under taichi_snow/ when indented),
    and it names every module and subpackage at the package's top and every top-level folder."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text.split("## Layout\n\n```\n", 1)[1].split("```", 1)[0]
    named, missing = set(), []
    for line in block.splitlines():
        base = PKG if line.startswith("  ") else ROOT
        tokens = re.findall(r"[\w.]+/|\b\w+\.(?:py|toml|md)\b", line)
        for k, token in enumerate(tokens):
            # a folder's line names its own modules after it: scene/ ... schema.py
            where = base / tokens[0] if k and tokens[0].endswith("/") and token.endswith(".py") else base
            named.add((where, token.rstrip("/")))
            if not (where / token).exists():
                missing.append(token)
    assert missing == []
    top = {p.name for p in PKG.glob("*.py") if p.name not in ("__init__.py", "__main__.py")}
    top |= {p.name for p in PKG.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    assert top - {name for base, name in named if base == PKG} == set()
    folders = {p.name for p in ROOT.iterdir() if p.is_dir() and not p.name.startswith(".") and
               not p.name.endswith(".egg-info") and p.name not in ("build", "out", "__pycache__")}
    assert folders - {name for base, name in named if base == ROOT} == set()


def test_each_physical_constant_and_list_is_declared_once():
    """Gravity, the air's density, von Karman's constant, the lists of air models, schemes and backends
    and the substep and chunk limits: one assignment each in the package."""
    once = {"GRAVITY": "physics.py", "RHO_AIR": "physics.py", "KAPPA": "physics.py", "NEIGHBOURS": "physics.py",
            "ADVECTIONS": "scene/schema.py", "ARCHS": "backends.py", "MAX_SUBSTEPS": "limits.py", "CHUNKS": "limits.py",
            "MODELS": "air/__init__.py", "SEED_SCENES": "data/__init__.py"}
    where = {name: [] for name in once}
    literals = []
    for p in PKG.rglob("*.py"):
        text = p.read_text()
        for name in once:
            if re.search(rf"^{name} = ", text, re.M):
                where[name].append(str(p.relative_to(PKG)))
        if p.name != "physics.py" and re.search(r"(?<![\d.])9\.81(?!\d)", text):
            literals.append(str(p.relative_to(PKG)))
    assert where == {name: [f] for name, f in once.items()}
    assert literals == []
