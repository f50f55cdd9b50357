"""The grid air's wind as arrows on a horizontal slice, decided once for both renderers.

The input is what Simulation.snapshot() gives on a grid: ``grid_vel`` (nx, ny, nz, 3), the
cell-centred velocity, cell (i, j, k) centred at ((i, j, k) + 0.5) h with h = size / (nx, ny, nz),
and ``grid_solid`` (nx, ny, nz) bool. The slice is the layer of cells whose centres are nearest the
asked height (so the arrows sit at the height of the velocities they show). Where the grid has more
than MAX_ARROWS cells a side, blocks of s x s cells are averaged over their fluid cells into one arrow
(s the least stride that fits). An arrow is centred on its cell (block), points along the velocity
(the full 3-vector) and is scaled so that the fastest in the slice is ARROW_CELLS cells long; solid
cells get no arrow. Each arrow is 3 segments (the shaft and a head of two barbs) with a speed level
0..1 (speed / the slice's fastest) that picks its colour on the ramp WIND_SLOW -> WIND_FAST. The
slice's outline (4 segments at its height) is drawn in the frame's colour.
"""
import numpy as np

from . import palette

MAX_ARROWS = 48           # arrows a side at most; finer grids are block-averaged
ARROW_CELLS = 0.8         # the fastest arrow is this many cells (blocks) long (a gap between them)
HEAD = 0.35               # the head's length, a share of the arrow's
HEAD_SPREAD = 0.5         # each barb's sideways reach, a share of the head's length
SEGMENTS_PER_ARROW = 3
OUTLINE_SEGMENTS = 4
LEVELS = 255              # speed levels the canvas keeps (0 .. LEVELS - 1)
BUILDING_MID = 0.5        # the default slice: this share of the tallest building's height ...
DOMAIN_SHARE = 0.25       # ... or, with no buildings, this share of the domain's height


def default_slice_height(scene) -> float:
    """Metres: half the tallest building's height (through the block and its lee), else a quarter of
    the domain's height."""
    if scene.boxes():
        return BUILDING_MID * max(float(hi[1]) for _, hi in scene.boxes())
    return DOMAIN_SHARE * float(scene.domain.size[1])


def grid_wind(sim):
    """The grid's {"grid_vel", "grid_solid"} of a Simulation (the keys of its snapshot), or None when
    its air is not a grid. Read from the grid air itself: no copy of the snow, as snapshot() makes."""
    return sim.air.wind_field()


def stride(shape) -> int:
    """Cells per arrow along x and z: the least s with ceil(n / s) <= MAX_ARROWS on both."""
    return max(1, -(-max(int(shape[0]), int(shape[2])) // MAX_ARROWS))


def capacity(shape) -> int:
    """The most segments wind_slice() can return for a grid of this shape."""
    s = stride(shape)
    return -(-int(shape[0]) // s) * -(-int(shape[2]) // s) * SEGMENTS_PER_ARROW + OUTLINE_SEGMENTS


def slice_layer(shape, size, height):
    """The layer j whose cell centres are nearest `height`, and their height (j + 0.5) hy."""
    ny = int(shape[1])
    hy = float(size[1]) / ny
    j = int(np.clip(np.floor(float(height) / hy), 0, ny - 1)) if np.isfinite(height) else 0
    return j, (j + 0.5) * hy


def _blocks(vel, fluid, s):
    """Block averages over fluid cells of the (nx, nz, 3) slice, and which blocks hold any fluid."""
    nx, nz = fluid.shape
    bx, bz = -(-nx // s), -(-nz // s)
    v = np.zeros((bx * s, bz * s, 3))
    w = np.zeros((bx * s, bz * s))
    v[:nx, :nz] = np.where(fluid[..., None], vel, 0.0)
    w[:nx, :nz] = fluid
    vs = v.reshape(bx, s, bz, s, 3).sum(axis=(1, 3))
    ws = w.reshape(bx, s, bz, s).sum(axis=(1, 3))
    return vs / np.maximum(ws, 1.0)[..., None], ws > 0


def wind_slice(grid, size, height):
    """The arrows of the slice nearest `height`: a dict with
    segments (m, 2, 3) float64 (shafts and barbs, then the outline), level (m,) in 0..1 (the
    arrow's speed over the slice's fastest; -1 for the outline), layer j, y (metres), stride s,
    max_speed (m/s, the fastest arrow) and arrows (how many)."""
    vel = np.asarray(grid["grid_vel"], float)
    solid = np.asarray(grid["grid_solid"], bool)
    nx, ny, nz = vel.shape[:3]
    size = np.asarray(size, float)
    h = size / np.array([nx, ny, nz], float)
    j, y = slice_layer((nx, ny, nz), size, height)
    s = stride((nx, ny, nz))
    bv, fluid = _blocks(vel[:, j], ~solid[:, j], s)
    bh = h[[0, 2]] * s                                          # a block's sides (x, z)
    ii, kk = np.nonzero(fluid)
    centre = np.stack([np.minimum((ii + 0.5) * bh[0], size[0]), np.full(len(ii), y),
                       np.minimum((kk + 0.5) * bh[1], size[2])], axis=1)
    v = bv[ii, kk]
    speed = np.linalg.norm(v, axis=1)
    finite = np.isfinite(speed)                                 # a blown-up cell draws nothing
    top = float(speed[finite].max()) if finite.any() else 0.0
    keep = finite & (speed > 0.0)
    centre, v, speed = centre[keep], v[keep], speed[keep]
    scale = ARROW_CELLS * float(bh.min()) / top if top > 0.0 else 0.0
    d = v * scale
    tail, tip = centre - 0.5 * d, centre + 0.5 * d
    length = np.linalg.norm(d, axis=1, keepdims=True)
    along = d / np.maximum(length, 1e-300)
    side = np.cross(along, [0.0, 1.0, 0.0])
    flat = np.linalg.norm(side, axis=1) < 1e-6                  # a vertical arrow: barbs along x
    side[flat] = [1.0, 0.0, 0.0]
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    back = tip - HEAD * length * along
    spread = HEAD * HEAD_SPREAD * length * side
    arrows = np.stack([np.stack([tail, tip], 1), np.stack([tip, back + spread], 1),
                       np.stack([tip, back - spread], 1)], axis=1).reshape(-1, 2, 3)
    c = np.array([[0.0, y, 0.0], [size[0], y, 0.0], [size[0], y, size[2]], [0.0, y, size[2]]])
    outline = np.stack([c, np.roll(c, -1, axis=0)], axis=1)
    level = np.repeat(speed / top if top > 0.0 else speed, SEGMENTS_PER_ARROW)
    return {"segments": np.concatenate([arrows, outline]), "level": np.concatenate([level, -np.ones(4)]),
            "layer": j, "y": y, "stride": s, "max_speed": top, "arrows": len(v)}


def level_colour(level):
    """RGB (n, 3) of speed levels in 0..1 on the ramp WIND_SLOW -> WIND_FAST; the outline (-1) FRAME."""
    lv = np.clip(np.asarray(level, float), 0.0, 1.0)[:, None]
    col = np.asarray(palette.WIND_SLOW) * (1.0 - lv) + np.asarray(palette.WIND_FAST) * lv
    return np.where(np.asarray(level)[:, None] < 0.0, np.asarray(palette.FRAME), col)
