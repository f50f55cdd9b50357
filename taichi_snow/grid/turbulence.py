"""The eddies the grid does not resolve: Smagorinsky's eddy viscosity, in the momentum equation
(`air.turbulence: smagorinsky`) and in the snow's dispersion (a random-displacement model).

A flake reads the wind interpolated from cells of size h, so it follows the resolved flow exactly;
the eddies smaller than a cell, which in real air scatter it, are missing, and where the resolved
flow converges (a dense falling column draws the air in) the flakes collapse onto a line. The
subgrid eddies are modelled as Smagorinsky's (Lilly 1967; Pope 2000, Turbulent Flows, 13.4):

    nu_t = (C_s Delta)^2 |S|,   |S| = sqrt(2 S_ij S_ij),   Delta = (hx hy hz)^(1/3),

S the resolved strain rate, and they spread the snow like a passive tracer with diffusivity
K = nu_t / Sc_t (turbulent Schmidt number Sc_t). Each flake then takes the random-displacement step
of that diffusion (Legg & Raupach 1982; Wilson & Sawford 1996, Boundary-Layer Meteorol. 78:191):

    dx = grad K dt + sqrt(2 K dt) xi,   xi of zero mean and unit variance per axis,

the drift grad K keeping well-mixed snow well mixed where K varies. K is 0 outside the fluid (solid
cells and the fixed layers' still air). xi comes from rng.uniform3 (per flake, substep and seed),
so the run is the same on any thread count. In still or uniform air |S| = 0 and nothing changes.

The momentum takes the same nu_t: u_a += dt sum_b d_b(nu_t d_b u_a) (`stress`), explicit, from the
velocity before the substep's advection and added in the advection's last pass (one pass over the
faces less); nu_t between two faces the mean of the cells around their midpoint. It is damped at the walls by taking
no flux through them: at the ground, the roofs and the solids' faces the wall function gives the
stress (grid/boundary_layer.py), and at a rough wall in air (y+ = y u*/nu ~ 1e4 at the first cell,
so van Driest's damping, 1 - exp(-y+/26), is 1 there) the mixing length C_s Delta is not cut by the
wall distance either (kappa y > C_s Delta from half a cell up for C_s < 0.8). nu_t is capped at
the explicit step's stability limit, NU_SAFETY / (dt sum_b 2 / h_b^2).

`air.turbulence: mixing_length` takes nu_t = l^2 |S| with l = max(C_s Delta, l_m), l_m Blackadar's
(1962) mixing length kappa d / (1 + kappa d / lambda) at the distance d from the cell's centre to the
nearest wall (the ground, a building, the terrain; `wall_distance`), lambda = `air.mixing_limit`. In
a steady layer that the grid does not resolve (a few cells across it, nothing resolved carrying its
stress) nu_t must be kappa u* y for the log law to hold, which l_m gives (l_m^2 |dU/dy| = kappa u* y
near the wall) and C_s Delta, a fraction of a cell, does not: measured on an empty open fetch of 2 m
cells, Smagorinsky's first cell ran 43 % under the log law (docs/validation.md).
"""
import math

import numpy as np
import taichi as ti
from scipy.ndimage import distance_transform_edt

from .. import runtime
from ..physics import KAPPA
from .mac import wrap_index


def wall_distance(solid: np.ndarray, h, periodic) -> np.ndarray:
    """The distance (m) from each cell's centre to the nearest wall: a solid cell's face, or the
    ground under the lowest cells (the lid and the domain's sides are not walls); across a periodic
    seam as well. Cells of h (hx, hy, hz)."""
    s = np.pad(np.asarray(solid, bool), ((0, 0), (1, 0), (0, 0)), constant_values=True)   # the ground
    reps = tuple(3 if (periodic[a] and a != 1) else 1 for a in range(3))
    tiled = np.tile(s, reps)
    d = distance_transform_edt(~tiled, sampling=h)
    n = s.shape
    d = d[tuple(slice(n[a], 2 * n[a]) if reps[a] == 3 else slice(None) for a in range(3))][:, 1:, :]
    # centre to centre less half a cell: to the face between (exact across an axis; a corner's is close)
    return np.maximum(d - 0.5 * min(h), 0.5 * min(h))


def mixing_length(d, limit: float) -> np.ndarray:
    """Blackadar's mixing length kappa d / (1 + kappa d / limit), m."""
    kd = KAPPA * np.asarray(d, float)
    return kd / (1.0 + kd / float(limit))

SMAGORINSKY = 0.17       # C_s, Lilly's value for isotropic turbulence
SCHMIDT = 1.0            # Sc_t: the snow mixes like momentum
NU_SAFETY = 0.5          # the eddy viscosity's cap, as a share of the explicit step's stability limit
UNIT_VARIANCE = math.sqrt(3.0)   # 2 U - 1 for U uniform on [0, 1) has variance 1/3


@ti.data_oriented
class Eddies:
    def __init__(self, fluid, serial: bool, c_s: float = SMAGORINSKY, schmidt: float = SCHMIDT,
                 momentum: bool = False, length=None):
        """momentum: the eddy viscosity acts on the air (the `viscous` phase), not only on the snow;
        length: per cell, the wall's mixing length l_m (m), so nu_t = max(C_s Delta, l_m)^2 |S|, or None."""
        self.f = fluid
        self.shape = fluid.shape
        self.h = tuple(float(x) for x in fluid.h)
        delta = (self.h[0] * self.h[1] * self.h[2]) ** (1.0 / 3.0)
        self.coef = (c_s * delta) ** 2                    # nu_t = coef |S|
        self.inv_schmidt = 1.0 / schmidt                  # K = nu_t / Sc_t
        self.momentum = bool(momentum)
        self.serial = serial
        self.nu = runtime.field(float, self.shape)        # cell-centred eddy viscosity, m^2/s
        self.mixing = length is not None
        if self.mixing:                                   # l^2 per cell
            self.l2 = runtime.field(float, self.shape)
            runtime.fill(self.l2, np.maximum(self.coef, np.asarray(length, float) ** 2))
        if self.momentum:            # the advection adds the eddies' stress (grid/advect.py)
            fluid.adv.eddies, fluid.adv.eddying = self, True
            self.stiffness = sum(2.0 / h ** 2 for h in self.h)   # the explicit limit: dt nu_t stiffness <= 1
        # (dt, 2 dt), made once per substep before the flakes read them: fast_math may regroup a
        # product of loop invariants differently in the fused and the profiled step (see snow.py)
        self.dts = runtime.vector(2, float, ())

    @ti.func
    def centre(self, a: ti.template(), J):
        """u_a at the centre of cell J (clamped on wall axes, wrapped on periodic ones)."""
        f = self.f
        I = f.wrap_cell(J)
        K = I
        K[a] = I[a] + 1
        if ti.static(f.periodic[a]):
            K[a] = wrap_index(K[a], self.shape[a])
        return 0.5 * (f.u[a][I] + f.u[a][K])

    @ti.func
    def update(self, t, dt, sub, step):
        """nu_t = coef |S| on fluid cells (0 elsewhere), from the projected velocity; and dt."""
        f = self.f
        self.dts[None] = ti.Vector([dt, 2.0 * dt])
        ti.loop_config(serialize=self.serial)
        for I in ti.grouped(ti.ndrange(*self.shape)):
            k = 0.0
            if f.cell_fluid(I):
                G = ti.Matrix.zero(float, 3, 3)            # G[a, b] = d u_a / d x_b
                for a in ti.static(range(3)):
                    for b in ti.static(range(3)):
                        if ti.static(a == b):
                            J = I
                            J[a] = I[a] + 1
                            if ti.static(f.periodic[a]):
                                J[a] = wrap_index(J[a], self.shape[a])
                            G[a, b] = (f.u[a][J] - f.u[a][I]) * ti.static(1.0 / self.h[a])
                        else:
                            lo, hi = I, I
                            lo[b] = I[b] - 1
                            hi[b] = I[b] + 1
                            span = 2.0
                            if ti.static(not f.periodic[b]):   # one-sided at a wall
                                span = float(ti.min(hi[b], self.shape[b] - 1) - ti.max(lo[b], 0))
                            if span > 0:
                                G[a, b] = (self.centre(a, hi) - self.centre(a, lo)) / (span * self.h[b])
                S = 0.5 * (G + G.transpose())
                k = ti.sqrt(2.0 * (S * S).sum())
                if ti.static(self.mixing):
                    k *= self.l2[I]
                else:
                    k *= self.coef
            self.nu[I] = k

    @ti.func
    def dispersal(self, p, U, dt):
        """The random displacement over dt of a flake at p: grad K dt + sqrt(2 K dt) xi, with
        K = nu_t / Sc_t trilinear over the cell centres (constant within half a cell of a wall), grad K its
        gradient, and xi = sqrt(3) (2 U - 1)."""
        base = ti.Vector([0, 0, 0])
        w = ti.Vector([0.0, 0.0, 0.0])
        slope = ti.Vector([1.0, 1.0, 1.0])    # 0 where K is held constant (within half a cell of a wall)
        for b in ti.static(range(3)):
            x = p[b] * ti.static(1.0 / self.h[b]) - 0.5
            if ti.static(not self.f.periodic[b]):
                if x < 0.0 or x > float(self.shape[b] - 1):
                    slope[b] = 0.0
                x = ti.min(ti.max(x, 0.0), float(self.shape[b] - 1))
            fb = ti.floor(x)
            base[b] = ti.cast(fb, ti.i32)
            w[b] = x - fb
        k = 0.0
        grad = ti.Vector([0.0, 0.0, 0.0])
        for d in ti.static(ti.grouped(ti.ndrange(2, 2, 2))):
            v = self.nu[self.f.wrap_cell(base + d)] * self.inv_schmidt
            wt = 1.0
            for b in ti.static(range(3)):
                wt *= w[b] if ti.static(d[b]) else 1.0 - w[b]
            k += wt * v
            for c in ti.static(range(3)):       # d wt / d p_c
                g = ti.static(1.0 / self.h[c]) * (1.0 if ti.static(d[c]) else -1.0)
                for b in ti.static(range(3)):
                    if ti.static(b != c):
                        g *= w[b] if ti.static(d[b]) else 1.0 - w[b]
                grad[c] += g * v * slope[c]
        xi = (U * 2.0 - 1.0) * UNIT_VARIANCE
        dts = self.dts[None]
        return grad * dts[0] + ti.sqrt(dts[1] * ti.max(k, 0.0)) * xi

    # -- the eddy viscosity in the momentum ----------------------------------------------------
    @ti.func
    def cell_nu(self, J):
        """nu_t at cell J: 0 beyond a wall axis, wrapped on periodic ones."""
        out = 0.0
        inside = True
        for b in ti.static(range(3)):
            if ti.static(not self.f.periodic[b]):
                if J[b] < 0 or J[b] >= self.shape[b]:
                    inside = False
        if inside:
            out = self.nu[self.f.wrap_cell(J)]
        return out

    @ti.func
    def neighbour(self, a: ti.template(), I, b: ti.template(), step: ti.template()):
        """(u_a at face I + step e_b, nu_t between the two faces, whether flux passes): none through
        a wall or into a face that does not move (a solid's)."""
        f = self.f
        J = I
        J[b] = I[b] + step
        ok = True
        if ti.static(not f.periodic[b]):
            ok = J[b] >= 0 and J[b] < f.face_shapes[a][b]
        J = f.wrap_face(a, J)
        if ok:
            ok = f.face_free(a, J)
        nu = 0.0
        if ti.static(b == a):        # the cell between the two faces
            C = I
            if ti.static(step < 0):
                C[a] = I[a] - 1
            nu = self.cell_nu(C)
        else:                        # the edge between them: its 4 cells
            C = I
            if ti.static(step > 0):
                C[b] = I[b]
            else:
                C[b] = I[b] - 1
            D = C
            D[b] = C[b] + 1
            for k in ti.static(range(2)):
                E = C if ti.static(k == 0) else D
                F = E
                F[a] = E[a] - 1
                nu += 0.25 * (self.cell_nu(E) + self.cell_nu(F))
        return f.u[a][J], nu, ok

    @ti.func
    def stress(self, a: ti.template(), I, dt):
        """dt sum_b d_b(nu_t d_b u_a) at free face I of u_a, from u before this substep's advection
        (the advection adds it in its last pass: grid/advect.py)."""
        f = self.f
        v = f.u[a][I]
        cap = ti.static(NU_SAFETY / self.stiffness) / dt
        du = 0.0
        for b in ti.static(range(3)):
            for step in ti.static((-1, 1)):
                w, nu, ok = self.neighbour(a, I, b, step)
                if ok:
                    du += ti.min(nu, cap) * (w - v) * ti.static(1.0 / self.h[b] ** 2)
        return dt * du
