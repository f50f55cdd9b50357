"""The seed's particle air (`air.model: particles`), one implementation of the air interface (air/base.py).

- particle_air.py: ParticleAir, the free particles, the repulsion (2.6-2.10), the flakes' drag
  and reaction over snow-air pairs (2.11, 2.13) and the near-surface wind for the cover;
- movers.py: the mover particles, placed on their paths (paths.py) every substep;
- weights.py: the two weight functions w1 (2.1) and w2 (2.3).
"""

# The model's Taichi-free side, read by the registry (air/__init__.py) before anything is built.
import math

IMPLEMENTATION = "taichi_snow.particles.particle_air:ParticleAir"
LATTICE = True          # its air particles start on the lattice (layout.py)


def configure(scene, layout, on_cpu):
    """The step's flags (config.StepConfig) of a scene on the particle air."""
    import numpy as np

    from ..config import StepConfig, common
    from ..layout import BUILDING, MOVER, WALL
    solid = np.isin(layout.air_kind, (BUILDING, MOVER, WALL))
    return StepConfig(moves_air=True, has_movers=bool(scene.movers), viscous=scene.air.viscosity > 0,
                      collides=bool(np.any(solid)),
                      reacts=scene.snow.reaction > 0 and scene.snow.count > 0 and layout.n_free > 0,
                      **common(scene, on_cpu))


def feature_tags(scene) -> list:
    return ["air"]


def speed_scales(scene, alpha=None) -> dict:
    """The air's wave speed, omega x spacing with omega^2 = alpha x NEIGHBOURS (the repulsion's spring;
    alpha: the live repulsion, else the scene's)."""
    from ..physics import NEIGHBOURS
    alpha = scene.air.repulsion if alpha is None else float(alpha)
    return {"air waves": math.sqrt(max(alpha, 0.0) * NEIGHBOURS) * float(scene.domain.spacing)}


def estimate(cells, spacing, sides, air_reach, snow_count, snow_reach, collision_distance, extra_air, **_) -> dict:
    """Bytes of the particle air's fields (limits.estimate): its particles with their per-chunk sums, the
    repulsion's bins and the snow's two bins."""
    from ..limits import AIR_BYTES, CELL_BYTES, CHUNKS, FREE_CHUNK_BYTES, domain_box, grid_cells
    size, periodic = domain_box(cells, spacing, sides)
    cd = 0.5 * spacing if collision_distance is None else collision_distance
    query = max(snow_reach * spacing, cd)
    n_air = math.prod(cells) + extra_air
    return {"domain.cells": n_air * (AIR_BYTES + CHUNKS * FREE_CHUNK_BYTES),
            "air.reach": grid_cells(size, air_reach * spacing, periodic) * CELL_BYTES,
            "snow.reach": 2 * grid_cells(size, query, periodic) * CELL_BYTES}   # the air's snow bins and the sort's


def counts(cells, spacing, sides, air_reach, snow_reach, collision_distance, extra_air, **_) -> dict:
    """The counts its kernels index with 32-bit ints (limits.counts)."""
    from ..limits import MAX_CELLS, MAX_PARTICLES, domain_box, grid_cells
    size, periodic = domain_box(cells, spacing, sides)
    cd = 0.5 * spacing if collision_distance is None else collision_distance
    return {"domain.cells": (math.prod(cells) + extra_air, MAX_PARTICLES, "air particles"),
            "air.reach": (grid_cells(size, air_reach * spacing, periodic), MAX_CELLS,
                          "grid cells (air.reach * domain.spacing per cell)"),
            "snow.reach": (grid_cells(size, max(snow_reach * spacing, cd), periodic), MAX_CELLS,
                           "grid cells (snow.reach * domain.spacing per cell)")}
LAYERS_NOTE = ""                 # what `check` adds to the fixed layers


def summary(scene, counts) -> str:
    """The air's line of `taichi-snow check`: the lattice's particles by kind (layout.counts_line)."""
    from ..layout import counts_line
    return counts_line(counts)
