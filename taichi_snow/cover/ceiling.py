"""The cover's ceilings: per tile of TILE x TILE columns, the highest point at which a flake in that
tile can touch anything in a substep. A flake above its tile's ceiling skips Cover.touch: most of
them, since they fall from high up (at 1M flakes the touch was most of the cover's cost).

A tile's ceiling is the higher of
  - its fixed part: the top of every box whose footprint reaches into the tile, and of the meshes'
    signed distance grid where its footprint does (geometry/field.py: the distance is negative only
    on that grid), kept from the scene;
  - the highest top-surface level of its columns (Cover.level, as the flakes of the substep see it),
    plus the terrain's relief (a landing follows the terrain's slope within a column: the rise from a
    column's centre is at most the relief).
`gather` writes them after the cover's phase has written the levels (and Cover.freeze), from the
levels alone (no atomics); a flake's tile is its column's (Cover.column), the same integer map.
"""
import numpy as np
import taichi as ti

from .. import runtime
from ..runtime import fill

TILE = 8            # columns per side of a tile
NONE = -1e30        # a tile with nothing fixed in it
EDGE = 1e-3         # m: a box's footprint is taken this much wider (float32 against float64 at an edge)
TILE_NS = 2 * TILE * TILE   # per tile and gathering, for choosing serial loops


def fixed_tops(shape, cell, boxes, mesh_box=None) -> np.ndarray:
    """(tiles_x, tiles_z): the highest box top (or the meshes' grid top) reaching into each tile."""
    tiles = tuple(-(-shape[k] // TILE) for k in range(2))
    out = np.full(tiles, NONE)
    span = tuple(TILE * cell[k] for k in range(2))
    solids = [(lo, hi) for lo, hi in boxes] + ([mesh_box] if mesh_box is not None else [])
    for lo, hi in solids:
        r = [(min(max(int(np.floor((lo[a] - EDGE) / span[k])), 0), tiles[k] - 1),
              min(max(int(np.floor((hi[a] + EDGE) / span[k])), 0), tiles[k] - 1)) for k, a in enumerate((0, 2))]
        block = out[r[0][0]:r[0][1] + 1, r[1][0]:r[1][1] + 1]
        np.maximum(block, hi[1], out=block)
    return out


@ti.data_oriented
class Ceiling:
    def __init__(self, cover, boxes, solids=None):
        self.cover = cover
        self.columns = tuple(cover.shape)
        mesh_box = None
        if solids is not None and solids.meshes:
            far = [solids.origin[a] + (solids.shape[a] - 1) * solids.pitch for a in range(3)]
            mesh_box = (tuple(solids.origin), tuple(far))
        fixed = fixed_tops(self.columns, cover.cell, boxes, mesh_box)
        self.shape = fixed.shape
        self.relief = float(np.ptp(solids.solids.heights)) if solids is not None and solids.terrain else 0.0
        self.serial = runtime.serial(self.shape[0] * self.shape[1], TILE_NS)
        self.fixed = runtime.field(float, self.shape)
        self.top = runtime.field(float, self.shape)
        fill(self.fixed, fixed)

    @ti.func
    def above(self, c, y) -> bool:
        """Whether a flake at height y in column c stands above its tile's ceiling."""
        return y > self.top[c[0] // TILE, c[1] // TILE]

    @ti.func
    def gather(self):
        """Every tile's ceiling from its columns' levels (after they are written)."""
        m, n = ti.static(self.columns)
        ti.loop_config(serialize=self.serial)
        for i, k in ti.ndrange(*self.shape):
            h = NONE
            for a, b in ti.ndrange(TILE, TILE):
                c = ti.Vector([i * TILE + a, k * TILE + b])
                if c[0] < m and c[1] < n:
                    h = ti.max(h, self.cover.level[c][0])
            self.top[i, k] = ti.max(self.fixed[i, k], h + ti.static(self.relief))
