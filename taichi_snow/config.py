"""The step's configuration, decided once from a scene and its layout (no Taichi fields here).

Every choice that compiles code in or out of the step (`ti.static`) reads this one frozen
object: which integrator, which optional physics, which axes wrap, and how the per-chunk sums
are made. `Simulation.features` is only a report of it (lattice.features).
"""
from dataclasses import dataclass

import numpy as np

from .domain import periodic_axes
from .limits import CHUNKS
from .particles import lattice



@dataclass(frozen=True)
class StepConfig:
    grid: bool                # the air is the grid fluid (air.model: grid; grid/), not particles
    stable: bool              # the stable integrator: exact drag, reaction and wind relaxation
    has_air: bool             # air particles (False: the conventional foil, drag against jitter)
    has_snow: bool
    has_movers: bool
    viscous: bool             # the optional pairwise viscosity
    wind_kinds: tuple         # of "global", "local" present in the scene
    gusts: bool
    collides: bool            # solid air (walls, buildings, movers) near which flakes respawn
    reacts: bool              # the snow's reaction on the air (2.13)
    periodic: tuple           # per axis
    atomic: bool              # per-chunk sums by float atomics (GPU) rather than serial runs (CPU)
    chunks: int               # runs of the per-chunk sums where they are not atomic

    @property
    def moves_air(self) -> bool:
        """The air is simulated (particles or grid), so the wind sources drive it."""
        return self.has_air or self.grid

    @property
    def integrator(self) -> str:
        return "stable" if self.stable else "paper"


def build(scene, layout, on_cpu: bool = True) -> StepConfig:
    if scene.air.model == "grid":
        return _grid(scene, on_cpu)
    has_air = scene.air.model == "particles" and len(layout.air_pos) > 0
    solid = np.isin(layout.air_kind, (lattice.BUILDING, lattice.MOVER, lattice.WALL))
    return StepConfig(
        grid=False,
        stable=scene.time.integrator == "stable",
        has_air=has_air,
        has_snow=scene.snow.count > 0,
        has_movers=has_air and bool(scene.movers),
        viscous=has_air and scene.air.viscosity > 0,
        wind_kinds=tuple(k for k in ("global", "local") if any(w.type == k for w in scene.wind)) if has_air else (),
        gusts=has_air and any(w.gust is not None for w in scene.wind),
        collides=has_air and bool(np.any(solid)),
        reacts=has_air and scene.snow.reaction > 0 and scene.snow.count > 0 and layout.n_free > 0,
        periodic=tuple(bool(p) for p in periodic_axes(scene)),
        atomic=not on_cpu,
        chunks=CHUNKS,
    )


def _grid(scene, on_cpu: bool) -> StepConfig:
    """The grid air: no air particles; the wind, buildings, movers and reaction act on the grid."""
    return StepConfig(
        grid=True,
        stable=scene.time.integrator == "stable",
        has_air=False,
        has_snow=scene.snow.count > 0,
        has_movers=bool(scene.movers),
        viscous=scene.air.kinematic_viscosity > 0,
        wind_kinds=tuple(k for k in ("global", "local") if any(w.type == k for w in scene.wind)),
        gusts=any(w.gust is not None for w in scene.wind),
        collides=bool(scene.buildings) or bool(scene.movers),
        reacts=scene.snow.reaction > 0 and scene.snow.count > 0,
        periodic=tuple(bool(p) for p in periodic_axes(scene)),
        atomic=not on_cpu,
        chunks=CHUNKS,
    )
