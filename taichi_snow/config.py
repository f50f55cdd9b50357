"""The step's configuration, decided once from a scene and its layout (no Taichi fields here).

Every choice that compiles code in or out of the step (`ti.static`) reads this one frozen
object: which integrator, which optional physics, which axes wrap, and how the per-chunk sums
are made. The air model decides its own flags (its `configure`, registered in air/__init__.py);
`Simulation.features` is only a report of it (particles/lattice.features).
"""
from dataclasses import dataclass

from . import air as air_models
from .domain import periodic_axes
from .limits import CHUNKS


@dataclass(frozen=True)
class StepConfig:
    moves_air: bool           # the air is simulated (particles or grid), so the wind sources drive it
    stable: bool              # the stable integrator: exact drag, reaction and wind relaxation
    has_snow: bool
    has_movers: bool          # movers that the air carries (mover particles, or the grid's solid spheres)
    viscous: bool             # the air's optional viscosity
    collides: bool            # solids (walls, buildings, movers) near which flakes respawn
    reacts: bool              # the snow's reaction on the air (2.13)
    periodic: tuple           # per axis
    atomic: bool              # per-chunk sums by float atomics (GPU) rather than serial runs (CPU)
    chunks: int               # runs of the per-chunk sums where they are not atomic

    @property
    def integrator(self) -> str:
        return "stable" if self.stable else "paper"


def common(scene, on_cpu: bool) -> dict:
    """The flags that do not depend on the air model."""
    return dict(stable=scene.time.integrator == "stable", has_snow=scene.snow.count > 0,
                periodic=tuple(bool(p) for p in periodic_axes(scene)), atomic=not on_cpu, chunks=CHUNKS)


def build(scene, layout, on_cpu: bool = True) -> StepConfig:
    return air_models.model_class(air_models.resolve(scene, layout)).configure(scene, layout, on_cpu)
