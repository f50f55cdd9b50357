"""The step's configuration, decided once from a scene and its layout (no Taichi fields here).

Every choice that compiles code in or out of the step (`ti.static`) reads this one frozen
object: which integrator, which optional physics, which axes wrap, and how the per-chunk sums
are made. The air model decides its own flags (its `configure`, registered in air/__init__.py);
`features` reports it (Simulation.features, `taichi-snow check`).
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


def features(scene, layout, cfg=None) -> list:
    """What a scene uses; everything else is compiled out and not allocated. The air model names
    itself first (its `feature_tags`)."""
    model = air_models.spec(air_models.resolve(scene, layout))
    cfg = cfg or model.configure(scene, layout, True)
    f = list(model.feature_tags(scene))
    if cfg.moves_air:
        f += ["viscosity"] if cfg.viscous else []
        f += [name for name, on in (("global_wind", any(w.type == "global" for w in scene.wind)),
                                    ("boundary_layer", any(w.type == "boundary_layer" for w in scene.wind)),
                                    ("local_wind", any(w.type == "local" for w in scene.wind)),
                                    ("gusts", any(w.gust is not None for w in scene.wind)),
                                    ("wind_velocity", any(w.velocity is not None for w in scene.wind)),
                                    ("reaction", cfg.reacts), ("buildings", bool(scene.buildings)),
                                    ("meshes", scene.has_meshes), ("terrain", scene.terrain is not None),
                                    ("movers", bool(scene.movers)), ("walls", scene.domain.sides == "walls"),
                                    ("open_sides", scene.domain.sides == "open"),
                                    ("collision", cfg.collides)) if on]
    if scene.cover is not None:
        f.append("cover")
    return f


def build(scene, layout, on_cpu: bool = True) -> StepConfig:
    return air_models.spec(air_models.resolve(scene, layout)).configure(scene, layout, on_cpu)
