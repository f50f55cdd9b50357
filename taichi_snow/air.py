"""The air: free particles kept roughly incompressible by pairwise repulsion (MODEL.md 2.6-2.10).

Fixed particles (layers, walls, buildings) and movers sit in the same arrays after the free
ones, so they take part as neighbours; only the free prefix is integrated.
"""
import numpy as np
import taichi as ti

from . import runtime

from .accumulate import ChunkSums
from .binning import Grid, wrap
from .runtime import fill
from .weights import w1, w2

REPULSION_NS = 1000   # per particle and step, ~108 candidates over the half stencil (for serial loops)
R_FLOOR = 0.05        # stable: pair distances below this many spacings count as this far (w1 finite)
NEIGHBOURS = 26       # lattice neighbours of a particle within the repulsion's reach (3 x 3 x 3 - 1)


@ti.data_oriented
class Air:
    force_atomic = False      # tests: run the GPU's atomic repulsion sums on the CPU

    def __init__(self, scene, layout, wind, cell_min: float, cfg):
        periodic = cfg.periodic
        self.count = len(layout.air_pos)
        self.n_free = layout.n_free
        self.size = tuple(float(s) for s in scene.domain.size)
        self.periodic = tuple(periodic)
        self.re = float(scene.air.reach * scene.domain.spacing)
        self.wind = wind
        self.has_wind = wind.n > 0
        self.stable = cfg.stable
        self.r_floor = R_FLOOR * float(scene.domain.spacing)
        n = max(1, self.count)
        self.pos = runtime.vector(3, float, n)
        self.vel = runtime.vector(3, float, n)
        self.force = runtime.vector(3, float, n)   # the reaction from the snow, carried over (2.13)
        self.du = runtime.vector(3, float, n)      # the repulsion correction u-hat (2.8)
        self.serial = runtime.serial(self.n_free)                      # the per-particle loops
        self.serial_pairs = runtime.serial(self.n_free, REPULSION_NS)   # the neighbour loop
        self.kind = runtime.field(ti.i32, n)
        self.mask = runtime.field(ti.u32, n)
        self.alpha = runtime.field(float, ())
        fill(self.alpha, scene.air.repulsion)
        # Optional viscosity (not in the seed): pairwise, so it conserves momentum exactly.
        self.viscous = cfg.viscous
        self.nu = float(scene.air.viscosity)
        self.sigma = np.pi * self.re ** 3 / (3.0 * float(scene.domain.spacing) ** 3)  # mean sum w2
        if self.count:
            fill(self.pos, layout.air_pos)
            fill(self.kind, layout.air_kind)
            fill(self.mask, layout.wind_mask)
        self.grid = Grid(self.pos, self.count, self.size, self.re, periodic)       # repulsion, at r*
        # The repulsion meets each pair once (Newton's third law), from every particle, fixed ones
        # too; what a pair gives the other particle is summed per chunk of owners (each chunk run
        # serially on the CPU: no float atomics, a fixed order), or with atomics on a GPU.
        self.atomic = Air.force_atomic or cfg.atomic
        self.shares = ChunkSums(3, self.count, self.n_free, cfg.chunks, self.atomic, self.serial_pairs)
        # The snow's neighbours, at r^{n+1}: cells of the snow's reach give ~27 candidates, not ~216.
        self.fine = Grid(self.pos, self.count, self.size, cell_min, periodic)

    @ti.func
    def confine(self, i, p):
        """Wrap periodic axes; on a closed face clamp, and zero the normal velocity with it."""
        for a in ti.static(range(3)):
            if ti.static(self.periodic[a]):
                p[a] = wrap(p[a], self.size[a])
            elif p[a] < 0.0 or p[a] > self.size[a]:
                p[a] = ti.min(ti.max(p[a], 0.0), self.size[a])
                self.vel[i][a] = 0.0
        return p

    # The phases: ti.funcs of (t, dt, sub, step), listed in order in step.phases(), which runs them
    # fused into one kernel per substep or, profiling, one kernel each.
    @ti.func
    def forcing(self, t, dt, sub, step):
        """(2.6) u* = u + f dt and (2.7) r* = r + u* dt, f = wind + the carried reaction."""
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_free):
            f = self.force[i]
            if ti.static(self.has_wind):
                f += self.wind.accel(self.mask[i], self.pos[i], self.vel[i], t, dt)
            self.vel[i] += f * dt
            self.pos[i] = self.confine(i, self.pos[i] + self.vel[i] * dt)

    @ti.func
    def repulsion_pair(self, i, j, d, r, acc: ti.template()):
        """The pair (i, j), met once: f on i, -f on j (the sum in (2.8), and the viscosity)."""
        if j != i:
            f = ti.Vector([0.0, 0.0, 0.0])
            if ti.static(self.stable):
                f = -self.alpha[None] * d * w1(ti.max(r, self.r_floor), self.re)
            else:
                f = -self.alpha[None] * d * w1(r, self.re)
            if ti.static(self.viscous):
                f += self.nu / self.sigma * (self.vel[j] - self.vel[i]) * w2(r, self.re)
            acc += f
            if j < self.n_free:
                self.shares.add(i, j, -f)             # Newton's third law: -f on j

    @ti.func
    def owner(self, a, sub, dt):
        """Every pair of particle a with a partner later in the half stencil."""
        acc = ti.Vector([0.0, 0.0, 0.0])
        self.grid.for_each_pair_once(a, self.pos[a], self.re, self.repulsion_pair, acc)
        if a < self.n_free:
            self.shares.add(a, a, acc)

    @ti.func
    def repulsion(self, t, dt, sub, step):
        """(2.8) u-hat_i = dt * sum_j -alpha (r*_j - r*_i) w1(|r*_j - r*_i|)."""
        self.shares.run(self.count, self.owner, sub, dt)
        ti.loop_config(serialize=self.shares.serial_take)
        for i in range(self.n_free):
            self.du[i] = dt * self.shares.take(i)

    @ti.func
    def correct(self, t, dt, sub, step):
        """(2.9) u = u* + u-hat and (2.10) r = r* + u-hat dt."""
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_free):
            self.vel[i] += self.du[i]
            self.pos[i] = self.confine(i, self.pos[i] + self.du[i] * dt)

    @ti.kernel
    def push(self, centre: ti.math.vec3, dv: ti.math.vec3, radius: float):
        """A gust by hand: add dv, tapering to 0 at `radius`, to the free air near `centre`."""
        ti.loop_config(serialize=self.serial)
        for i in range(self.n_free):
            r = (self.grid.min_image(self.pos[i] - centre)).norm()
            if r < radius:
                self.vel[i] += dv * (1.0 - r / radius)

    def max_speed(self) -> float:
        return runtime.max_norm(self.vel, self.count)
