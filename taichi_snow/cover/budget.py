"""How much snow a flake carries, decided once from the scene, in plain NumPy (no Taichi).

The cover holds whole quanta of snow: each flake carries `quanta` of them, each `quantum` cubic
metres of settled snow. Sums of integers are exact and do not depend on their order, so the
deposit, done by many threads at once, is the same on any machine and thread count, and mass is
conserved exactly: snow on the cover + snow carried by the flakes = snowfall delivered.

The share is set by `cover.rate`, the depth that open flat ground gains in calm air in steady
state. There a flake spawned at height y over a surface at height s lands after (y - s) / v (v the
fall speed) and respawns, so the `count` flakes land at `count * v / fall` per second, with
`fall = y_mean - s_mean` (y_mean the spawn box's middle, s_mean the mean height of the surfaces
under its footprint: the ground and the roofs), and each carries `rate * A * fall / (count * v)`
(A the spawn box's footprint; rate in metres per simulated second: the scene's cm per hour, times
`accelerate`). Every upward surface then gains `rate` in calm air, roofs included.
"""
import math
from dataclasses import dataclass

import numpy as np

from .. import physics

QUANTA_PER_FLAKE = 4096      # the finest split of a flake's load between columns
MIN_QUANTA = 16              # below this a flake's splat would be too coarse
COLUMN_MAX = 2**31 - 1       # quanta a column holds (i32)
MAX_COLUMNS = 4096 * 4096


def columns(size, cell):
    """(m_x, m_z) columns of (c_x, c_z) metres that tile the footprint exactly."""
    m = tuple(max(1, int(round(float(size[a]) / float(cell)))) for a in (0, 2))
    return m, (float(size[0]) / m[0], float(size[2]) / m[1])


def fall_speed(snow, spacing) -> float:
    """The still-air fall speed: `fall_speed`, or g / (b n pi r_e^3 / 3) from `drag` (snow.py)."""
    if snow["fall_speed"] is not None:
        return float(snow["fall_speed"])
    return physics.fall_speed(float(snow["drag"]), float(snow["reach"]), float(spacing))


@dataclass(frozen=True)
class Budget:
    shape: tuple          # (m_x, m_z) columns
    cell: tuple           # (c_x, c_z) metres
    flake_volume: float   # m^3 of settled snow a flake carries
    quanta: int           # per flake
    rate: float           # m of depth per simulated second on open calm ground
    fall_speed: float     # m/s, the flakes' still-air fall speed

    @property
    def quantum(self) -> float:
        return self.flake_volume / self.quanta

    @property
    def depth_per_quantum(self) -> float:
        return self.quantum / (self.cell[0] * self.cell[1])

    @property
    def capacity(self) -> float:
        """The deepest snow a column can hold, in metres."""
        return COLUMN_MAX * self.depth_per_quantum


def roofs(boxes, shape, cell):
    """base (m_x, m_z): the height of each column's top surface, the highest box top over the
    boxes whose footprint holds the column's centre (0: the ground); and per box the columns its
    roof covers, (i0, i1, k0, k1) inclusive: a box narrower than a column gets the one column
    that holds its centre (so no roof is lost, as the grid air does with its cells)."""
    base = np.zeros(shape, np.float64)
    ranges = []
    cx = (np.arange(shape[0]) + 0.5) * cell[0]
    cz = (np.arange(shape[1]) + 0.5) * cell[1]
    for lo, hi in boxes:
        ix = np.nonzero((cx >= lo[0]) & (cx <= hi[0]))[0]
        iz = np.nonzero((cz >= lo[2]) & (cz <= hi[2]))[0]
        if len(ix) == 0:
            ix = np.array([min(int(0.5 * (lo[0] + hi[0]) / cell[0]), shape[0] - 1)])
        if len(iz) == 0:
            iz = np.array([min(int(0.5 * (lo[2] + hi[2]) / cell[1]), shape[1] - 1)])
        r = (int(ix[0]), int(ix[-1]), int(iz[0]), int(iz[-1]))
        ranges.append(r)
        sub = base[r[0]:r[1] + 1, r[2]:r[3] + 1]
        np.maximum(sub, float(hi[1]), out=sub)
    return base, ranges


def mean_surface(base, cell, lo, hi) -> float:
    """The mean height of the top surfaces under the box lo-hi's footprint (columns by centre)."""
    cx = (np.arange(base.shape[0]) + 0.5) * cell[0]
    cz = (np.arange(base.shape[1]) + 0.5) * cell[1]
    sel = base[np.ix_((cx >= lo[0]) & (cx <= hi[0]), (cz >= lo[2]) & (cz <= hi[2]))]
    return float(sel.mean()) if sel.size else 0.0


def flight(base, cell, spawn_lo, spawn_hi):
    """(A, fall): the spawn box's x-z footprint (m^2) and the mean height a flake falls from it, its
    middle less the mean of the surfaces `base` (m_x, m_z heights on columns of `cell`) under it."""
    area = (float(spawn_hi[0]) - float(spawn_lo[0])) * (float(spawn_hi[2]) - float(spawn_lo[2]))
    fall = 0.5 * (float(spawn_lo[1]) + float(spawn_hi[1])) - mean_surface(base, cell, spawn_lo, spawn_hi)
    return area, fall


def plan(cover, snow, size, spacing, spawn_lo, spawn_hi, boxes=(), ground=None):
    """The Budget of a scene, or (key, reason) where the scene's numbers leave no sensible one.
    `cover` and `snow` are the validated sections (mappings of key -> value), `boxes` the
    buildings as (min, max) pairs; `ground` the columns' base heights without the boxes (the
    terrain and the mesh roofs; None: flat ground)."""
    shape, cell = columns(size, cover["cell"])
    if shape[0] * shape[1] > MAX_COLUMNS:
        return "cover.cell", (f"{cover['cell']:g} m makes {shape[0]} x {shape[1]} columns, more than "
                              f"{MAX_COLUMNS} (4096 x 4096): take a larger cell")
    if snow["count"] <= 0:
        return "cover", "a cover needs snow: snow.count is 0"
    base, _ = roofs(boxes, shape, cell)
    if ground is not None:
        if ground.shape != base.shape:   # a terrain's own grid: its heights at the columns' centres
            from ..geometry.terrain import height_at
            cx, cz = np.meshgrid((np.arange(shape[0]) + 0.5) * cell[0], (np.arange(shape[1]) + 0.5) * cell[1],
                                 indexing="ij")
            ground = height_at(ground, size, cx, cz)
        base = np.maximum(base, ground)
    area, fall = flight(base, cell, spawn_lo, spawn_hi)
    if fall <= 0.0:
        return "snow.spawn", ("the spawn box lies no higher than the surfaces under it: the snow would have "
                              "no height to fall onto the cover")
    v = fall_speed(snow, spacing)
    if not math.isfinite(v) or v <= 0:
        return "snow.drag", "a cover needs a finite fall speed (drag > 0)"
    if area <= 0.0:
        return "snow.spawn", "the spawn box has no x-z area: no snowfall would reach the cover"
    rate = float(cover["rate"]) / 100.0 / 3600.0 * float(cover["accelerate"])
    volume = rate * area * fall / (int(snow["count"]) * v)
    # quanta: as many as fit while a column can still hold snow as deep as the domain is high
    fit = COLUMN_MAX * volume / (cell[0] * cell[1] * float(size[1]))
    q = QUANTA_PER_FLAKE
    while q > MIN_QUANTA and q > fit:
        q //= 2
    if q > fit:
        return "cover.cell", (f"{cover['cell']:g} m columns with {snow['count']} flakes leave a flake's share too "
                              f"small to split ({volume:.3g} m^3): take a larger cell or fewer flakes")
    return Budget(shape, cell, volume, q, rate, v)


def plan_for(scene, ground=None) -> Budget:
    """The Budget of a validated Scene (validation has already turned away scenes without one)."""
    d = scene.domain
    snow = {"count": scene.snow.count, "fall_speed": scene.snow.fall_speed, "drag": scene.snow.drag,
            "reach": scene.snow.reach}
    cover = {"cell": scene.cover.cell, "rate": scene.cover.rate, "accelerate": scene.cover.accelerate}
    out = plan(cover, snow, d.size, d.spacing, scene.snow.spawn.min, scene.snow.spawn.max, scene.boxes(), ground)
    if not isinstance(out, Budget):
        raise ValueError(f"{scene.source}: {out[0]}: {out[1]}")
    return out
