"""Bounds on what a scene or a flag may ask for, checked before anything is allocated.

No Taichi and no NumPy arrays here: the estimate is arithmetic on the scene's numbers, so that a
scene asking for petabytes is refused in a microsecond, with the key to blame.

The estimate counts, per particle, the Taichi fields of particles/particle_air.py, snow.py and bins.py at f64
(a scene does not know its precision; f64 is the larger) plus the NumPy layout arrays that live
beside them while the simulation is built (layout.py), and 8 bytes per grid cell for each
binning grid. It is deliberately on the high side: the measured steady growth is 52 bytes per
flake at f32 (docs/performance.md), against SNOW_BYTES = 136 here. The grid air (`air.model: grid`)
counts, instead of the air particles and their grids, GRID_CELL_BYTES per cell of its grid, the
reaction's per-chunk sums over the faces and the snow's binning grid at the grid's cell (below).
"""
import math
import os

from . import snowfall

MAX_SUBSTEPS = 4096          # the most substeps a step may take (simulation.py)
MAX_PARTICLES = 2**31 - 1    # particle indices and counts are 32-bit ints in the kernels
MAX_CELLS = 2**31 - 1        # so are the binning grids' cell indices
# The per-chunk sums (chunk_sums.ChunkSums) cut their owners into this many runs, each run
# serially in a fixed order and the runs added in order. It is fixed, not taken from the machine,
# so that the order of every float sum, and with it every result, is the same on any machine and
# any number of threads; 16 runs keep up to 16 cores busy.
CHUNKS = 16

FLOAT = 8                    # bytes of a float at f64
INT = 4                      # bytes of an i32 / u32
VEC3 = 3 * FLOAT
# Per flake: pos, vel and the sort's tmp_vec (vec3), id and tmp_id (i32), the grid's cell_of and
# ids (i32); and the layout's snow_pos with one NumPy temporary beside it (float64 vec3 each).
SNOW_BYTES = 3 * VEC3 + 2 * INT + 2 * INT + 2 * 3 * 8
# Per air particle: pos, vel, force, du (vec3), kind, mask (i32/u32), two grids' cell_of and ids;
# and the layout (positions, offsets and their reordered copies, indices, kinds, masks: 176 B).
AIR_BYTES = 4 * VEC3 + 2 * INT + 2 * 2 * INT + 176
# Per free air particle and chunk: the repulsion's partner shares (vec3) and the reaction's sums (vec4).
FREE_CHUNK_BYTES = VEC3 + 4 * FLOAT
CELL_BYTES = 2 * INT         # per grid cell: cell_count and cell_start

# The grid air (air.model: grid, grid/): per cell, counted at f64 like the rest. A MAC cell owns about
# 3 faces (one per axis), each with its velocity and the advection's copies (semi-Lagrangian's u^,
# MacCormack's backward copy); per cell the pressure, the divergence, the CG vectors (r, z, d, q),
# the solid flag and the solid velocity; the multigrid levels below the finest add ~1/7 of the cells
# (1/8 + 1/64 + ...) with their own few vectors. Measured (tests/test_limits.py counts every field a
# grid Simulation makes): 38.9 floats per cell with every option on (MacCormack, viscosity, moving
# solids, no-slip, the subgrid dispersion's K, the one-launch pressure solve's flat levels), the
# per-chunk sums and the sort counted apart (below); 46 keeps ~20 % on top.
GRID_FLOATS_PER_CELL = 46
GRID_CELL_BYTES = GRID_FLOATS_PER_CELL * FLOAT   # 368 B (184 B at f32)
# The snow's reaction on the grid (grid/coupling.py): per face, one float for each of the per-chunk
# sums' rows (chunk_sums.ChunkSums(1, flakes, faces, chunks)), when the scene reacts; their outlier
# lists are counted per flake (outlier_bytes, below).
GRID_REACTION_FACE_BYTES = CHUNKS * FLOAT
# The outlier lists (grid/slab_sums.py): a chunk's list holds the 24 faces (8 for each of the 3
# components) of 1 in OUTLIER_SHARE of its flakes, and of at least MIN_OUTLIERS flakes.
OUTLIER_SHARE = 16
MIN_OUTLIERS = 64
FACES_PER_FLAKE = 24


def outlier_capacity(chunk_len: int) -> int:
    """Entries of one chunk's outlier list."""
    return FACES_PER_FLAKE * max(MIN_OUTLIERS, chunk_len // OUTLIER_SHARE)


def outlier_bytes(owners: int, chunks: int) -> int:
    """Bytes of the outlier lists of `chunks` chunks of `owners` flakes: an i32 face and a float each."""
    return chunks * outlier_capacity(-(-max(1, owners) // chunks)) * (INT + FLOAT)


MAX_GRID_AXIS = 4096         # cells per axis, whatever the other axes: a 32-bit index along any axis
                             # then never nears its bound (the total faces are bounded by MAX_CELLS)


def available_bytes() -> int:
    """Physical memory of this machine in bytes (os.sysconf; 0 where it cannot be read)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 0


def show_bytes(n: float) -> str:
    """1536 -> '1.5 KiB'."""
    units = ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB", "ZiB", "YiB")
    for unit in units:
        if n < 1024 or unit == units[-1]:
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.3g} {unit}"
        n /= 1024


def grid_cells(size, cell_min: float, periodic) -> int:
    """Cells of a binning grid over the box [0, size] (bins.Bins's formula)."""
    n = 1
    for s, p in zip(size, periodic):
        k = max(1, math.floor(s / cell_min + 1e-9))
        n *= 1 if (p and k < 3) else k
    return n


def domain_box(cells, spacing, sides):
    """The domain's size in metres and its periodic axes, from the domain's keys (no Scene needed)."""
    p = sides == "periodic"
    return [c * spacing for c in cells], (p, False, p)


def grid_shape(size, cell: float) -> tuple:
    """Cells of the grid air along each axis: ``max(1, round(size_a / cell))`` (grid.fluid.grid_shape's
    formula, here without Taichi so a scene is checked before anything is built)."""
    return tuple(max(1, int(round(float(s) / cell))) for s in size)


def grid_faces(shape, periodic) -> int:
    """Faces of the MAC grid: u[a] has n_a + 1 faces along a on a wall axis, n_a on a periodic one."""
    return sum(math.prod(n + (1 if b == a and not periodic[a] else 0) for b, n in enumerate(shape))
               for a in range(3))


def box_particles(lo, hi, spacing: float) -> int:
    """How many particles lattice.box_particles puts in a box."""
    return math.prod(max(1, round((h - l) / spacing)) for l, h in zip(lo, hi))


def sphere_particles(radius: float, spacing: float) -> int:
    """An upper bound on lattice.sphere_offsets' count: the cube around the sphere."""
    return (2 * math.floor(radius / spacing + 1e-9) + 1) ** 3


def estimate(cells, spacing, sides="periodic", air_model="particles", air_reach=2.0, snow_count=1000,
             snow_reach=1.0, collision_distance=None, extra_air=0, air_cell=None, reaction=0.0) -> dict:
    """Bytes a scene would allocate, by the key that drives each part:
    {"snow.count": flakes, "domain.cells": air particles, "air.reach": the air's repulsion grid,
    "snow.reach": the snow's two grids, "air.cell": the grid air's cells}. ``extra_air`` counts
    building and mover particles; ``air_cell`` is the grid's cell (None: ``spacing``) and
    ``reaction`` alpha_b (the grid keeps the reaction's sums only when it and the snow are not 0)."""
    from . import air as air_models
    parts = {"snow.count": snow_count * SNOW_BYTES, "domain.cells": 0, "air.reach": 0, "snow.reach": 0,
             "air.cell": 0}
    parts.update(air_models.spec(air_model).estimate(
        cells=cells, spacing=spacing, sides=sides, air_reach=air_reach, snow_count=snow_count,
        snow_reach=snow_reach, collision_distance=collision_distance, extra_air=extra_air, air_cell=air_cell,
        reaction=reaction))      # the air model's own (its package)
    return parts


def counts(cells, spacing, sides="periodic", air_model="particles", air_reach=2.0, snow_count=1000,
           snow_reach=1.0, collision_distance=None, extra_air=0, air_cell=None, reaction=0.0) -> dict:
    """The counts the kernels index with 32-bit ints, for ``check``: {key: (n, bound, what)}."""
    from . import air as air_models
    out = {"snow.count": (snow_count, MAX_PARTICLES, "flakes")}
    out.update(air_models.spec(air_model).counts(
        cells=cells, spacing=spacing, sides=sides, air_reach=air_reach, snow_count=snow_count,
        snow_reach=snow_reach, collision_distance=collision_distance, extra_air=extra_air, air_cell=air_cell,
        reaction=reaction))      # the air model's own (its package)
    return out


def check(parts: dict, counts: dict, memory: int | None = None):
    """(key, reason) for the first size that is too big, else None: the memory first, then the
    stated bounds. ``counts`` maps a key to (number, bound, what) for the stated upper bounds, e.g.
    {"snow.count": (n, MAX_PARTICLES, "flakes")}, or (number, bound, what, what the bound is) where
    it is not the kernels' 32-bit indices; ``parts`` is ``estimate``'s result, compared
    with ``memory`` (default: this machine's; 0 skips the comparison).
    """
    memory = available_bytes() if memory is None else memory
    total = sum(parts.values())
    if memory and total > memory:
        key = max(parts, key=parts.get)
        return key, (f"the scene needs about {show_bytes(total)} of memory ({show_bytes(parts[key])} of it "
                     f"from this key; an estimate made before allocating), more than the "
                     f"{show_bytes(memory)} this machine has")
    for key, (n, bound, what, *why) in counts.items():
        if n > bound:
            return key, f"{n} {what} is more than {why[0] if why else f'the {bound} the kernels can index (32-bit)'}"
    return None


def scene_sizes(scene) -> dict:
    """The arguments of ``estimate`` and ``counts`` for a Scene object."""
    d, s = scene.domain, scene.snow
    extra = sum(box_particles(lo, hi, d.spacing) for lo, hi in scene.boxes())
    extra += sum(sphere_particles(m.radius, d.spacing) for m in scene.movers)
    return dict(cells=d.cells, spacing=d.spacing, sides=d.sides, air_model=scene.air.model,
                air_reach=scene.air.reach, snow_count=s.count, snow_reach=s.reach,
                collision_distance=s.collision_distance, extra_air=extra, air_cell=scene.air.cell,
                reaction=snowfall.alpha_b(scene))


def scene_estimate(scene) -> dict:
    """``estimate`` for a Scene object."""
    return estimate(**scene_sizes(scene))


def check_scene(scene):
    """``check`` for a Scene object: (key, reason) or None. For a scene changed after loading
    (e.g. by a quality preset that makes the spacing finer); Scene.load has checked the file."""
    args = scene_sizes(scene)
    return check(estimate(**args), counts(**args))
