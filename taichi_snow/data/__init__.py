"""Files shipped inside the package: the scenes (the package taichi_snow.scenes, which is the
repository's top-level scenes/ folder: pyproject.toml's package-dir) and the measured trade table
(taichi_snow/data/trade.json), found with importlib.resources so that they work from a wheel, an
editable install or any other, not only from the source tree.

The package must be installed as files on disk (pip's normal install), since scenes are handed to
Scene.load and to the window by path.

ghia.py holds the published cavity velocities (Ghia, Ghia & Shin 1982) the grid air is validated against.
"""
from importlib import resources
from pathlib import Path

DEFAULT_SCENE = "building"
SEED_SCENES = ("building", "calm", "global_wind", "local_wind", "mover", "sealed")   # the thesis's six scenarios (3.2)


def _root():
    return resources.files("taichi_snow")


def _scenes():
    """The shipped scenes' folder, as a resources Traversable (a Path for a regular install).

    Code run from a source checkout (``python -m pytest`` or ``python -m taichi_snow`` at the
    repository's root puts the tree's taichi_snow/ first on sys.path) takes the checkout's own
    scenes/ beside it: the package taichi_snow.scenes is mapped to that folder only by an install,
    so the tree's taichi_snow/ has no subpackage of that name (and an install of another checkout
    or a wheel would give another copy's scenes)."""
    tree = Path(__file__).resolve().parents[2]
    if (tree / "pyproject.toml").is_file() and (tree / "scenes" / "__init__.py").is_file():
        return tree / "scenes"
    return resources.files("taichi_snow.scenes")


def scenes_dir() -> Path:
    return Path(str(_scenes()))


def scene_names() -> list:
    """The shipped scenes' names, sorted."""
    return sorted(p.name[:-5] for p in _scenes().iterdir() if p.name.endswith(".yaml"))


def scene_path(name: str) -> Path:
    """The shipped scene called `name` (KeyError when there is none)."""
    if name not in scene_names():
        raise KeyError(name)
    return scenes_dir() / f"{name}.yaml"


def trade_text() -> str:
    """The measured trade table, as JSON text."""
    return _root().joinpath("data", "trade.json").read_text()
