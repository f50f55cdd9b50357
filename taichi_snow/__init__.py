"""taichi-snow: real-time snowfall that feels the wind, in Taichi.

`from taichi_snow import Scene, Simulation` works as usual; the names are imported on first use, so
that the command line answers `--help`, `scenes`, `check` and bad flags without starting Taichi.
"""
import importlib
import os

# Taichi prints a banner on stdout at import; stdout belongs to our --json output.
os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")

_HOME = {"Scene": "scene", "SceneError": "scene", "Simulation": "simulation", "SimulationDiverged": "watchdog"}
__all__ = list(_HOME)


def __getattr__(name):
    if name in _HOME:
        return getattr(importlib.import_module(f".{_HOME[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
