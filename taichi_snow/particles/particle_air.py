"""The seed's particle air: free particles kept roughly incompressible by pairwise repulsion
(docs/model.md 2.6-2.10), an implementation of the air interface (air/base.py).

Fixed particles (layers, walls, buildings) and movers sit in the same arrays after the free
ones, so they take part as neighbours; only the free prefix is integrated. A flake drags against
the w2-weighted mean of the air within its reach (2.11), and the same pairs sum its reaction on
each free particle (2.13), applied by `react` after the snow's phase.
"""
import numpy as np
import taichi as ti

from .. import runtime
from ..air.base import AirModel, in_boxes
from ..bins import Bins, wrap
from ..chunk_sums import ChunkSums
from ..physics import NEIGHBOURS, still_air_sigma
from ..runtime import fill
from ..step import Phase
from ..layout import BUILDING, FREE, MOVER, WALL
from .movers import Movers
from .weights import w1, w2

REPULSION_NS = 1000   # per particle and step, ~108 candidates over the half stencil (for serial loops)
R_FLOOR = 0.05        # stable: pair distances below this many spacings count as this far (w1 finite)
STIFFNESS_LIMIT = 0.5  # stable: omega h (and nu h) kept under this, h the substep
MIN_COLLISION = 1e-3   # stable: the collision distance floor, in spacings, for the no-tunnelling limit
KINDS = ("free air", "fixed air", "building", "mover", "wall", "building")   # by lattice kind, for reports


@ti.data_oriented
class ParticleAir(AirModel):
    name = "particles"
    force_atomic = False      # tests: run the GPU's atomic repulsion sums on the CPU

    @classmethod
    def build(cls, scene, layout, cfg, wind, solids=None):
        return cls(scene, layout, wind, cfg)

    def __init__(self, scene, layout, wind, cfg):
        self.make_sample()
        periodic = cfg.periodic
        self.scene = scene
        self.layout = layout
        self.spacing = float(scene.domain.spacing)
        self.cfg = cfg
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
        self.sigma = still_air_sigma(scene.air.reach, self.spacing)        # mean sum w2 at the air's reach
        if self.count:
            fill(self.pos, layout.air_pos)
            fill(self.kind, layout.air_kind)
            fill(self.mask, layout.wind_mask)
        self.bins = Bins(self.pos, self.count, self.size, self.re, periodic)       # repulsion, at r*
        # The repulsion meets each pair once (Newton's third law), from every particle, fixed ones
        # too; what a pair gives the other particle is summed per chunk of owners (each chunk run
        # serially on the CPU: no float atomics, a fixed order), or with atomics on a GPU.
        self.atomic = ParticleAir.force_atomic or cfg.atomic
        self.shares = ChunkSums(3, self.count, self.n_free, cfg.chunks, self.atomic, self.serial_pairs)
        # The snow's neighbours, at r^{n+1}: cells of the snow's reach give ~27 candidates, not ~216.
        self.snow_re = float(scene.snow.reach * scene.domain.spacing)
        self.cd = float(scene.snow.collision_distance)
        self.query = max(self.snow_re, self.cd)
        self.sort_cell = self.query           # the flakes are sorted by the snow bins' cells
        self.snow_bins = Bins(self.pos, self.count, self.size, self.query, periodic)
        self.collides = cfg.collides
        self.covers = scene.cover is not None          # then the cover, not the air, meets the boxes
        self.boxes = scene.boxes() if not self.covers else []
        self.near_height = self.spacing                # the first free layer over the ground
        self.near_cell = (self.spacing, self.spacing)
        self.movers = None
        movers = np.flatnonzero(layout.air_kind == MOVER)
        if cfg.has_movers:
            first = int(movers[0]) if len(movers) else self.count
            self.movers = Movers(scene.movers, layout, first, self.size, self.periodic, self.pos, self.vel)
        self.reacts = cfg.reacts and self.n_free > 0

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
        self.bins.for_each_pair_once(a, self.pos[a], self.re, self.repulsion_pair, acc)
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
            r = (self.bins.min_image(self.pos[i] - centre)).norm()
            if r < radius:
                self.vel[i] += dv * (1.0 - r / radius)


    # -- the flake's side (snow.Snow.flake) -----------------------------------------------------
    @ti.func
    def drag_pair(self, i, j, d, r, acc: ti.template()):
        """Flake i and air particle j: the drag's weighted sums (2.11), the collision, and the
        pair's pull on the air (2.13)."""
        w = w2(r, self.snow_re)
        u = self.vel[j]
        acc[0] += w * u[0]
        acc[1] += w * u[1]
        acc[2] += w * u[2]
        acc[3] += w
        if ti.static(self.collides):
            k = self.kind[j]
            solid = k == MOVER or k == WALL
            if ti.static(not self.covers):
                solid = solid or k == BUILDING
            if solid and r < self.cd:
                acc[4] = 1.0
        if ti.static(self.reacts):                  # (2.13): this pair's pull on air particle j
            if j < self.n_free and w > 0.0:
                v = self.snow.vel[i]                # u_i^n: the flake is written after its pairs
                self.sums.add(i, j, ti.Vector([w * v[0], w * v[1], w * v[2], w]))

    @ti.func
    def sample(self, i, p, v, sub):
        acc = ti.Vector([0.0, 0.0, 0.0, 0.0, 0.0])
        self.snow_bins.for_each_neighbor(i, p, self.query, self.drag_pair, acc)
        s = self.empty_sample(ti.Vector([acc[0], acc[1], acc[2]]), acc[3])
        s.hit = ti.cast(acc[4] > 0.0, ti.i32)
        return s

    @ti.func
    def solid_at(self, p, s):
        """A solid air particle within the collision distance (met in sample), or a box's inside."""
        return s.hit != 0 or in_boxes(self.boxes, p)

    # -- the cover's side (cover/erosion.py) ----------------------------------------------------
    @ti.func
    def gather(self, i, j, d, r, acc: ti.template()):
        if self.kind[j] == FREE:
            w = w2(r, self.snow_re)
            v = self.vel[j]
            acc[0] += w * v[0]
            acc[1] += w * v[2]
            acc[2] += w

    @ti.func
    def near_wind(self, p):
        """The w2-weighted mean horizontal speed of the free air within the snow's reach of p."""
        U = 0.0
        acc = ti.Vector([0.0, 0.0, 0.0])
        self.snow_bins.for_each_neighbor(-1, p, self.snow_re, self.gather, acc)
        if acc[2] > 0.0:
            U = ti.sqrt(acc[0] * acc[0] + acc[1] * acc[1]) / acc[2]
        return U

    # -- the reaction (2.13): the chunks' sums, applied to each free air particle ----------------
    def couple(self, snow):
        self.snow = snow
        if self.reacts:
            self.sums = ChunkSums(4, snow.count, self.n_free, self.cfg.chunks, snow.atomic, snow.serial)
        return self.sums

    @ti.func
    def react(self, t, dt, sub, step):
        """f_j = sum_i -alpha_b b (u_j^{n+1} - u_i^n) w2(|r_i^n - r_j^{n+1}|), for the next step.

        The sums were made by the snow's phase; this adds the chunks in order and clears them. The
        stable integrator applies the same drag exactly: u_j relaxes toward the w2-weighted snow
        velocity at rate k = alpha_b b sum w2, so f dt = (u_snow - u_j)(1 - exp(-k dt))."""
        snow = self.snow
        ti.loop_config(serialize=self.sums.serial_take)
        for j in range(self.n_free):
            acc = self.sums.take(j)
            su = ti.Vector([acc[0], acc[1], acc[2]])
            u = self.vel[j]
            k = snow.alpha_b[None] * snow.b[None]
            if ti.static(self.stable):
                f = ti.Vector([0.0, 0.0, 0.0])
                if acc[3] > 0.0:
                    e = -ti.math.exp(-snow.rate_dt[None][1] * acc[3]) + 1.0   # 1 - exp(-k sum w2 dt)
                    f = (su / acc[3] - u) * e / dt
                self.force[j] = f
            else:
                self.force[j] = -k * (u * acc[3] - su)

    # -- the step -------------------------------------------------------------------------------
    def phases(self) -> list:
        out = [Phase("forcing", "air", self.forcing,
                     "(2.6) u* = u + f dt, (2.7) r* = r + u* dt; f = wind + the carried reaction")]
        if self.movers is not None:
            out.append(Phase("movers", "air", self.movers.place, "movers at their path points at t + dt"))
        out.append(Phase("bin r*", "binning", self.bins.rebuild, "bins of r* for the repulsion"))
        out.append(Phase("repulsion", "air", self.repulsion,
                         "(2.8) u-hat = dt sum_j -alpha (r*_j - r*_i) w1 (and the viscosity)"))
        out.append(Phase("correct", "air", self.correct, "(2.9) u = u* + u-hat, (2.10) r = r* + u-hat dt"))
        if self.cfg.has_snow:
            out.append(Phase("bin r", "binning", self.snow_bins.rebuild, "bins of r^{n+1} for the snow"))
        return out

    def reaction_phases(self) -> list:
        if not self.reacts:
            return []
        return [Phase("reaction", "reaction", self.react,
                      "(2.13) f_j = sum_i -alpha_b b (u_j - u_i) w2, applied in the next substep")]

    def substeps(self, dt, stable) -> int:
        """The stable step's limits of this air: no mover moving more than the collision distance
        in a substep (no tunnelling), and the repulsion's stiffness, omega h under STIFFNESS_LIMIT
        with omega^2 ~ alpha x NEIGHBOURS (and nu h under it)."""
        n = 1
        if not stable:
            return n
        self.speed_now = self.max_speed()
        if self.movers is not None:
            vm = max(m.speed for m in self.scene.movers)
            n = max(n, int(np.ceil(dt * vm / max(self.scene.snow.collision_distance, MIN_COLLISION * self.spacing))))
        omega = np.sqrt(max(float(self.alpha[None]), 0.0) * NEIGHBOURS)
        return max(n, int(np.ceil(dt * omega / STIFFNESS_LIMIT)),
                   int(np.ceil(dt * self.scene.air.viscosity / STIFFNESS_LIMIT)))

    def max_speed(self) -> float:
        return runtime.max_norm(self.vel, self.count)

    def wave_alpha(self):
        return float(self.alpha[None])

    # -- the readouts ---------------------------------------------------------------------------
    def snapshot(self) -> dict:
        n = len(self.layout.air_pos)
        return {"air_pos": self.pos.to_numpy()[:n].astype(np.float64),
                "air_vel": self.vel.to_numpy()[:n].astype(np.float64),
                "air_force": self.force.to_numpy()[:n].astype(np.float64)}

    def stats(self, snap) -> dict:
        free = snap["air_kind"] == 0
        speeds = np.linalg.norm(snap["air_vel"][free], axis=1) if free.any() else np.zeros(1)
        return {"air_max_speed": float(np.max(speeds))}

    def fields(self) -> dict:
        return {"air.pos": self.pos, "air.vel": self.vel, "air.force": self.force, "air.alpha": self.alpha}

    def readout(self) -> str:
        c = self.layout.counts()
        return f"air: free {c['free']} fixed {c['fixed']} building {c['building']} mover {c['mover']}"

    def particles(self):
        return (self.pos, self.vel, self.count, self.n_free)

    def describe(self, index) -> str:
        return KINDS[int(self.layout.air_kind[index])]
