"""The package's layers, read from the source with ast, bottom to top:

  base     Taichi-free: the scene files and their schema, the constants and formulas, the limits, the
           air models' registry and their Taichi-free sides, the layout, the step's flags, the
           geometry files, the NumPy reference and metrics (BASE below);
  physics  the kernels: the air models, the snow, the cover, the step, the Simulation (the rest);
  render   the canvas, GGUI and the window (render/);
  app      the command line, the benches, the bake and the exports (APP below).

A module imports only modules of its own layer or lower ones, a base module imports no Taichi, and
there are no import cycles. Every import counts, also those inside functions: a lazy import is
still a dependency. This module is where the layers are declared; README.md states the order."""
import ast

from conftest import ROOT

PACKAGE = "taichi_snow"
BASE = ("", "scene", "physics", "limits", "domain", "backends", "data", "presets", "layout", "config", "air",
        "particles", "grid", "still", "cover", "cover.budget", "cover.maps", "geometry", "geometry.mesh",
        "geometry.solids", "geometry.surfaces", "geometry.terrain", "metrics", "reference", "snowfall")
APP = ("cli", "__main__", "bench", "bake", "export")
ORDER = ("base", "physics", "render", "app")


def modules(root):
    """{dotted module name: file} for every .py under root/PACKAGE (a package is its __init__)."""
    out = {}
    for f in sorted((root / PACKAGE).rglob("*.py")):
        parts = list(f.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = f
    return out


def imports(name, path, known):
    """The known modules that module `name` (at path) imports, anywhere in its body."""
    is_pkg = path.name == "__init__.py"
    here = name.split(".") if is_pkg else name.split(".")[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - (node.level - 1)]
                base = ".".join(base + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in known:          # `import taichi_snow.render.canvas as c` and the like
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    # importing a submodule first runs its packages' __init__ (not the root's, nor this module's own)
    for t in list(found):
        parent = t.rpartition(".")[0]
        while parent != PACKAGE and parent in known and not name.startswith(parent + "."):
            found.add(parent)
            parent = parent.rpartition(".")[0]
    return found


def graph(root):
    mods = modules(root)
    return {m: imports(m, f, mods) for m, f in mods.items()}


def cycles(g):
    """One import cycle per strongly connected component of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(g[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def layer(module) -> str:
    rest = module[len(PACKAGE) + 1:] if module != PACKAGE else ""
    if rest in BASE or any(rest.startswith(b + ".") for b in ("scene", "data")):
        return "base"
    top = rest.split(".")[0]
    if top == "render":
        return "render"
    if top in APP:
        return "app"
    return "physics"


def layer_breaks(g):
    """(module, a module of a higher layer that it imports) pairs."""
    return sorted((m, t) for m, ts in g.items() for t in ts if ORDER.index(layer(t)) > ORDER.index(layer(m)))


def imports_taichi(path) -> bool:
    for n in ast.walk(ast.parse(path.read_text())):
        names = [a.name for a in n.names] if isinstance(n, ast.Import) else \
            [n.module or ""] if isinstance(n, ast.ImportFrom) and n.level == 0 else []
        if any(x.split(".")[0] == "taichi" for x in names):
            return True
    return False


def test_no_import_cycles():
    assert cycles(graph(ROOT)) == []


def test_each_layer_imports_only_its_own_and_lower_layers():
    g = graph(ROOT)
    assert {"taichi_snow.simulation", "taichi_snow.presets", "taichi_snow.cli"} <= set(g)
    assert {layer(m) for m in g} == set(ORDER)
    assert layer_breaks(g) == []


def test_the_base_layer_imports_no_taichi_and_every_name_in_it_is_a_module():
    mods = modules(ROOT)
    base = [m for m in mods if layer(m) == "base"]
    for name in BASE:     # a stale name (a module that moved) would silently widen a layer
        assert (f"{PACKAGE}.{name}" if name else PACKAGE) in mods, name
    assert [m for m in base if imports_taichi(mods[m])] == []
    assert {"taichi_snow.simulation", "taichi_snow.snow", "taichi_snow.grid.grid_air"}.isdisjoint(base)


def test_presets_hold_no_taichi_and_no_simulation():
    src = (ROOT / PACKAGE / "presets.py").read_text()
    names = {a.name for n in ast.walk(ast.parse(src)) if isinstance(n, (ast.Import, ast.ImportFrom))
             for a in n.names} | {n.module for n in ast.walk(ast.parse(src)) if isinstance(n, ast.ImportFrom)}
    assert not names & {"taichi", "simulation", "Simulation", "bench", "trade"}


def _package(tmp_path, files):
    for rel, text in files.items():
        p = tmp_path / PACKAGE / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return graph(tmp_path)


def test_the_checks_catch_a_cycle_and_a_layer_break(tmp_path):
    """The checker itself: the cycle simulation -> presets -> bench.trade -> simulation that the
    package once had (with a lazy import), a physics module importing the renderer, and a base
    module importing the physics lazily."""
    g = _package(tmp_path, {
        "__init__.py": "",
        "simulation.py": "def f():\n    from .presets import apply\n",
        "presets.py": "from .bench.trade import POINTS\n",
        "bench/__init__.py": "",
        "bench/trade.py": "from ..simulation import Simulation\nfrom .. import metrics\n",
        "metrics.py": "import numpy\n",
        "snow.py": "from taichi_snow.render.canvas import draw\n",
        "render/__init__.py": "from .canvas import draw\n",
        "render/canvas.py": "from ..snow import x\n",
        "config.py": "def f():\n    from .snow import y\n",
    })
    assert g["taichi_snow.bench.trade"] == {"taichi_snow.simulation", "taichi_snow.metrics"}
    assert g["taichi_snow.snow"] == {"taichi_snow.render.canvas", "taichi_snow.render"}
    assert cycles(g) == [["taichi_snow.bench.trade", "taichi_snow.presets", "taichi_snow.simulation"],
                         ["taichi_snow.render", "taichi_snow.render.canvas", "taichi_snow.snow"]]
    assert layer_breaks(g) == [("taichi_snow.config", "taichi_snow.snow"),
                               ("taichi_snow.presets", "taichi_snow.bench"),
                               ("taichi_snow.presets", "taichi_snow.bench.trade"),
                               ("taichi_snow.snow", "taichi_snow.render"),
                               ("taichi_snow.snow", "taichi_snow.render.canvas")]
    assert layer("taichi_snow.presets") == "base" and layer("taichi_snow.bench.trade") == "app"
