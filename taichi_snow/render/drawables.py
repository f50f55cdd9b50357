"""What both renderers draw, decided once: boxes, the domain frame, the ground, the air shown and the
mover spheres. The canvas ray-casts these; GGUI turns them into meshes, lines and particles.
"""
import numpy as np
import taichi as ti

from .. import limits, runtime
from ..layout import BUILDING, FREE, LAYER, MOVER, SOLID, WALL
from ..runtime import fill

AIR_RADIUS = 0.1            # an air particle is drawn as a ball of this many lattice spacings
MAX_PARTICLE_SPHERES = 8    # up to this many mover particles each get a sphere; more: one per mover
GROUND_REACH = 64.0         # GGUI's ground plane reaches this many domain sides beyond the domain
GRID_LIFT = 0.01            # GGUI's ground lines sit this many spacings above the plane (no z-fighting)
FLAKE_SPACING = 1.3         # m: the snowfall look draws flakes at RenderOptions.snow_size where they are this far
FLAKE_GROW = 2.5            # apart on average, larger where sparser (each stands for more snow), at most this much
FLAKE_DENSE = 1.0           # m: where flakes are closer than this on average they are drawn smaller

# (corner picks of min(0)/max(1) per axis) for each face, and its outward normal
_BOX_FACES = [
    ((0, 0, 0), (0, 1, 0), (0, 1, 1), (0, 0, 1)), ((1, 0, 0), (1, 0, 1), (1, 1, 1), (1, 1, 0)),
    ((0, 0, 0), (0, 0, 1), (1, 0, 1), (1, 0, 0)), ((0, 1, 0), (1, 1, 0), (1, 1, 1), (0, 1, 1)),
    ((0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)), ((0, 0, 1), (0, 1, 1), (1, 1, 1), (1, 0, 1)),
]
_NORMALS = [(-1, 0, 0), (1, 0, 0), (0, -1, 0), (0, 1, 0), (0, 0, -1), (0, 0, 1)]


def flake_scale(sim) -> float:
    """The snowfall look's flake size factor from the flakes' mean spacing s (the domain's volume per
    flake, cube root): s / FLAKE_SPACING, in [1, FLAKE_GROW], a sparse simulated snowfall standing for
    a denser real one, its few flakes drawn larger so that they show; and under FLAKE_DENSE,
    (s / FLAKE_DENSE)^1.5, so that a dense one (hundreds of thousands of flakes, for a smooth cover)
    covers the screen as flakes FLAKE_DENSE apart do (n r^2 per line of sight is constant) and
    does not hide the ground."""
    n = int(sim.snow.count)
    if n <= 0:
        return 1.0
    spacing = (float(np.prod(np.asarray(sim.scene.domain.size, float))) / n) ** (1.0 / 3.0)
    if spacing < FLAKE_DENSE:
        return float((spacing / FLAKE_DENSE) ** 1.5)
    return float(min(max(spacing / FLAKE_SPACING, 1.0), FLAKE_GROW))


def building_boxes(scene):
    """(min, max) corners of each building box, float64 arrays."""
    return [(np.asarray(lo, float), np.asarray(hi, float)) for lo, hi in scene.boxes()]


def box_mesh(boxes):
    """Flat-shaded triangles for axis-aligned boxes: vertices, normals, indices (NumPy)."""
    verts, norms, idx = [], [], []
    for lo, hi in boxes:
        lohi = np.stack([lo, hi])
        for face, n in zip(_BOX_FACES, _NORMALS):
            base = len(verts)
            for c in face:
                verts.append([lohi[c[0], 0], lohi[c[1], 1], lohi[c[2], 2]])
                norms.append(n)
            idx += [base, base + 1, base + 2, base, base + 2, base + 3]
    return (np.array(verts, np.float32).reshape(-1, 3), np.array(norms, np.float32).reshape(-1, 3),
            np.array(idx, np.int32))


def frame_edges(size):
    """The 12 edges of the domain box [0, size], shape (12, 2, 3)."""
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float) * np.asarray(size, float)
    pairs = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]
    return np.stack([corners[[a, b]] for a, b in pairs])


def ground_mesh(size, shapes=None):
    """The ground plane y = 0 as upward quads on a grid whose centre cell is the domain's footprint
    and whose other cells grow geometrically out to GROUND_REACH domain sides (far enough for the
    fog to hide its edge; the canvas's plane is unbounded). Returns vertices, normals, indices and a
    per-vertex flag: 1 on the footprint, 0 beyond (quads share no vertices, so the colours keep apart).
    With a terrain (shapes: render/shapes.Shapes), the footprint's quad is the terrain's mesh (smooth
    normals) and its skirt down to the plane, both flagged 1."""
    terrain = shapes is not None and shapes.has_terrain
    sx, sz = float(size[0]), float(size[2])
    side = max(sx, sz)
    steps = side * 2.0 ** np.arange(int(np.ceil(np.log2(GROUND_REACH))) + 1)
    xs = np.concatenate([-steps[::-1], [0.0, sx], sx + steps])
    zs = np.concatenate([-steps[::-1], [0.0, sz], sz + steps])
    centre = (len(steps), len(steps))
    verts, flag, idx = [], [], []
    for i in range(len(xs) - 1):
        for k in range(len(zs) - 1):
            if terrain and (i, k) == centre:
                continue
            x0, x1, z0, z1 = xs[i], xs[i + 1], zs[k], zs[k + 1]
            base = len(verts)
            verts += [[x0, 0.0, z0], [x0, 0.0, z1], [x1, 0.0, z1], [x1, 0.0, z0]]
            flag += [float((i, k) == centre)] * 4
            idx += [base, base + 1, base + 2, base, base + 2, base + 3]
    v = np.array(verts, np.float32)
    n = np.tile(np.float32([0.0, 1.0, 0.0]), (len(v), 1))
    idx = np.array(idx, np.int32)
    flag = np.array(flag)
    if terrain:
        tv, tn, tf = shapes.terrain_mesh()
        st, sn = shapes.skirt()
        parts_v, parts_n = [v, tv, st.reshape(-1, 3)], [n, tn, np.repeat(sn, 3, axis=0)]
        idx = np.concatenate([idx, len(v) + tf.ravel(), len(v) + len(tv) + np.arange(3 * len(st))])
        v = np.concatenate(parts_v).astype(np.float32)
        n = np.concatenate(parts_n).astype(np.float32)
        flag = np.concatenate([flag, np.ones(len(tv) + 3 * len(st))])
        idx = idx.astype(np.int32)
    return v, n, idx, flag


def ground_grid(size, spacing, shapes=None):
    """Line vertex pairs of the grid every lattice spacing over the footprint, as the canvas draws it.
    On a terrain (shapes: render/shapes.Shapes) the lines follow it, GRID_LIFT spacings above it, in
    pieces of a quarter of the terrain's cell (so they run over the hills, not through them)."""
    sx, sz, sp = float(size[0]), float(size[2]), float(spacing)
    y = GRID_LIFT * sp
    xs = np.arange(0.0, sx + 1e-9 * sp, sp)
    zs = np.arange(0.0, sz + 1e-9 * sp, sp)
    if shapes is None or not shapes.has_terrain:
        segs = [[[x, y, 0.0], [x, y, sz]] for x in xs] + [[[0.0, y, z], [sx, y, z]] for z in zs]
        return np.array(segs, np.float32).reshape(-1, 3)
    nx, nz = shapes.heights.shape
    step = 0.25 * min(sx / nx, sz / nz)
    segs = []
    for along, fixed, length in ((2, xs, sz), (0, zs, sx)):         # lines along z at each x, along x at each z
        u = np.linspace(0.0, length, int(np.ceil(length / step)) + 1)
        for c in fixed:
            p = np.zeros((len(u), 3))
            p[:, along] = u
            p[:, 2 - along] = c
            p[:, 1] = shapes.drawn_ground(p[:, 0], p[:, 2]) + y
            segs.append(np.stack([p[:-1], p[1:]], axis=1))
    return np.concatenate(segs).astype(np.float32).reshape(-1, 3)


def air_ranges(layout, show_buildings):
    """The air particles drawn, as index ranges of the kind-sorted air (free, then layers and walls,
    then building, then mover particles): (free_lo, free_hi), (fixed_lo, fixed_hi). Free air is drawn
    red; fixed air purple, with the building's particles among it only while the boxes are hidden.
    Mover particles are drawn as the mover spheres instead."""
    kind = layout.air_kind
    n_free = int(np.searchsorted(kind, FREE, side="right")) if len(kind) else 0
    first_building = n_free + int(np.count_nonzero((kind == LAYER) | (kind == WALL)))
    first_mover = first_building + int(np.count_nonzero((kind == BUILDING) | (kind == SOLID)))
    return (0, n_free), (n_free, first_building if show_buildings else first_mover)


def air_particles(sim):
    """The Simulation's air model if it has particles to draw (air/base.py: particles()), else None."""
    return sim.air if sim.air.particles() is not None else None


def grid_cell_sizes(scene):
    """The grid's cell sides (hx, hy, hz), metres (n_a = max(1, round(size_a / cell)), as grid/fluid.py's grid_shape)."""
    size = np.asarray(scene.domain.size, float)
    return size / np.asarray(limits.grid_shape(size, scene.air.cell or scene.domain.spacing), float)


def grid_paths(sim):
    """The grid air's mover paths (an object with the ti.func path_at(m, t)), or None."""
    g = None if air_particles(sim) is not None else sim.air
    p = getattr(g, "paths", None)
    if p is not None and hasattr(p, "path_at"):
        return p
    return None


def mover_spheres(sim):
    """Air indices and radii of the mover spheres, and each chosen particle's offset from its path point.

    At most MAX_PARTICLE_SPHERES mover particles: one sphere of radius reach x spacing each. More
    (movers with a radius): one sphere per mover at its path point, radius mover.radius + reach x
    spacing, taken from the particle with zero offset (layout.sphere_offsets always holds the centre),
    so periodic wrap needs no care; failing that, from the first particle minus its offset (wrapped).
    """
    if air_particles(sim) is None or not sim.scene.movers:
        return [], [], []
    kind = sim.layout.air_kind
    reach = float(sim.scene.snow.reach * sim.scene.domain.spacing)
    movers = np.flatnonzero(kind == MOVER)
    if len(movers) == 0:
        return [], [], []
    if len(movers) <= MAX_PARTICLE_SPHERES:
        return [int(i) for i in movers], [reach] * len(movers), [np.zeros(3)] * len(movers)
    idx, rad, off = [], [], []
    for m, cfg in enumerate(sim.scene.movers):
        mine = movers[sim.layout.mover_id[movers] == m]
        if len(mine) == 0:
            continue
        o = sim.layout.mover_offset[mine]
        centre = np.flatnonzero(np.all(np.abs(o) < 1e-9, axis=1))
        k = int(mine[centre[0]]) if len(centre) else int(mine[0])
        idx.append(k)
        rad.append(float(cfg.radius) + reach)
        off.append(np.zeros(3) if len(centre) else np.asarray(sim.layout.mover_offset[k], float))
    return idx, rad, off


@ti.data_oriented
class MoverSpheres:
    """The mover spheres of a Simulation as fields (made in the caller's runtime.arena), with their
    centres placed from the air every frame by `place()`. On a grid, one sphere per mover: the solid
    sphere the grid sees (radius max(radius, half the least cell side), as grid/grid_air.py makes it) at its path point
    at the Simulation's time."""

    def __init__(self, sim, dtype=float):
        self.sim = sim
        self.movers = grid_paths(sim) if sim.scene.movers else None
        if self.movers is not None:
            least = 0.5 * float(grid_cell_sizes(sim.scene).min())
            idx = list(range(len(sim.scene.movers)))
            rad = list(getattr(sim.air, "mover_radius", None) or
                       [max(float(m.radius), least) for m in sim.scene.movers])
            off = [np.zeros(3)] * len(idx)
        else:
            idx, rad, off = mover_spheres(sim)
        self.n = len(idx)
        self.max_radius = max(rad, default=0.0)
        ns = max(1, self.n)
        self.size = tuple(float(s) for s in sim.scene.domain.size)
        self.periodic = tuple(bool(p) for p in sim.periodic)
        air = air_particles(sim)
        self.air_pos = air.pos if air is not None else None
        self.dtype = dtype
        self.idx = runtime.field(ti.i32, ns)
        self.rad = runtime.field(dtype, ns)
        self.off = runtime.vector(3, dtype, ns)
        self.c = runtime.vector(3, dtype, ns)        # centres, refreshed by place()
        if self.n:
            fill(self.idx, np.array(idx))
            fill(self.rad, np.array(rad))
            fill(self.off, np.array(off).reshape(-1, 3))

    def place(self):
        if self.n and self.movers is not None:
            self._place_path(float(self.sim.t))
        elif self.n:
            self._place()

    @ti.kernel
    def _place_path(self, t: float):
        for s in range(self.n):
            c, _ = self.movers.path_at(s, t)
            for a in ti.static(range(3)):
                if ti.static(self.periodic[a]):
                    c[a] -= self.size[a] * ti.floor(c[a] / self.size[a])
            self.c[s] = ti.cast(c, self.dtype)

    @ti.kernel
    def _place(self):
        for s in range(self.n):
            c = self.air_pos[self.idx[s]] - self.off[s]
            for a in ti.static(range(3)):
                if ti.static(self.periodic[a]):
                    c[a] -= self.size[a] * ti.floor(c[a] / self.size[a])
            self.c[s] = ti.cast(c, self.dtype)
