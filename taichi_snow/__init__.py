"""taichi-snow: real-time snowfall that feels the wind, in Taichi."""
import os

# Taichi prints a banner on stdout at import; stdout belongs to our --json output.
os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")

from .scene import Scene, SceneError  # noqa: E402,F401
from .simulation import Simulation  # noqa: E402,F401
from .watchdog import SimulationDiverged  # noqa: E402,F401

__all__ = ["Scene", "SceneError", "Simulation", "SimulationDiverged"]
