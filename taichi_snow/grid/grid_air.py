"""A scene on the grid air: the wind on the faces, buildings as solid cells, movers as moving solid
spheres, and the phases of one substep (grid/fluid.py does the fluid itself).

The meanings (scenes/README.md):
  - global wind acts on every fluid face at `fraction` of its strength; local wind on the fluid
    faces inside its region at full strength (wind.Wind.face_accel); gusts as for particles;
  - a building's solid cells are those whose centre lies in its box; a box that covers no cell
    centre makes solid the one cell holding its centre, so no building vanishes;
  - the eddies smaller than a cell, nu_t = l^2 |S| (grid/turbulence.py): in the momentum with
    `air.turbulence: smagorinsky` (l = C_s Delta) or `mixing_length` (the larger of that and the
    wall's mixing length), and in the snow's random walk of diffusivity K = nu_t / Sc_t
    (`air.smagorinsky` = C_s, 0 switches the walk off unless the momentum has eddies);
  - a boundary_layer wind: its flow rate held by a body force over periodic sides, or its profile
    flowing in and out of open ones, and rough walls (grid/boundary_layer.py);
  - a mover is a solid sphere of radius max(radius, 0.5 min(h)) centred on its path point at the
    end of the substep: the cells whose centre it holds are solid with its velocity, which the
    projection imposes on their faces, so the flow goes round it and leaves a wake.
"""
import math

import numpy as np
import taichi as ti

from .. import runtime
from ..air.base import AirModel
from ..physics import scene_sigma
from ..rng import uniform3
from ..bins import min_image
from ..domain import min_image as min_image_np
from ..layout import path_point
from ..paths import Paths
from ..runtime import fill
from ..step import Phase
from .boundary_layer import BoundaryLayer
from .coupling import Coupling
from .fluid import Fluid, grid_shape
from .turbulence import Eddies, mixing_length, wall_distance

GRID_CFL = 1.0         # the largest displacement in a substep, in cells (air or mover)
# A sort cell whose snow outweighs its air this many times over asks for a sort every step: the exact
# exchange reads the loading of the last sort, and heavy snow falls through a cell within a few steps
HEAVY_LOADING = 1.0
# The loading from which a flake's exchange with its air is integrated exactly (Snow.exchange): below
# it the snow is under 1 % of the pair's mass, the explicit response of the air is far from
# overshooting (mu (1 - exp(-k dt)) < 0.01) and the drag toward a fixed wind differs by that share
EXCHANGE_FROM = 0.01
CELL_NS = 10           # per cell and substep, for choosing serial loops
FLUID, BUILDING, MOVER, GROUND = 0, 1, 2, 3   # Fluid.solid's values; GROUND: a mesh building's or the terrain's
# cells (solid to the air; the snow meets the exact surface instead, geometry/field.py)


def building_cells(boxes, shape, h) -> np.ndarray:
    """Solid cells (bool, shape) of the boxes [(lo, hi), ...]: cells whose centre lies in a box;
    a box that holds no cell centre gets the one cell that holds its own centre."""
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1)
    centre = (idx + 0.5) * np.asarray(h, float)
    solid = np.zeros(shape, bool)
    for lo, hi in boxes:
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        inside = np.all((centre >= lo) & (centre <= hi), axis=-1)
        if not inside.any():
            c = np.floor(0.5 * (lo + hi) / np.asarray(h, float)).astype(int)
            inside[tuple(np.clip(c, 0, np.asarray(shape) - 1))] = True
        solid |= inside
    return solid


@ti.data_oriented
class GridAir(AirModel):
    """The grid air of one scene, an implementation of the air interface (air/base.py)."""
    name = "grid"
    uniform = True            # a flake reads the wind itself, at the lattice's mean density
    has_wind_field = True

    @classmethod
    def build(cls, scene, layout, cfg, wind, solids=None):
        return cls(scene, cfg, wind, solids)

    def __init__(self, scene, cfg, wind, solids=None):
        self.make_sample()
        air = scene.air
        self.cfg = cfg
        self.seed = int(scene.seed)
        self.spacing = float(scene.domain.spacing)
        self.sigma = scene_sigma(scene)        # the drag's weight: the particle model's at its mean density
        self.covers = scene.cover is not None  # then the cover, not the air, meets the boxes
        self.reacts = cfg.reacts
        self.shape = grid_shape(scene)
        self.size = tuple(float(s) for s in scene.domain.size)
        self.periodic = tuple(bool(p) for p in cfg.periodic)
        self.boxes = [(tuple(map(float, lo)), tuple(map(float, hi))) for lo, hi in scene.boxes()]
        self.n_movers = len(scene.movers)
        self.fluid = Fluid(self.shape, self.size, self.periodic, viscosity=float(air.kinematic_viscosity),
                           advection=air.advection, tolerance=float(air.tolerance),
                           max_iterations=int(air.max_iterations), slip=air.slip,
                           moving_solids=self.n_movers > 0,
                           solids=bool(self.boxes) or self.n_movers > 0 or solids is not None,
                           open_sides=scene.domain.sides == "open")
        self.h = tuple(float(x) for x in self.fluid.h)
        self.sort_cell = min(self.h)               # the flakes are sorted by the grid's cells
        self.near_height = 0.5 * self.h[1]         # the lowest fluid cells' centres over flat ground
        self.near_cell = (self.h[0], self.h[2])
        self.wind = wind
        self.has_wind = wind is not None and not all(wind.layered)   # sources face_accel drives
        self.collides = cfg.collides
        self.serial_cells = runtime.serial(int(np.prod(self.shape)), CELL_NS)
        self.serial_faces = runtime.serial(3 * int(np.prod(self.shape)), CELL_NS)
        self.turbulent = air.turbulence != "none"                               # the eddy viscosity in the air
        # the snow's subgrid random walk
        self.disperses = scene.snow.count > 0 and (float(air.smagorinsky) > 0 or self.turbulent)
        cd = float(scene.snow.collision_distance)
        self.cd = cd
        fixed = building_cells(self.boxes, self.shape, self.h)
        self.mover_speed = max((float(m.speed) for m in scene.movers), default=0.0)
        # per mover: the solid sphere's radius, and the snow's collision reach around its centre
        self.mover_radius = tuple(max(float(m.radius), 0.5 * min(self.h)) for m in scene.movers)
        self.mover_reach = tuple(float(m.radius) + cd for m in scene.movers)
        solid = np.where(fixed, BUILDING, FLUID).astype(np.int32)
        if solids is not None:    # cells whose centre lies in a mesh building or under the terrain
            idx = np.stack(np.meshgrid(*[np.arange(n) for n in self.shape], indexing="ij"), -1).reshape(-1, 3)
            inside = solids.solid((idx + 0.5) * np.asarray(self.h)).reshape(self.shape)
            solid[(solid == FLUID) & inside] = GROUND
        solid_vel = np.zeros(self.shape + (3,))
        if self.n_movers:
            self.paths = Paths(scene.movers)
            self.fixed = runtime.field(ti.i32, self.shape)
            fill(self.fixed, solid.copy())
            self.centre = runtime.vector(3, float, self.n_movers)
            self.centre_vel = runtime.vector(3, float, self.n_movers)
            centres, vels = self._movers_at(scene, 0.0)
            fill(self.centre, centres)
            fill(self.centre_vel, vels)
            solid, solid_vel = self._mover_cells(solid, solid_vel, centres, vels)
        fill(self.fluid.solid, solid)
        fill(self.fluid.solid_vel, solid_vel)
        walls = (solid == BUILDING) | (solid == GROUND)       # the static solids (the movers' cells come and go)
        self.eddies = None
        if self.disperses or self.turbulent:
            length = None
            if air.turbulence == "mixing_length":
                length = mixing_length(wall_distance(walls, self.h, self.periodic), float(air.mixing_limit))
            self.eddies = Eddies(self.fluid, self.serial_cells, float(air.smagorinsky), momentum=self.turbulent,
                                 length=length)
        # a boundary_layer wind: its flow rate held, rough walls, and the faces start at its profile
        layer = [k for k, w in enumerate(scene.wind) if w.type == "boundary_layer"]
        self.layer = (BoundaryLayer(self.fluid, wind, layer[0], walls,
                                    self.serial_faces)
                      if layer else None)
        if self.layer is not None:
            w = scene.wind[layer[0]]
            for f, u in zip(self.fluid.u, self.layer.initial_faces(w.speed * np.asarray(w.direction, float))):
                fill(f, u)

    # -- the initial state, in NumPy (kernels cannot run before the fields exist) ------------------
    def _movers_at(self, scene, t):
        pts = [path_point(np.asarray(m.path, float), m.speed, m.loop, t) for m in scene.movers]
        centres = np.array([p for p, _ in pts], float)
        for a in range(3):
            if self.periodic[a]:
                centres[:, a] %= self.size[a]
        return centres, np.array([v for _, v in pts], float)

    def _mover_cells(self, solid, solid_vel, centres, vels):
        idx = np.stack(np.meshgrid(*[np.arange(n) for n in self.shape], indexing="ij"), -1)
        centre = (idx + 0.5) * np.asarray(self.h)
        for m in range(self.n_movers):
            d = min_image_np(centre - centres[m], self.size, self.periodic)
            hit = (np.einsum("...i,...i", d, d) <= self.mover_radius[m] ** 2) & (solid == FLUID)
            solid[hit] = MOVER
            solid_vel[hit] = vels[m]
        return solid, solid_vel

    # -- geometry for the snow ----------------------------------------------------------------------
    @ti.func
    def min_image(self, d):
        return min_image(d, self.size, self.periodic)

    @ti.func
    def cell_of(self, p):
        I = ti.Vector([0, 0, 0])
        for a in ti.static(range(3)):
            I[a] = ti.cast(ti.floor(p[a] / self.h[a]), ti.i32)
        return self.fluid.wrap_cell(I)

    @ti.func
    def blocked(self, p):
        """Whether a flake at p collides: in a solid cell, in a building box grown by the collision
        distance, or within a mover's radius plus the collision distance of its centre."""
        s = self.fluid.solid[self.cell_of(p)]
        hit = s != FLUID and s != GROUND
        for k in ti.static(range(len(self.boxes))):
            lo, hi = ti.static(self.boxes[k])
            inside = True
            for a in ti.static(range(3)):
                if p[a] < lo[a] - self.cd or p[a] > hi[a] + self.cd:
                    inside = False
            hit = hit or inside
        return hit or self.mover_hit(p)

    @ti.func
    def over_solid(self, p):
        """p, raised where a reading there would blend in a solid cell: where the lower cell of its
        vertical stencil (the cell centres around it) is solid, to the centre of the first fluid cell
        above that one. Over a staircase of solid cells (terrain, a roof off the cells' faces) the
        point half a cell over the surface can have a solid cell under it, whose ghost velocity (with
        no-slip faces: minus the fluid's) is no wind the surface feels."""
        q = p
        if ti.static(self.fluid.solids):
            I = self.cell_of(p)
            I[1] = ti.max(ti.cast(ti.floor(p[1] / self.h[1] - 0.5), ti.i32), 0)
            top = self.fluid.shape[1] - 1
            while I[1] < top and not self.fluid.cell_fluid(I):
                I[1] += 1
            q[1] = ti.max(p[1], (ti.cast(I[1], float) + 0.5) * self.h[1])
        return q

    @ti.func
    def mover_hit(self, p):
        """Whether a flake at p is within a mover's radius plus the collision distance of its centre."""
        hit = False
        for m in ti.static(range(self.n_movers)):
            hit = hit or self.min_image(p - self.centre[m]).norm_sqr() < ti.static(self.mover_reach[m] ** 2)
        return hit

    @ti.func
    def velocity_at(self, p):
        return self.fluid.sample(p)

    # -- the flake's side (snow.Snow.flake) -------------------------------------------------------
    @ti.func
    def sample(self, i, p, v, sub):
        """The wind interpolated at p over the faces of its stencil (Mac.stencils), kept for deposit."""
        idx, frac = self.fluid.stencils(p)
        w = self.fluid.gather(self.fluid.u, idx, frac)
        mu = 0.0
        if ti.static(self.exchanges):    # the snow's mass over the air's in the flake's cell, at the last sort
            if self.load_max[None] > EXCHANGE_FROM:
                mu = self.loading[self.snow.bins.linear(self.snow.bins.cell_coord(p))]
                if mu <= EXCHANGE_FROM:
                    mu = 0.0
        return self.Sample(su=w * self.sigma, sw=self.sigma, wind=w, hit=0, idx=idx, frac=frac, mu=mu)

    @ti.func
    def deposit(self, i, s, J):
        """Flake i's drag impulse J, back to the faces that gave it the wind (grid/coupling.py)."""
        if ti.static(self.reacts):
            self.coupling.splat(i, s.idx, s.frac, J)

    @ti.func
    def solid_at(self, p, s):
        """In a solid cell, a box grown by the collision distance or near a mover (blocked); with a
        cover, which meets the boxes and the terrain itself, only near a mover."""
        hit = False
        if ti.static(self.covers):
            hit = self.mover_hit(p)
        elif ti.static(self.collides):
            hit = self.blocked(p)
        return hit

    @ti.func
    def displace(self, i, p, s, sub, dt):
        """The flake at p, whose wind read was s, moved by its random walk in the unresolved eddies
        (grid/turbulence.py)."""
        q = p
        if ti.static(self.disperses):
            if self.eddies.walks(sub):
                q = p + self.eddies.dispersal(s.idx, s.frac, uniform3(self.snow.id[i], sub, 2, self.seed))
        return q

    # -- the cover's side (cover/erosion.py) ------------------------------------------------------
    @ti.func
    def near_wind(self, p):
        """The horizontal wind speed at p, read in the lowest fluid cell over the surface at least."""
        v = self.velocity_at(self.over_solid(p))
        return ti.sqrt(v[0] * v[0] + v[2] * v[2])

    # -- the reaction: the flakes' impulses onto the faces ----------------------------------------
    def couple(self, snow):
        self.snow = snow
        if self.reacts:
            self.coupling = Coupling(self, snow.count, self.spacing, self.cfg, snow.serial)
            self.sums = self.coupling.sums
        # the stable integrator's exchange between a flake and the air it reads, exact for the snow's
        # local mass (snow.Snow.exchange): the loading of each sort cell, made at every sort
        self.exchanges = self.reacts and self.cfg.stable and snow.sorts
        if self.exchanges:
            self.loading = runtime.field(float, snow.bins.n_cells)
            self.load_max = runtime.field(float, ())
            self.heavy = None
        return self.sums

    def sorted(self):
        """The flakes were sorted: each chunk's slab of faces for the reaction's sums (grid/slab_sums.py),
        and the snow's mass loading of each cell for the exact exchange."""
        if self.reacts:
            self.sums.home(self.snow.count)
        if self.exchanges:
            self._load()
            self.heavy = None

    def needs_sort(self) -> bool:
        """Heavy snow (a cell's loading over HEAVY_LOADING at the last sort): a sort every step, so
        that the exchange's loading follows the falling snow."""
        if not self.exchanges:
            return False
        if self.heavy is None:     # after a sort, or a checkpoint's loading
            self.heavy = bool(self.load_max[None] > HEAVY_LOADING)
        return self.heavy

    @ti.kernel
    def _load(self):
        """mu of each sort cell: its flakes' mass over its air's, count alpha_b spacing^3 / volume."""
        b = self.snow.bins
        vol = ti.static(self.spacing ** 3 / (b.cell[0] * b.cell[1] * b.cell[2]))
        self.load_max[None] = 0.0
        for c in range(b.n_cells):
            mu = ti.cast(b.cell_start[c + 1] - b.cell_start[c], float) * self.snow.alpha_b[None] * vol
            self.loading[c] = mu
            ti.atomic_max(self.load_max[None], mu)

    @ti.func
    def react(self, t, dt, sub, step):
        """The impulses, added to the faces before the next projection (grid/coupling.py)."""
        self.coupling.reaction(self.snow.alpha_b[None])

    def reaction_phases(self) -> list:
        if not self.reacts:
            return []
        return [Phase("reaction", "reaction", self.react,
                      "(2.13) the flakes' drag impulses onto the faces, applied in the next substep")]

    # -- the phases: ti.funcs of (t, dt, sub, step), in step order ---------------------------------
    @ti.func
    def solids(self, t, dt, sub, step):
        """Each mover's sphere at its path point for t + dt: its cells solid with its velocity."""
        ti.loop_config(serialize=True)
        for m in range(self.n_movers):
            p, v = self.paths.path_at(m, t + dt)
            for a in ti.static(range(3)):
                if ti.static(self.periodic[a]):
                    p[a] -= self.size[a] * ti.floor(p[a] / self.size[a])
            self.centre[m] = p
            self.centre_vel[m] = v
        ti.loop_config(serialize=self.serial_cells)
        for I in ti.grouped(ti.ndrange(*self.shape)):   # a range-for: serialize applies
            s = self.fixed[I]
            v = ti.Vector([0.0, 0.0, 0.0])
            if s == FLUID:
                c = (I + 0.5) * ti.Vector(self.h)
                for m in ti.static(range(self.n_movers)):
                    if self.min_image(c - self.centre[m]).norm_sqr() <= ti.static(self.mover_radius[m] ** 2):
                        s = MOVER
                        v = self.centre_vel[m]
            self.fluid.solid[I] = s
            self.fluid.solid_vel[I] = v

    @ti.func
    def forcing(self, t, dt, sub, step):
        """The wind on every fluid face: u_a += dt * face_accel (wind.Wind.face_accel)."""
        for a in ti.static(range(3)):
            ti.loop_config(serialize=self.serial_faces)
            for I in ti.grouped(ti.ndrange(*self.fluid.face_shapes[a])):
                if self.fluid.face_free(a, I):
                    u = self.fluid.u[a][I]
                    p = self.fluid.face_pos(a, I)
                    self.fluid.u[a][I] = u + dt * self.wind.face_accel(a, p, u, t, dt)

    def project(self, t, dt, sub, step):
        """Host phase: the pressure projection (iterates to the tolerance)."""
        self.fluid.project(dt)

    def phases(self) -> list:
        out = []
        if self.n_movers:
            out.append(Phase("grid solids", "air", self.solids,
                             "mover spheres at their path points at t + dt: solid cells with their velocity"))
        if self.has_wind:
            out.append(Phase("grid wind", "air", self.forcing,
                             "u_f += dt a_wind(x_f, u_f, t) on the fluid faces (global at fraction, local in region)"))
        eddies = " + dt div(nu_t grad u), nu_t = (C_s Delta)^2 |S| (no flux through walls)" if self.turbulent else ""
        out.append(Phase("advect", "air", self.fluid.advect, f"u <- u(x - u dt){eddies}, {self.fluid.advection}"))
        if self.fluid.viscosity > 0:
            out.append(Phase("diffuse", "air", self.fluid.diffuse, "u += nu dt lap u (explicit)"))
        if self.layer is not None:       # the rough walls, then the flow rate's hold, before the projection
            out += self.layer.phases(Phase)
        out.append(Phase("enforce", "air", self.fluid.enforce, "solid and wall faces take the solid's velocity"))
        out.append(Phase("project", "air", self.project, "lap p = div u / dt, u -= dt grad p (to tolerance)",
                         host=True))
        if self.eddies is not None:
            out.append(Phase("grid eddies", "air", self.eddies.update,
                             "nu_t = (C_s Delta)^2 |S| on fluid cells, for the air and the snow's random walk (K = nu_t / Sc_t)"))
        return out

    # -- the step's limits and the readouts (host) ---------------------------------------------------
    def substeps(self, dt, stable) -> int:
        """The grid's own limits, for either integrator (least_substeps)."""
        self.speed_now = self.max_speed()
        return self.least_substeps(dt, self.speed_now)

    @property
    def cfl_cell(self) -> float:
        return min(self.h)

    def least_substeps(self, dt, air_speed=None) -> int:
        """The least substeps for a step of dt: the explicit viscosity limit, and no air (nor mover)
        moving more than GRID_CFL cells in a substep. air_speed: max_speed(), if the caller has it."""
        n = 1
        limit = self.fluid.max_stable_dt()
        if math.isfinite(limit) and limit > 0:
            n = max(n, math.ceil(dt / limit))
        v = max(self.max_speed() if air_speed is None else air_speed, self.mover_speed)
        if math.isfinite(v):
            n = max(n, math.ceil(dt * v / (GRID_CFL * min(self.h))))
        return int(n)

    def max_speed(self) -> float:
        return float(self.fluid.max_speed())

    def cell_velocity(self) -> np.ndarray:
        return self.fluid.cell_velocity()

    def divergence(self):
        """(max, rms) |div u|, 1/s, after the last projection (see Fluid.projected_divergence)."""
        return self.fluid.projected_divergence()

    def iterations_mean(self) -> float:
        return float(self.fluid.iterations_mean())

    def solid_mask(self) -> np.ndarray:
        return self.fluid.solid.to_numpy() != FLUID

    def snapshot(self) -> dict:
        out = AirModel.snapshot(self)
        out.update({"grid_vel": self.cell_velocity(),                  # cell-centred, (nx, ny, nz, 3)
                    "grid_solid": self.solid_mask(),                    # (nx, ny, nz) bool
                    "grid_size": np.asarray(self.size, np.float64)})    # the grid spans [0, size]
        return out

    def stats(self, snap) -> dict:
        div_max, div_rms = self.divergence()
        return {"air_max_speed": float(np.max(np.linalg.norm(snap["grid_vel"], axis=-1).ravel())),   # the largest cell speed
                "grid_cells": [int(n) for n in self.shape],
                "divergence_max": float(div_max),          # 1/s, after the last projection
                "divergence_rms": float(div_rms),
                "pressure_iterations": float(self.iterations_mean())}   # mean per solve

    def wind_field(self):
        return {"grid_vel": self.cell_velocity(), "grid_solid": self.solid_mask()}

    def readout(self) -> str:
        """Its cells, the last projection's divergence and iterations."""
        nx, ny, nz = self.shape
        div_max, _ = self.divergence()
        return f"air: grid {nx} x {ny} x {nz}  max |div u| {div_max:.1e} /s  {self.iterations_mean():.1f} it/solve"

    def watched_faces(self):
        return tuple(self.fluid.u)

    def describe(self, index) -> str:
        """The face behind a flat index over the three face arrays: 'grid air face u[a] at (i, j, k)'."""
        sizes = [int(np.prod(f.shape)) for f in self.fluid.u]
        start = (0, sizes[0], sizes[0] + sizes[1])
        a = max(k for k in range(3) if start[k] <= index)
        ijk = np.unravel_index(index - start[a], self.fluid.u[a].shape)
        return f"grid air face u[{a}] at {tuple(int(x) for x in ijk)}"

    def fields(self) -> dict:
        out = {f"grid.{k}": f for k, f in self.fluid.fields().items()}
        out.update({"grid.solid": self.fluid.solid, "grid.solid_vel": self.fluid.solid_vel})
        if self.n_movers:
            out.update({"grid.mover_centre": self.centre, "grid.mover_vel": self.centre_vel})
        if self.reacts:
            out.update({f"grid.reaction_{k}": f for k, f in self.sums.fields().items()})
        if self.exchanges:
            out.update({"grid.loading": self.loading, "grid.loading_max": self.load_max})
        if self.eddies is not None:      # made every few substeps: the next ones read them
            out.update({f"grid.eddies_{k}": f for k, f in self.eddies.fields().items()})
        return out
