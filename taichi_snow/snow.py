"""The snow: gravity plus drag toward nearby air (MODEL.md 2.11-2.12), collision and respawn,
and the snow's reaction on the air (2.13), summed in the same pass over snow-air pairs.

On the grid air (air.model: grid) the flake reads the wind interpolated at its position and
gives its drag impulse back to the faces (grid/coupling.py); the drag rate is k = b sigma, the
particle model's at the lattice's mean density, so the formulas below serve both models.

The flakes are kept sorted by cell (a counting sort every SORT_EVERY steps), so that flakes next
in memory query the same air; `id` follows each flake, so snapshots, respawn randomness and the
watchdog's report name flakes by their original index, whatever the order in memory.
"""
import math

import numpy as np
import taichi as ti

from . import runtime

from .accumulate import ChunkSums
from .binning import Grid, wrap
from .cover.erosion import BLOWN, SETTLE
from .cover.surface import LOW, TOP
from .grid.coupling import Coupling
from .lattice import BUILDING, MOVER, WALL
from .rng import uniform3
from .runtime import fill
from .weights import w2

GRAVITY = 9.81
SORT_EVERY = 16     # steps between counting sorts of the flakes (see docs/results/speed.md)
DRAG_NS = 150       # per flake and step, ~27 air candidates (for choosing serial loops)
EXP_SERIES = 1e-6   # stable: below this k dt, (1 - exp(-k dt)) / k is taken as dt (its limit)
TINY_WEIGHT = 1e-30  # stable: a flake with no air in reach divides by this, not by 0


def still_air_sigma(scene) -> float:
    """Mean of sum w2 around a random point of the lattice: n pi re^3 / 3 (MODEL.md, Scale)."""
    s = scene.domain.spacing
    re = scene.snow.reach * s
    return math.pi * re ** 3 / (3.0 * s ** 3)


def drag_coefficient(scene) -> float:
    """b from `drag`, or from `fall_speed` = g / (b * n pi re^3 / 3)."""
    if scene.snow.drag is not None:
        return float(scene.snow.drag)
    return GRAVITY / (scene.snow.fall_speed * still_air_sigma(scene))


@ti.data_oriented
class Snow:
    force_atomic = False      # tests: run the GPU's atomic reaction sums on the CPU

    def __init__(self, scene, layout, air, cfg, cover=None, erosion=None, solids=None):
        periodic = cfg.periodic
        self.count = scene.snow.count
        self.air = air                                  # None for the conventional foil; the GridAir on a grid
        self.on_grid = cfg.grid
        self.disperses = self.on_grid and air.disperses     # grid/turbulence.py
        self.has_air = air is not None and not self.on_grid    # air particles
        self.size = tuple(float(s) for s in scene.domain.size)
        self.periodic = tuple(periodic)
        self.seed = int(scene.seed)
        self.re = float(scene.snow.reach * scene.domain.spacing)
        self.cd = float(scene.snow.collision_distance)
        self.query = max(self.re, self.cd)
        self.sigma = still_air_sigma(scene)
        self.jitter = float(scene.air.jitter)
        self.boxes = scene.boxes()
        self.collides = cfg.collides
        self.cover = cover                              # the snow cover (cover/surface.py), or None
        self.covers = cover is not None                 # then the cover, not the air, meets the boxes
        self.erosion = erosion                          # the wind lifting the cover (cover/erosion.py), or None
        self.erodes = erosion is not None
        self.solids = solids                            # mesh buildings and terrain (geometry/field.py), or None
        self.meshes = solids is not None and solids.meshes
        self.terrain = solids is not None and solids.terrain
        self.reacts = cfg.reacts
        self.stable = cfg.stable                        # exact drag and reaction
        self.serial = runtime.serial(self.count, DRAG_NS)
        n = max(1, self.count)
        self.pos = runtime.vector(3, float, n)
        self.vel = runtime.vector(3, float, n)
        self.id = runtime.field(ti.i32, n)                   # original index of the flake at each slot
        self.sorts = (self.has_air or self.on_grid) and self.count > 1
        if self.sorts:     # by the neighbour cells of the air particles, or by the grid air's cells
            cell = min(air.h) if self.on_grid else self.query
            self.grid = Grid(self.pos, self.count, self.size, cell, periodic)
            self.tmp_vec = runtime.vector(3, float, n)
            self.tmp_id = runtime.field(ti.i32, n)
        else:
            self.grid = None
        # The reaction's sums, per chunk of flakes and free air particle: on the CPU each chunk is
        # one serial run over consecutive flakes, so no float atomics and a fixed summation order
        # (the chunks are added in order); on a GPU one chunk, summed with atomics.
        self.atomic = Snow.force_atomic or cfg.atomic
        if self.on_grid:   # the reaction's sums are over the grid's faces
            self.coupling = Coupling(air, self.count, float(scene.domain.spacing), cfg, self.serial)
            self.sums_reaction = self.reacts
            self.sums = self.coupling.sums
        else:
            self.sums_reaction = self.reacts and air.n_free > 0
            self.sums = (ChunkSums(4, self.count, air.n_free, cfg.chunks, self.atomic, self.serial)
                         if self.sums_reaction else None)
        self.b = runtime.field(float, ())
        self.alpha_b = runtime.field(float, ())
        # b dt and alpha_b b dt, made once per substep before the loops that use them: fast_math
        # lets the compiler regroup a product of loop invariants (b * w * dt as (b * dt) * w), and
        # how it does depends on the kernel around it, so the fused and the profiled step would
        # part in the last bit. A product read from a field has one grouping.
        self.rate_dt = runtime.vector(2, float, ())
        self.grid_drag = runtime.vector(2, float, ())      # the grid's (e, frac) of exact_drag, per substep
        self.respawned = runtime.field(ti.i32, 2)           # [ground, collision]
        self.spawn_lo = runtime.vector(3, float, ())
        self.spawn_hi = runtime.vector(3, float, ())
        self.b0 = drag_coefficient(scene)
        fill(self.b, self.b0)
        fill(self.alpha_b, scene.snow.reaction)
        fill(self.spawn_lo, scene.snow.spawn.min)
        fill(self.spawn_hi, scene.snow.spawn.max)
        if self.count:
            fill(self.pos, layout.snow_pos)
            fill(self.vel, np.tile(self.respawn_velocity(), (self.count, 1)))
            fill(self.id, np.arange(self.count, dtype=np.int32))

    def respawn_velocity(self):
        """A new flake starts at its still-air fall speed, g / (b sigma)."""
        b = self.b0
        return np.array([0.0, -GRAVITY / (b * self.sigma) if b > 0 else 0.0, 0.0])

    # -- snow-air drag and collision: the per-pair work of the neighbour loop ----------------
    @ti.func
    def drag_pair(self, i, j, d, r, acc: ti.template()):
        w = w2(r, self.re)
        u = self.air.vel[j]
        acc[0] += w * u[0]
        acc[1] += w * u[1]
        acc[2] += w * u[2]
        acc[3] += w
        if ti.static(self.collides):
            k = self.air.kind[j]
            solid = k == MOVER or k == WALL
            if ti.static(not self.covers):
                solid = solid or k == BUILDING
            if solid and r < self.cd:
                acc[4] = 1.0
        if ti.static(self.sums_reaction):          # (2.13): this pair's pull on air particle j
            if j < self.air.n_free and w > 0.0:
                v = self.vel[i]                     # u_i^n: the flake is written after its pairs
                self.sums.add(i, j, ti.Vector([w * v[0], w * v[1], w * v[2], w]))

    @ti.func
    def in_building(self, p):
        hit = False
        for k in ti.static(range(len(self.boxes))):
            lo, hi = ti.static(self.boxes[k])
            if lo[0] <= p[0] <= hi[0] and lo[1] <= p[1] <= hi[1] and lo[2] <= p[2] <= hi[2]:
                hit = True
        return hit

    # The phases: ti.funcs of (t, dt, sub, step), run by step.phases().
    @ti.func
    def advance(self, t, dt, sub, step):
        """(2.11) u += dt (sum_j -b (u - u_j) w2 + g), (2.12) r += u dt; then collide/respawn.
        With the reaction on, the same pairs also sum the snow's pull on the air (2.13)."""
        if ti.static(self.stable):
            self.rate_dt[None] = ti.Vector([self.b[None] * dt, self.alpha_b[None] * self.b[None] * dt])
            if ti.static(self.on_grid):   # k = b sigma is the same for every flake: its exp once
                self.grid_drag[None] = self.exact_drag(self.b[None] * self.sigma, self.rate_dt[None][0] * self.sigma, dt)
        if ti.static(self.sums_reaction):
            self.sums.run(self.count, self.flake, sub, dt)
        else:
            ti.loop_config(serialize=self.serial)
            for i in range(self.count):
                self.flake(i, sub, dt)

    @ti.func
    def exact_drag(self, k, x, dt):
        """du/dt = -k (u - u_air) + g integrated exactly over dt (x = k dt): u += (u_air - u) e +
        g frac, with e = 1 - exp(-k dt) and frac = e / k (-> dt as k -> 0)."""
        e = -ti.math.exp(-x) + 1.0
        frac = dt
        if x > EXP_SERIES:
            frac = e / k
        return ti.Vector([e, frac])

    @ti.func
    def flake(self, i, sub, dt):
        g = ti.Vector([0.0, -GRAVITY, 0.0])
        p, u = self.pos[i], self.vel[i]
        acc = ti.Vector([0.0, 0.0, 0.0, 0.0, 0.0])
        sidx, sw = ti.Matrix.zero(ti.i32, 3, 6), ti.Matrix.zero(float, 3, 3)   # the grid's stencil
        w = ti.Vector([0.0, 0.0, 0.0])                                        # and wind
        if ti.static(self.has_air):
            self.air.fine.for_each_neighbor(i, p, self.query, self.drag_pair, acc)
        elif ti.static(self.on_grid):  # the interpolated wind, at the lattice's mean density
            sidx, sw = self.coupling.stencils(p)
            w = self.coupling.wind(sidx, sw)
            acc = ti.Vector([w[0] * self.sigma, w[1] * self.sigma, w[2] * self.sigma, self.sigma, 0.0])
        else:  # the conventional foil: drag against seeded random jitter, mean density
            jit = (uniform3(self.id[i], sub, 0, self.seed) * 2.0 - 1.0) * self.jitter
            acc = ti.Vector([jit[0] * self.sigma, jit[1] * self.sigma, jit[2] * self.sigma, self.sigma, 0.0])
        su = ti.Vector([acc[0], acc[1], acc[2]])
        if ti.static(self.stable and self.on_grid):   # the wind itself is the drag's target
            ef = self.grid_drag[None]
            u = u + (w - u) * ef[0] + g * ef[1]
        elif ti.static(self.stable):
            ef = self.exact_drag(self.b[None] * acc[3], self.rate_dt[None][0] * acc[3], dt)
            u_air = su / ti.max(acc[3], TINY_WEIGHT)
            u = u + (u_air - u) * ef[0] + g * ef[1]
        else:
            u = u + dt * (-self.b[None] * (u * acc[3] - su) + g)
        if ti.static(self.on_grid and self.sums_reaction):   # the drag impulse, back to the faces
            self.coupling.splat(i, sidx, sw, u - self.vel[i] - g * dt)
        if ti.static(self.disperses):   # on the grid: the unresolved eddies' random walk
            p = p + self.air.dispersal(p, uniform3(self.id[i], sub, 2, self.seed), dt)
        p = p + u * dt
        hit = acc[4] > 0.0
        if ti.static(len(self.boxes) > 0 and not self.on_grid and not self.covers):
            hit = hit or self.in_building(p)
        for a in ti.static(range(3)):
            if ti.static(self.periodic[a]):
                p[a] = wrap(p[a], self.size[a])
            elif ti.static(a != 1):
                if p[a] < 0.0 or p[a] > self.size[a]:
                    p[a] = ti.min(ti.max(p[a], 0.0), self.size[a])
                    u[a] = 0.0
        if p[1] > self.size[1]:
            p[1] = self.size[1]
            u[1] = ti.min(u[1], 0.0)
        if ti.static(self.on_grid and self.collides and not self.covers):   # solid cells, grown boxes, movers
            hit = hit or self.air.blocked(p)
        elif ti.static(self.on_grid and self.covers):    # the cover meets the boxes (below)
            hit = hit or self.air.mover_hit(p)
        if ti.static(self.meshes and not self.covers):  # a mesh building's surface (with a cover: touch)
            hit = hit or self.solids.distance(p) < 0.0
        floor = 0.0
        if ti.static(self.terrain):
            floor = self.solids.ground(p[0], p[2])
        ground = p[1] < floor
        blown = False
        if ti.static(self.covers):      # roofs, box faces and the snow's surface (cover/surface.py)
            ground = False
            if not hit:
                where, c, side = 0, ti.Vector([0, 0]), 0
                where, c, side, p, u = self.cover.touch(self.pos[i], p, u)
                hit = side > 0
                if where != 0:
                    fate = SETTLE
                    if ti.static(self.erodes):    # the wind may keep it from settling (cover/erosion.py)
                        if where == TOP:          # (the sheltered ground under a roof keeps what lands)
                            fate, p, u = self.erosion.fate(self.id[i], sub, c, p, u)
                    if fate == SETTLE:
                        load = self.cover.quanta            # the quanta of snow it brings down
                        if ti.static(self.erodes):
                            load = self.erosion.load_of(self.id[i])
                        self.cover.deposit(p, c, load, where == LOW)
                        ground = True
                    blown = fate == BLOWN
        if ground or hit or blown:
            if ground or hit:
                ti.atomic_add(self.respawned[1 - ti.cast(ground, ti.i32)], 1)
            if ti.static(self.erodes):
                if ground:                          # a new flake brings new snow; one blown on keeps its own
                    self.erosion.renew(self.id[i])
            vy0 = 0.0                               # a new flake starts at its still-air fall speed
            if self.b[None] > 0:
                vy0 = -GRAVITY / (self.b[None] * self.sigma)
            lo, hi = self.spawn_lo[None], self.spawn_hi[None]
            p = lo + uniform3(self.id[i], sub, 1, self.seed) * (hi - lo)
            u = ti.Vector([0.0, vy0, 0.0])
        self.pos[i] = p
        self.vel[i] = u

    # -- the reaction (2.13): the chunks' sums, applied to each free air particle --------------
    @ti.func
    def reaction(self, t, dt, sub, step):
        """f_j = sum_i -alpha_b b (u_j^{n+1} - u_i^n) w2(|r_i^n - r_j^{n+1}|), for the next step.

        The sums were made by `advance`; this adds the chunks in order and clears them. The
        stable integrator applies the same drag exactly: u_j relaxes toward the w2-weighted
        snow velocity at rate k = alpha_b b sum w2, so f dt = (u_snow - u_j)(1 - exp(-k dt)).
        On the grid the flakes' impulses are added to the faces (grid/coupling.py).
        """
        if ti.static(self.on_grid):   # the impulses, added to the faces before the next projection
            self.coupling.reaction(self.alpha_b[None])
        else:
            ti.loop_config(serialize=self.sums.serial_take)
            for j in range(self.air.n_free):
                acc = self.sums.take(j)
                su = ti.Vector([acc[0], acc[1], acc[2]])
                u = self.air.vel[j]
                k = self.alpha_b[None] * self.b[None]
                if ti.static(self.stable):
                    f = ti.Vector([0.0, 0.0, 0.0])
                    if acc[3] > 0.0:
                        e = -ti.math.exp(-self.rate_dt[None][1] * acc[3]) + 1.0   # 1 - exp(-k sum w2 dt)
                        f = (su / acc[3] - u) * e / dt
                    self.air.force[j] = f
                else:
                    self.air.force[j] = -k * (u * acc[3] - su)

    # -- keeping the flakes in cell order, for locality ------------------------------------------
    def sort(self):
        """Counting-sort the flakes by cell (stable, so deterministic)."""
        if self.sorts:
            self.grid.build()
            for f, tmp in ((self.pos, self.tmp_vec), (self.vel, self.tmp_vec), (self.id, self.tmp_id)):
                self.grid.reorder(f, tmp)

    def order(self):
        """The original index of the flake in each slot."""
        return self.id.to_numpy()[: self.count]

    def max_speed(self) -> float:
        return runtime.max_norm(self.vel, self.count)
