"""Erosion and drift (scene key cover.erosion): the wind lifts the cover, flakes carry it downwind.

The near-surface wind U is read every ERODE_EVERY substeps `height` above the snow's surface, on a
map no finer than the air resolves (cells of the particle air's spacing or of the grid's, or the
cover's columns where those are coarser; bilinear to each column): on the grid air, interpolated
from the faces, `height` half a cell (the lowest fluid cells' centres over flat ground; over the
solid cells of terrain or a roof the point is raised to the first fluid cell's centre: with no-slip
ghosts a point half a cell over a slope's staircase of GROUND cells blended in the solid cell under
it, up to half the wind lost, measured); on the
particle air, the w2-weighted mean of the free air particles within the snow's reach, `height` one
lattice spacing (the first free layer over the ground). Reading it per column was 4-16 readings
of the same blur of the air per cell, and most of the cover's cost on the particle air. The friction
velocity is taken from it by the log law over snow, u* = kappa U / ln(height / Z0), or under a
boundary_layer wind by the grid's wall function, u* = kappa U / ln((height + z0) / z0) at the wind's
roughness (near_law); so is the threshold's, from `threshold`, or the threshold is the speed whose u*
is `friction_threshold` (u*t, the literature's way to say it).

  - Erosion: a column whose U passes `threshold` loses snow at the Tominaga-type flux
    A rho_air (u*^2 - u*t^2) (kg/m^2/s, scaled by `accelerate` like the snowfall), into its
    `lifted` store (at most LIFT_STORE flake loads wait there).
  - Deposition: a flake that lands settles with the probability 1 - (U / threshold)^2 (Tominaga's
    deposition factor; all of them in calm air, none above the threshold). One flake in CARRIERS
    (by its id) that does not settle is lifted again: it leaves the surface upward at its fall
    speed or up to twice it and goes on in the wind (saltation), taking its share of its column's
    lifted snow (at the end of the cover's phase, from the list of the substep's lifts). The other
    flakes that do not settle are blown on: they respawn in the spawn box with their snow, which
    lands elsewhere later.
  - Every move is whole quanta: cover + lifted + what the flakes carry = snowfall delivered, exactly.
    The order of the flakes does not matter: a column's lifted snow is split evenly among the flakes
    lifted from it in a substep (the rest waits), counted with integer atomics.
  - Only the carriers' loads can differ from a flake's share (a flake that is blown on or collides
    keeps its load, a new flake gets the share), so only they have a load, kept by id (id / CARRIERS)
    and read only when one settles: read every substep by every carrier (a random access by id, the
    slots being sorted by place) it was most of the erosion's cost at 1M flakes (measured).
  - The wind over the cover changes slowly next to a substep: it is read, and the erosion advanced
    by ERODE_EVERY substeps at once, every ERODE_EVERY substeps; the hand-over runs every substep.
"""
import math

import numpy as np
import taichi as ti

from .. import runtime
from ..physics import KAPPA, RHO_AIR, Z0_SNOW as Z0, wall_drag
from ..rng import uniform
from ..runtime import fill

CARRIERS = 4        # one flake in CARRIERS (id % CARRIERS == 0) may be lifted back into the air from the cover
ERODE_EVERY = 4     # substeps between readings of the wind over the cover (and steps of the erosion)
WIND_NS = 400       # per reading of the near-surface wind on the particle air (~27 candidates), for serial loops
LIFT_STORE = 4      # flake loads that a column's lifted snow may hold, waiting for carriers
LIFT_GAP = 1e-3     # m: a lifted flake starts this far above the snow
SETTLE, LIFT, BLOWN = 0, 1, 2


def near_law(scene, height) -> float:
    """u*^2 / U^2 of the log law, U read `height` over the surface: under a boundary_layer wind the
    wall function's (physics.wall_drag at its roughness), else the law over snow, ln(height / Z0)."""
    layer = [w for w in scene.wind if w.type == "boundary_layer"]
    if layer:
        return wall_drag(height, float(layer[0].roughness))
    return (KAPPA / math.log(height / Z0)) ** 2


@ti.data_oriented
class Erosion:
    def __init__(self, scene, cover, air, count):
        e, c = scene.cover.erosion, scene.cover
        self.cover, self.air = cover, air           # the air model (air/base.py): near_wind, near_height
        self.seed = int(scene.seed)
        self.height = float(air.near_height)
        law = near_law(scene, self.height)                           # u*^2 / U^2 at the sampling height
        # the speed threshold, or the one whose u* is friction_threshold
        self.threshold = float(e.threshold) if e.threshold is not None else float(e.friction_threshold) / math.sqrt(law)
        # quanta of depth lifted per simulated second per (U^2 - U_t^2)
        self.coef = float(e.rate) * RHO_AIR * law / float(c.density) * float(c.accelerate) / cover.dq
        self.kick = float(cover.budget.fall_speed)     # a lifted flake leaves at 1-2x its fall speed
        self.store = LIFT_STORE * cover.quanta
        shape = cover.shape
        self.serial = cover.serial
        self.wind = runtime.field(float, shape)          # U of each column, for the next landings
        # U is read on a map no finer than the air resolves (the particle air's spacing, the grid's
        # cells; the cover's columns where they are coarser) and interpolated to the columns
        h_air = tuple(float(h) for h in air.near_cell)
        size = tuple(float(scene.domain.size[a]) for a in (0, 2))
        self.map_shape = tuple(max(1, int(round(size[k] / max(cover.cell[k], h_air[k])))) for k in range(2))
        self.map_cell = tuple(size[k] / self.map_shape[k] for k in range(2))
        self.map_serial = runtime.serial(self.map_shape[0] * self.map_shape[1], WIND_NS)
        self.near = runtime.field(float, self.map_shape)
        self.lifted = runtime.field(ti.i32, shape)       # quanta lifted, waiting for carriers
        self.share = runtime.field(ti.i32, shape)        # each carrier's share, from the last substep
        self.carriers = runtime.field(ti.i32, shape)     # flakes lifted from the column this substep
        self.n_carriers = max(1, -(-count // CARRIERS))   # flakes with id % CARRIERS == 0
        n = self.n_carriers
        self.load = runtime.field(ti.i32, n)              # quanta each carrier carries, by id / CARRIERS
        self.lifts = runtime.vector(2, ti.i32, n)         # this substep's lifts: (id / CARRIERS, the column's flat index)
        self.n_lifts = runtime.field(ti.i32, ())          # ... how many (each carrier lifts at most once a substep)
        self.counts = runtime.field(ti.i32, 2)            # [flakes lifted from the cover, flakes blown on]
        fill(self.load, np.full(n, cover.fresh, np.int32))

    # -- the flake's side (Snow.flake) --------------------------------------------------------------
    @ti.func
    def load_of(self, fid):
        """The quanta that flake `fid` (its id) brings down when it settles."""
        load = self.cover.fresh
        if fid % CARRIERS == 0:
            load = self.load[fid // CARRIERS]
        return load

    @ti.func
    def renew(self, fid):
        """A new flake (after it settled) carries a flake's share."""
        if fid % CARRIERS == 0:
            self.load[fid // CARRIERS] = self.cover.fresh

    @ti.func
    def fate(self, fid, sub, c, p, u):
        """A flake that touched the top surface of column c: SETTLE, LIFT (p, u moved off the surface,
        its share handed over at the end of the cover's phase) or BLOWN."""
        U = self.wind[c]
        settle = 1.0 - (U / self.threshold) ** 2
        out = SETTLE
        if uniform(fid, sub, 6, self.seed) >= settle:
            out = BLOWN
            if fid % CARRIERS == 0:
                out = LIFT
                p[1] = self.cover.level[c][0] + self.cover.rise(c, p, False) + LIFT_GAP
                u[1] = self.kick * (1.0 + uniform(fid, sub, 7, self.seed))
                self.lifts[ti.atomic_add(self.n_lifts[None], 1)] = ti.Vector([fid // CARRIERS, c[0] * self.cover.shape[1] + c[1]])
                ti.atomic_add(self.carriers[c], 1)
            ti.atomic_add(self.counts[out - 1], 1)
        return out, p, u

    # -- the wind over the cover, the lift and the hand-over: a phase of (t, dt, sub, step) ---------
    @ti.func
    def read_wind(self, sub):
        """Every ERODE_EVERY substeps, the near-surface wind U at each cell of the wind map: `height`
        over the cover's surface at the cell's centre (a loop of its own in the cover's phase, run in
        parallel where it is long)."""
        ti.loop_config(serialize=self.map_serial)
        for i, k in ti.ndrange(*self.map_shape):
            if sub % ERODE_EVERY == 0:
                x = (ti.cast(i, float) + 0.5) * self.map_cell[0]
                z = (ti.cast(k, float) + 0.5) * self.map_cell[1]
                c = self.cover.column(ti.Vector([x, 0.0, z]))
                self.near[i, k] = self.air.near_wind(ti.Vector([x, self.cover.surface(c) + self.height, z]))

    @ti.func
    def map_index(self, f, k: ti.template()):
        """Map cells i0, i1 around the fractional index f along map axis k, and the weight of i1."""
        i0 = ti.cast(ti.floor(f), ti.i32)
        t = f - ti.cast(i0, float)
        i1 = i0 + 1
        n = self.map_shape[k]
        if ti.static(self.cover.periodic[2 * k]):
            i0, i1 = (i0 + n) % n, (i1 + n) % n
        else:
            i0, i1 = ti.min(ti.max(i0, 0), n - 1), ti.min(ti.max(i1, 0), n - 1)
        return i0, i1, t

    @ti.func
    def column_wind(self, c):
        """U at column c's centre: bilinear on the wind map."""
        fx = (ti.cast(c[0], float) + 0.5) * self.cover.cell[0] / self.map_cell[0] - 0.5
        fz = (ti.cast(c[1], float) + 0.5) * self.cover.cell[1] / self.map_cell[1] - 0.5
        i0, i1, tx = self.map_index(fx, 0)
        k0, k1, tz = self.map_index(fz, 1)
        return ((self.near[i0, k0] * (1.0 - tx) + self.near[i1, k0] * tx) * (1.0 - tz)
                + (self.near[i0, k1] * (1.0 - tx) + self.near[i1, k1] * tx) * tz)

    @ti.func
    def column(self, c, flat, sub, dt):
        """Column c's part of the cover's phase (Cover.update): every ERODE_EVERY substeps its wind
        read and ERODE_EVERY x dt of erosion; every substep the hand-over of its lifted snow."""
        if sub % ERODE_EVERY == 0:
            self.lift(c, flat, sub, dt * ERODE_EVERY)
        self.hand_over(c)

    @ti.func
    def lift(self, c, flat, sub, dt):
        """Column c's wind read, and dt of erosion into its lifted store."""
        U = self.column_wind(c)
        self.wind[c] = U
        have = self.cover.top[c]
        if U > self.threshold and have > 0:
            x = self.coef * (U * U - self.threshold * self.threshold) * dt
            n = ti.cast(ti.floor(x + uniform(flat, sub, 8, self.seed)), ti.i32)
            n = ti.min(ti.min(n, have), self.store - self.lifted[c])
            if n > 0:
                self.cover.top[c] = have - n
                self.lifted[c] += n

    @ti.func
    def hand_over(self, c):
        """The flakes lifted from column c this substep share its lifted snow (the rest waits)."""
        m = self.carriers[c]
        s = 0
        if m > 0:
            s = self.lifted[c] // m
            self.lifted[c] -= s * m
            self.carriers[c] = 0
        self.share[c] = s

    @ti.func
    def hand_loads(self):
        """After every column's hand-over: each flake lifted this substep takes its share (serial on
        the CPU: a substep's lifts are few, next to a parallel launch's cost)."""
        ti.loop_config(serialize=ti.static(runtime.on_cpu()))
        for k in range(self.n_lifts[None]):
            j, flat = self.lifts[k][0], self.lifts[k][1]
            self.load[j] += self.share[flat // self.cover.shape[1], flat % self.cover.shape[1]]
        self.n_lifts[None] = 0

    # -- readouts --------------------------------------------------------------------------------
    def carried(self, count) -> int:
        """Quanta the flakes carry and the quanta waiting to be carried (between steps: no share due)."""
        n = -(-count // CARRIERS)
        load = self.load.to_numpy()[:n].astype(np.int64)
        others = (count - n) * self.cover.fresh           # every other flake carries a new flake's share
        return int(load.sum()) + others + int(self.lifted.to_numpy().astype(np.int64).sum())

    def fields(self):
        return {"erosion.wind": self.wind, "erosion.near": self.near, "erosion.lifted": self.lifted, "erosion.share": self.share,
                "erosion.carriers": self.carriers, "erosion.load": self.load,
                "erosion.counts": self.counts}
