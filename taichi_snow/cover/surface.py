"""The snow cover: a height map of whole quanta (budget.py) over the x-z footprint, in kernels.

Each column holds snow on its topmost upward surface (`top`: the ground, or the top of the
highest box whose footprint holds the column's centre, or the highest mesh surface over it) and,
where that surface is a roof, on the ground under it (`low`: the ground under a canopy or a
bridge, and the strip of ground between a building's face and its columns' centres). `base` is
the height of the top surface, `ground` the terrain's at the column's centre (geometry/; 0 on flat
ground); a column is a roof where its base stands above its ground. On open terrain the snow's
surface within a column follows the terrain's slope (its height at the flake, not at the centre).

The flakes of a substep land on the surfaces as they stood at its start (`level`, written for each
column at the end of the cover's phase, and by `freeze` when the cover is built or laid), so no landing depends on another flake's deposit
(which would depend on the order the threads run in). A flake (Snow.flake) calls `touch` after its
move, which says where it touched down:
  - inside a box, having come from above its top: it lands on the roof;
  - inside a box from the side (or from below, a canopy's underside): it does not stick; it is
    put back on the face it crossed and loses its velocity into the box, and goes on in the air;
  - a flake that is inside a box without having crossed a face (it cannot, but a live change
    could put it there) respawns as a collision;
  - inside a mesh building (geometry/field.py): where the surface faces up and the flake came
    from outside, it lands (on the column's top surface, or on `low` well under it); else it is
    put back outside along the distance's gradient, its velocity into the mesh removed;
  - under its column's top surface, it lands there: on `low` under a roof, else on `top`;
A flake that settles (all of them, without erosion: cover/erosion.py decides otherwise) calls
`deposit`: its load is spread over the four nearest columns on the same surface with the bilinear
weights (whole quanta; the rounding stays in the column it landed in), and it respawns.

`update`, the cover's phase after the snow's, lets snow slide: where a column's surface stands above a
neighbour's by more than tan(repose) x the distance between them, an eighth of the excess moves
to it every SLIDE_EVERY substeps. Over an edge (bases more than tan(70 degrees) x the distance apart: a box's
or a house's eave) the drop is counted at most as deep as the column's snow, so a roof's edge
sheds only what piles steeper than repose over it; on a slope (a pitched roof, the terrain) the
base's own slope counts, so a roof steeper than repose sheds all its snow. Moves are whole quanta,
gathered, so mass stays exact.
"""
import math

import numpy as np
import taichi as ti

from .. import runtime
from ..bins import min_image, wrap
from ..runtime import fill
from .budget import roofs
from .ceiling import Ceiling

NONE, TOP, LOW = 0, 1, 2   # where a flake touched down: nowhere, a column's top surface, the ground under a roof
SETTLE_SHARE = 0.125   # of the excess over the angle of repose moved per sliding and neighbour
SLIDE_EVERY = 4        # substeps between slidings (the snowfall of 4 substeps is a hair's depth)
FACE_GAP = 1e-4        # m: a flake put back on a box's face stands this far outside it
SAME_SURFACE = 1.0     # a neighbour whose base differs by more than this many cells is another surface
EDGE_SLOPE = math.tan(math.radians(70.0))   # a drop steeper than this between columns' bases is an edge
ROOF_EPS = 1e-3        # m: a column is a roof where its base stands this much above its ground
UPWARD = 0.2           # a mesh surface whose normal's y passes this faces up: snow lands on it
COLUMN_NS = 20         # per column and pass, for choosing serial loops
SIDE_COLUMNS = ((1, 0), (-1, 0), (0, 1), (0, -1))   # the four columns a column shares a side with


def column_surfaces(solids, shape, cell):
    """(ground, tops) (m_x, m_z): the terrain's height and the highest mesh surface (-inf: none) at
    each column's centre (geometry/solids.py)."""
    cx, cz = np.meshgrid((np.arange(shape[0]) + 0.5) * cell[0], (np.arange(shape[1]) + 0.5) * cell[1], indexing="ij")
    return solids.ground(cx, cz), solids.tops(cx, cz)


@ti.data_oriented
class Cover:
    def __init__(self, scene, budget, periodic, solids=None):
        self.budget = budget
        self.shape = tuple(budget.shape)
        self.cell = tuple(budget.cell)
        self.size = tuple(float(s) for s in scene.domain.size)
        self.periodic = tuple(bool(p) for p in periodic)
        self.boxes = [(tuple(map(float, lo)), tuple(map(float, hi))) for lo, hi in scene.boxes()]
        base, self.ranges = roofs(self.boxes, self.shape, self.cell)
        ground = np.zeros(self.shape)
        self.solids = solids                        # geometry/field.py's SolidField, or None
        self.meshes = solids is not None and solids.meshes
        self.terrain = solids is not None and solids.terrain
        if solids is not None:
            ground, tops = column_surfaces(solids.solids, self.shape, self.cell)
            base = np.maximum(np.maximum(base, ground), tops)
        self.roofed = bool(np.any(base > ground + ROOF_EPS))   # any roof: the ground under roofs has its own layer
        self.open = base <= ground + ROOF_EPS       # columns with nothing built above (NumPy, for stats)
        self.quanta = int(budget.quanta)
        self.fresh = self.quanta if scene.cover.snowfall else 0     # the quanta a new flake brings
        # the laid snow: whole quanta on every column's top surface (initial_depth)
        self.laid = int(round(float(scene.cover.initial_depth) / float(budget.depth_per_quantum)))
        self.dq = float(budget.depth_per_quantum)   # m of depth per quantum in a column
        self.slope = math.tan(math.radians(float(scene.cover.repose)))
        self.slides = float(scene.cover.repose) < 90.0
        self.same = SAME_SURFACE * min(self.cell)   # m: bases closer than this are one surface
        self.serial = runtime.serial(self.shape[0] * self.shape[1], COLUMN_NS)
        self.base = runtime.field(float, self.shape)
        self.ground = runtime.field(float, self.shape) if self.terrain else None
        self.top = runtime.field(ti.i32, self.shape)
        self.low = runtime.field(ti.i32, self.shape) if self.roofed else None
        self.flow = runtime.field(ti.i32, self.shape + (4,)) if self.slides else None
        # the surfaces the flakes land on in a substep, as they stood at its start: the deposits of
        # the substep go to `top` and `low` meanwhile, so no flake's landing depends on another's
        # (that would depend on the order the threads run them in)
        self.level = runtime.vector(2, float, self.shape)
        # per tile of columns, the highest a flake can touch anything this substep (ceiling.py)
        self.ceiling = Ceiling(self, self.boxes, solids)
        self.erosion = None       # the wind lifting the cover (cover/erosion.py), set by attach()
        self.erodes = False
        fill(self.base, base)
        if self.terrain:
            fill(self.ground, ground)
        if self.laid:
            fill(self.top, np.full(self.shape, self.laid, np.int32))

    # -- the columns -------------------------------------------------------------------------
    @ti.func
    def column(self, p):
        c = ti.Vector([0, 0])
        for k, a in ti.static(enumerate((0, 2))):
            c[k] = ti.min(ti.max(ti.cast(ti.floor(p[a] / self.cell[k]), ti.i32), 0), self.shape[k] - 1)
        return c

    @ti.func
    def neighbour(self, c, di: ti.template(), dk: ti.template()):
        """Column c moved by (di, dk) along x and z, wrapped on periodic sides; ok False off a wall."""
        n = ti.Vector([c[0] + di, c[1] + dk])
        ok = True
        for k, a in ti.static(enumerate((0, 2))):
            if ti.static(self.periodic[a]):
                n[k] = (n[k] + self.shape[k]) % self.shape[k]
            elif n[k] < 0 or n[k] >= self.shape[k]:
                ok = False
                n[k] = c[k]
        return n, ok

    @ti.func
    def ground_of(self, c):
        g = 0.0
        if ti.static(self.terrain):
            g = self.ground[c]
        return g

    @ti.func
    def rise(self, c, p, low: ti.template()):
        """The terrain's rise from column c's centre to p (0 on flat ground, and on a roof unless
        `low`, the ground under it): the snow's surface on the ground follows the terrain's slope."""
        r = 0.0
        if ti.static(self.terrain):
            if ti.static(low) or not self.is_roof(c):
                r = self.solids.ground(p[0], p[2]) - self.ground[c]
        return r

    @ti.func
    def is_roof(self, c):
        return self.base[c] > self.ground_of(c) + ROOF_EPS

    @ti.func
    def surface(self, c):
        return self.base[c] + ti.cast(self.top[c], float) * self.dq

    @ti.func
    def freeze_column(self, c):
        """level = the heights of column c's top surface and of the snow under its roof."""
        low = self.ground_of(c)
        if ti.static(self.roofed):
            low += ti.cast(self.low[c], float) * self.dq
        self.level[c] = ti.Vector([self.surface(c), low])

    @ti.kernel
    def freeze(self):
        """Every column's level: once, when the cover is built (then the cover's phase keeps it)."""
        for i, k in ti.ndrange(*self.shape):
            self.freeze_column(ti.Vector([i, k]))
        self.ceiling.gather()

    # -- a flake's touch ---------------------------------------------------------------------
    @ti.func
    def touch(self, q, p, u):
        """A flake that moved from q to p with velocity u: (where, c, collided, p, u) after its
        contact with the roofs, the faces of the boxes and the cover (see the module's text):
        where it touched down (NONE, TOP or LOW) and in which column c."""
        where, collided, done = NONE, 0, False
        c = ti.Vector([0, 0])
        if not self.ceiling.above(self.column(p), p[1]):     # else it is above everything in its tile
            q = p + min_image(q - p, self.size, self.periodic)     # q in p's periodic image
            for b in ti.static(range(len(self.boxes))):
                lo, hi = ti.static(self.boxes[b])
                r = ti.static(self.ranges[b])
                if not done and lo[0] <= p[0] <= hi[0] and lo[1] <= p[1] <= hi[1] and lo[2] <= p[2] <= hi[2]:
                    done = True
                    if q[1] >= hi[1]:                 # onto the roof, in the roof's nearest column
                        k = self.column(p)
                        c = ti.Vector([ti.min(ti.max(k[0], r[0]), r[1]), ti.min(ti.max(k[1], r[2]), r[3])])
                        where = TOP
                    else:                             # a face: put back on it, moving no further in
                        crossed = False
                        for a in ti.static((0, 2, 1)):
                            if not crossed and q[a] < lo[a]:
                                p[a] = lo[a] - FACE_GAP
                                u[a] = ti.min(u[a], 0.0)
                                crossed = True
                            elif not crossed and q[a] > hi[a]:
                                p[a] = hi[a] + FACE_GAP
                                u[a] = ti.max(u[a], 0.0)
                                crossed = True
                        if not crossed:
                            collided = 1
                        for a in ti.static(range(3)):
                            if ti.static(self.periodic[a]):
                                p[a] = wrap(p[a], self.size[a])
            if ti.static(self.meshes):
                if not done:
                    d = self.solids.distance(p)
                    if d < 0.0:
                        n = self.solids.normal(p)
                        c = self.column(p)
                        if n[1] > UPWARD and self.solids.distance(q) >= 0.0:    # from outside onto a surface facing up
                            done = True
                            where = TOP
                            if ti.static(self.roofed):
                                if p[1] < self.base[c] - self.same:           # well under the column's top surface
                                    where = LOW
                        else:           # put back outside (then it may still land below: the column's test)
                            out = True
                            p, u, n, out = self.solids.push_out(p, u, d)
                            if not out:
                                done = True
                                collided = 1
                            for a in ti.static(range(3)):
                                if ti.static(self.periodic[a]):
                                    p[a] = wrap(p[a], self.size[a])
            if not done:
                c = self.column(p)
                if ti.static(self.roofed) and self.is_roof(c) and p[1] < self.base[c]:   # under a roof
                    if p[1] <= self.level[c][1] + self.rise(c, p, True):
                        where = LOW
                elif p[1] <= self.level[c][0] + self.rise(c, p, False):
                    where = TOP
        return where, c, collided, p, u

    @ti.func
    def deposit(self, p, c, load, under):
        """`load` quanta landed at p in column c: on c's top surface (under False) or on the ground
        under its roof. The bilinear shares of the four nearest columns on the same surface, whole
        quanta; the rest (the rounding, and the shares of columns on another surface) stays in c."""
        f = ti.Vector([p[0] / self.cell[0] - 0.5, p[2] / self.cell[1] - 0.5])
        corner = ti.Vector([ti.cast(ti.floor(f[0]), ti.i32), ti.cast(ti.floor(f[1]), ti.i32)])
        t = f - ti.cast(corner, float)
        given = 0
        for di, dk in ti.static(((0, 0), (1, 0), (0, 1), (1, 1))):
            n, ok = self.neighbour(corner, di, dk)
            w = (t[0] if di else 1.0 - t[0]) * (t[1] if dk else 1.0 - t[1])
            if ok and (n[0] != c[0] or n[1] != c[1]):
                share = ti.cast(ti.floor(ti.cast(load, float) * w), ti.i32)
                if share > 0:
                    if under or ti.static(not self.roofed):
                        if ti.static(self.roofed):      # the ground under n's roof, or n's open ground
                            if self.is_roof(n):
                                ti.atomic_add(self.low[n], share)
                            else:
                                ti.atomic_add(self.top[n], share)
                        else:
                            ti.atomic_add(self.top[n], share)
                        given += share
                    elif ti.abs(self.base[n] - self.base[c]) <= self.same or (not self.is_roof(n) and not self.is_roof(c)):
                        ti.atomic_add(self.top[n], share)
                        given += share
        if ti.static(self.roofed):
            if under:
                ti.atomic_add(self.low[c], load - given)
            else:
                ti.atomic_add(self.top[c], load - given)
        else:
            ti.atomic_add(self.top[c], load - given)

    # -- sliding: a phase of (t, dt, sub, step) ------------------------------------------------
    @ti.func
    def update(self, t, dt, sub, step):
        """The cover's phase, after the flakes': snow above the angle of repose moves downhill (the
        flows out of every column first, then each column gathers what its neighbours send it: no
        atomics, whole quanta); then, column by column, the erosion (cover/erosion.py: its own
        column's snow only, so one loop serves both) and the surfaces' level for the next substep's
        landings (`freeze`, fused here: nothing changes the cover between this phase and them)."""
        if ti.static(self.erodes):
            self.erosion.read_wind(sub)
        slide = sub % SLIDE_EVERY == 0
        if ti.static(self.slides):
            ti.loop_config(serialize=self.serial)
            for i, k in ti.ndrange(*self.shape):
                c = ti.Vector([i, k])
                if not slide:
                    continue
                h, have = self.surface(c), self.top[c]
                depth = ti.cast(have, float) * self.dq
                want = ti.Vector([0, 0, 0, 0])
                for d in ti.static(range(4)):
                    di, dk = ti.static(SIDE_COLUMNS[d])
                    n, ok = self.neighbour(c, di, dk)
                    dist = ti.static(self.cell[0] if di else self.cell[1])
                    drop = h - self.surface(n)
                    if self.base[c] - self.base[n] > ti.static(EDGE_SLOPE * dist):   # an edge, not a slope
                        drop = ti.min(drop, depth)
                    excess = drop - ti.static(self.slope * dist)
                    if ok and excess > 0.0:
                        want[d] = ti.cast(ti.floor(SETTLE_SHARE * excess / self.dq), ti.i32)
                total = want.sum()
                if total > have:         # never more than the column holds
                    for d in ti.static(range(4)):
                        want[d] = ti.cast(ti.cast(want[d], ti.i64) * have // total, ti.i32)
                for d in ti.static(range(4)):
                    self.flow[c, d] = want[d]
        ti.loop_config(serialize=self.serial)
        for i, k in ti.ndrange(*self.shape):   # per column: the gathering, the erosion, the new level
            c = ti.Vector([i, k])
            if ti.static(self.slides):
                if slide:
                    net = 0
                    for d in ti.static(range(4)):
                        di, dk = ti.static(SIDE_COLUMNS[d])
                        n, ok = self.neighbour(c, di, dk)
                        net -= self.flow[c, d]
                        if ok:
                            net += self.flow[n, d ^ 1]      # the neighbour's flow toward c
                    self.top[c] += net
            if ti.static(self.erodes):
                self.erosion.column(c, i * self.shape[1] + k, sub, dt)
            self.freeze_column(c)
        self.ceiling.gather()
        if ti.static(self.erodes):
            self.erosion.hand_loads()

    # -- readouts (NumPy) ----------------------------------------------------------------------
    def depths(self):
        """(top, ground): metres of snow on each column's top surface, and on the ground (the top
        surface where it is the ground, else the layer under the roof)."""
        top = self.top.to_numpy().astype(np.float64) * self.dq
        if not self.roofed:
            return top, top.copy()
        low = self.low.to_numpy().astype(np.float64) * self.dq
        return top, np.where(self.open, top, low)

    def quanta_held(self) -> int:
        """Every quantum on the cover (int64 sums: exact)."""
        n = int(self.top.to_numpy().astype(np.int64).sum())
        if self.roofed:
            n += int(self.low.to_numpy().astype(np.int64).sum())
        return n

    def attach(self, erosion):
        """The erosion whose per-column work runs in the cover's phase; then the first level."""
        self.erosion, self.erodes = erosion, True

    def fields(self):
        out = {"cover.top": self.top, "cover.level": self.level, "cover.ceiling": self.ceiling.top}
        if self.roofed:
            out["cover.low"] = self.low
        return out
