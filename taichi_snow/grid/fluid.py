"""The incompressible fluid on the staggered grid: the face fields, the solids, the phases.

    fluid = Fluid(shape, size, periodic, viscosity=..., advection=..., tolerance=..., ...)
    kernel: fluid.advect(t, dt, sub, step); fluid.diffuse(...); fluid.enforce(...)   (ti.funcs)
    host:   fluid.project(dt)   (or fluid.step(dt): all four)

Boundary values (enforce): a wall face has normal velocity 0 (on open sides, `open_sides`, the x and z
wall faces are left to the boundary layer's inflow and outflow, grid/boundary_layer.py); a face between a fluid and a solid
cell has the solid's normal velocity (0 for buildings, the mover's for moving solids); a face
inside a solid is a ghost for sampling: the mean over its free transverse neighbours u_n of u_n
(free slip) or 2 u_solid - u_n (no-slip, so the interpolated tangential velocity reaches the
solid's on its surface). The projection then leaves every fluid cell divergence-free while the
solid faces keep their imposed velocity.
"""
import math

import numpy as np

import taichi as ti

from .. import limits, runtime
from .advect import Advection
from .mac import Mac, wrap_index
from .pressure import Pressure

SLIPS = ("free", "no-slip")
FLUID, SOLID, MOVING = 0, 1, 2
FACE_NS = 60.0     # ~ns per face of the advection, for runtime.serial


def grid_shape(scene) -> tuple:
    """(nx, ny, nz): max(1, round(size_a / cell)) with cell = air.cell or domain.spacing."""
    return limits.grid_shape(scene.domain.size, scene.air.cell or scene.domain.spacing)


@ti.data_oriented
class Fluid(Mac):
    def __init__(self, shape, size, periodic, *, viscosity=0.0, advection="semi-lagrangian",
                 tolerance=1e-3, max_iterations=200, slip="free", moving_solids=False, solids=True,
                 walls="free", preconditioner="mg", open_sides=False):
        super().__init__(shape, size, periodic, walls)
        # the x and z wall faces keep the values a phase gives them (inflow, outflow)
        self.open_sides = bool(open_sides) and not (self.periodic[0] or self.periodic[2])
        if slip not in SLIPS:
            raise ValueError(f"slip must be one of {SLIPS}, not {slip!r}")
        if viscosity < 0:
            raise ValueError("viscosity must be >= 0")
        self.viscosity = float(viscosity)
        self.advection = advection
        self.slip = slip
        self.no_slip = slip == "no-slip"
        self.moving_solids = bool(moving_solids)
        self.solids = bool(solids)
        self.u = tuple(runtime.field(float, s) for s in self.face_shapes)
        self.solid = runtime.field(ti.i32, self.shape)
        self.solid_vel = runtime.vector(3, float, self.shape)
        self.wall_vel = runtime.vector(3, float, 6)
        faces = max(int(np.prod(s)) for s in self.face_shapes)      # each loop runs over one component
        self.serial_faces = runtime.serial(faces, FACE_NS)
        self.serial_cells = runtime.serial(self.cells, 10.0)
        self.adv = Advection(self, advection, viscosity, self.serial_faces)
        self.pressure = Pressure(self, tolerance, max_iterations, preconditioner)
        self.speed = runtime.field(float, ())       # the largest cell speed squared (max_speed)
        self.solves = 0
        self.total_iterations = 0
        self.last_iterations = 0

    # ---- cells and faces ---------------------------------------------------------------------
    @ti.func
    def cell_fluid(self, I) -> bool:
        out = True
        if ti.static(self.solids):
            out = self.solid[I] == FLUID
        return out

    @ti.func
    def lo_cell(self, a: ti.template(), I):
        J = I
        J[a] = I[a] - 1
        if ti.static(self.periodic[a]):
            J[a] = wrap_index(J[a], self.shape[a])
        return J

    @ti.func
    def face_free(self, a: ti.template(), I) -> bool:
        """Not a wall face and neither adjacent cell solid: a face the fluid moves."""
        free = not self.is_wall_face(a, I)
        if ti.static(self.solids):
            if free:
                free = self.cell_fluid(I) and self.cell_fluid(self.lo_cell(a, I))
        return free

    @ti.func
    def solid_velocity(self, I):
        v = ti.Vector([0.0, 0.0, 0.0])
        if ti.static(self.moving_solids):
            if self.solid[I] == MOVING:
                v = self.solid_vel[I]
        return v

    @ti.func
    def sample(self, p):
        """The velocity at p: trilinear per staggered component (periodic wrap, walls clamped)."""
        return self.sample_from(self.u, self.clamp_pos(p))

    @ti.func
    def face_velocity(self, a: ti.template(), I):
        """The velocity at face I of u[a] (a free face): its own component, and for each other
        component b the mean of the 4 faces of u[b] around it."""
        v = ti.Vector([0.0, 0.0, 0.0])
        for b in ti.static(range(3)):
            if ti.static(b == a):
                v[b] = self.u[a][I]
            else:
                lo = self.lo_cell(a, I)
                hi_b = I
                hi_b[b] = I[b] + 1
                lo_b = lo
                lo_b[b] = lo[b] + 1
                if ti.static(self.periodic[b]):
                    hi_b[b] = wrap_index(hi_b[b], self.shape[b])
                    lo_b[b] = wrap_index(lo_b[b], self.shape[b])
                v[b] = 0.25 * (self.u[b][I] + self.u[b][hi_b] + self.u[b][lo] + self.u[b][lo_b])
        return v

    @ti.func
    def cell_divergence(self, I):
        d = 0.0
        for a in ti.static(range(3)):
            J = I
            J[a] = I[a] + 1
            if ti.static(self.periodic[a]):
                J[a] = wrap_index(J[a], self.shape[a])
            d += (self.u[a][J] - self.u[a][I]) * ti.static(1.0 / self.h[a])
        return d

    # ---- phases (ti.funcs of t, dt, sub, step) -----------------------------------------------
    @ti.func
    def advect(self, t, dt, sub, step):
        """u <- u advected over dt (semi-Lagrangian or MacCormack), then the boundary values.
        The ghosts it samples are those the last enforce left (project() ends with one)."""
        self.adv.advect(dt)
        self.enforce(t, dt, sub, step)

    @ti.func
    def diffuse(self, t, dt, sub, step):
        """u += nu dt lap u on free faces (compiled out when nu = 0), then the boundary values."""
        if ti.static(self.viscosity > 0.0):
            self.adv.diffuse(dt)
            self.enforce(t, dt, sub, step)

    @ti.func
    def enforce(self, t, dt, sub, step):
        """Wall faces 0; fluid-solid faces the solid's normal velocity; faces inside solids the
        ghost values (free slip or no-slip) that sampling and diffusion read."""
        for a in ti.static(range(3)):
            ti.loop_config(serialize=self.serial_faces)
            for I in ti.grouped(ti.ndrange(*self.face_shapes[a])):
                if self.is_wall_face(a, I):
                    if ti.static(not self.open_sides or a == 1):
                        self.u[a][I] = 0.0
                elif ti.static(self.solids):
                    lo = self.lo_cell(a, I)
                    s_lo, s_hi = not self.cell_fluid(lo), not self.cell_fluid(I)
                    if s_lo and s_hi:
                        self.u[a][I] = self.ghost(a, I, 0.5 * (self.solid_velocity(lo)[a]
                                                               + self.solid_velocity(I)[a]))
                    elif s_lo:
                        self.u[a][I] = self.solid_velocity(lo)[a]
                    elif s_hi:
                        self.u[a][I] = self.solid_velocity(I)[a]

    @ti.func
    def ghost(self, a: ti.template(), I, vs):
        total, count = 0.0, 0
        for b in ti.static(range(3)):
            if ti.static(b != a):
                for s in ti.static((-1, 1)):
                    J = I
                    J[b] = I[b] + s
                    ok = True
                    if ti.static(self.periodic[b]):
                        J[b] = wrap_index(J[b], self.shape[b])
                    else:
                        ok = 0 <= J[b] < self.shape[b]
                    if ok:
                        if self.face_free(a, J):
                            v = self.u[a][J]
                            if ti.static(self.no_slip):
                                v = 2.0 * vs - v
                            total += v
                            count += 1
        out = vs
        if count > 0:
            out = total / count
        return out

    # ---- host --------------------------------------------------------------------------------
    def project(self, dt=None) -> int:
        """Divergence-free u on fluid cells (warm-started pressure); returns the iterations."""
        n = self.pressure.solve()
        self._apply_pressure()
        self.solves += 1
        self.total_iterations += n
        self.last_iterations = n
        return n

    @ti.kernel
    def _apply_pressure(self):
        phi = ti.static(self.pressure.phi)
        for a in ti.static(range(3)):
            ti.loop_config(serialize=self.serial_faces)
            for I in ti.grouped(ti.ndrange(*self.face_shapes[a])):
                if self.face_free(a, I):
                    self.u[a][I] -= (phi[I] - phi[self.lo_cell(a, I)]) * ti.static(1.0 / self.h[a])
        self.enforce(0.0, 0.0, 0, 0)    # the ghosts of the projected velocity, for the next advect

    @ti.kernel
    def _pre(self, dt: float):
        self.advect(0.0, dt, 0, 0)
        self.diffuse(0.0, dt, 0, 0)

    @ti.kernel
    def _enforce(self):
        self.enforce(0.0, 0.0, 0, 0)

    def step(self, dt) -> int:
        """advect + diffuse + enforce + project; returns the pressure iterations."""
        self._pre(dt)
        return self.project(dt)

    def reset_iterations(self):
        self.solves = self.total_iterations = 0

    def iterations_mean(self) -> float:
        return self.total_iterations / self.solves if self.solves else 0.0

    def max_stable_dt(self) -> float:
        """The explicit viscosity limit min(h)^2 / (6 nu) (inf without viscosity)."""
        return math.inf if self.viscosity <= 0 else min(self.h) ** 2 / (6.0 * self.viscosity)

    # ---- readouts ----------------------------------------------------------------------------
    def faces_numpy(self):
        return [self.u[a].to_numpy().astype(np.float64) for a in range(3)]

    def cell_velocity(self) -> np.ndarray:
        """(nx, ny, nz, 3) float64: each component the mean of the cell's two faces."""
        out = np.empty(self.shape + (3,))
        for a, u in enumerate(self.faces_numpy()):
            lo = np.take(u, range(self.shape[a]), axis=a)
            hi = np.roll(u, -1, axis=a) if self.periodic[a] else np.take(u, range(1, self.shape[a] + 1), axis=a)
            out[..., a] = 0.5 * (lo + hi)
        return out

    def divergence_field(self) -> np.ndarray:
        div = np.zeros(self.shape)
        for a, u in enumerate(self.faces_numpy()):
            hi = np.roll(u, -1, axis=a) if self.periodic[a] else np.take(u, range(1, self.shape[a] + 1), axis=a)
            div += (hi[:self.shape[0], :self.shape[1], :self.shape[2]]
                    - np.take(u, range(self.shape[a]), axis=a)) / self.h[a]
        return div

    def fluid_mask(self) -> np.ndarray:
        return self.solid.to_numpy() == FLUID

    def divergence(self) -> tuple:
        """(max, rms) of |div u| over fluid cells, 1/s."""
        d = self.divergence_field()[self.fluid_mask()]
        if d.size == 0:
            return 0.0, 0.0
        return float(np.abs(d).max()), float(np.sqrt(np.mean(d * d)))

    def projected_divergence(self) -> tuple:
        """(max, rms) of |div u| over fluid cells, 1/s, right after the last projection: the
        solve's final residual (A phi + div), still in the solver's fields. The faces read now may
        hold more (the snow's reaction is added after the projection, for the next one)."""
        r, fluid = self.pressure.final_residual()
        r = r.astype(np.float64)[fluid]
        if r.size == 0 or self.solves == 0:
            return self.divergence()
        return float(np.abs(r).max()), float(np.sqrt(np.mean(r * r)))

    def max_speed(self) -> float:
        """The largest cell-centred speed."""
        self._max_speed()
        return math.sqrt(float(self.speed[None]))

    @ti.kernel
    def _max_speed(self):
        for _ in range(1):
            self.speed[None] = 0.0
        ti.loop_config(serialize=self.serial_cells)
        for I in ti.grouped(ti.ndrange(*self.shape)):
            v = ti.Vector([0.0, 0.0, 0.0])
            for a in ti.static(range(3)):
                J = I
                J[a] = I[a] + 1
                if ti.static(self.periodic[a]):
                    J[a] = wrap_index(J[a], self.shape[a])
                v[a] = 0.5 * (self.u[a][I] + self.u[a][J])
            v2 = v.norm_sqr()
            if v2 > self.speed[None]:           # atomics (compare-exchange on a CPU) only when it grows
                ti.atomic_max(self.speed[None], v2)

    def fields(self) -> dict:
        """Everything a checkpoint needs: the face velocities and the pressure (warm start)."""
        return {"u0": self.u[0], "u1": self.u[1], "u2": self.u[2], "pressure": self.pressure.phi}
