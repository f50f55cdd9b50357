"""Files shipped inside the package: the scenes (taichi_snow/scenes/) and the measured trade table
(taichi_snow/data/trade.json), found with importlib.resources so that they work from a wheel or any
install, not only from the source tree.

The package must be installed as files on disk (pip's normal install), since scenes are handed to
Scene.load and to the window by path.
"""
from importlib import resources
from pathlib import Path

DEFAULT_SCENE = "building"


def _root():
    return resources.files("taichi_snow")


def scenes_dir() -> Path:
    return Path(str(_root().joinpath("scenes")))


def scene_names() -> list:
    """The shipped scenes' names, sorted."""
    return sorted(p.name[:-5] for p in _root().joinpath("scenes").iterdir() if p.name.endswith(".yaml"))


def scene_path(name: str) -> Path:
    """The shipped scene called `name` (KeyError when there is none)."""
    if name not in scene_names():
        raise KeyError(name)
    return scenes_dir() / f"{name}.yaml"


def trade_text() -> str:
    """The measured trade table, as JSON text."""
    return _root().joinpath("data", "trade.json").read_text()
