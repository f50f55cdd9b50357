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
faces less); nu_t between two faces the mean of the cells around their midpoint, made with nu_t for
every pair of neighbouring faces (`coefficients`: per cell along each axis, and per edge). It is damped at the walls by taking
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
# nu_t is made every EDDIES_EVERY-th substep (the stress reads one at most that many substeps old),
# and the flakes take their random step every WALK_EVERY-th, over that many substeps' time (Euler-
# Maruyama on a coarser step, split from the rest of the flake's substep: the same variance over the
# two substeps, each step sqrt(WALK_EVERY) times as long; at the momentum's cap on nu_t its rms is 0.58
# of a cubic cell). Equal and in phase, so each walk reads a fresh nu_t. Each halves its share of
# what the eddies cost the step (docs/performance.md).
EDDIES_EVERY = 2
WALK_EVERY = 2
PAIRS = ((0, 1), (0, 2), (1, 2))                        # the edges' axis pairs (along z, y, x)
PAIR_OF = tuple(tuple(PAIRS.index((min(a, b), max(a, b))) if a != b else None for b in range(3))
                for a in range(3))                      # PAIR_OF[a][b]: the pair of axes a and b
# static offsets: +e_a, -e_a, and an edge's four cells from its upper one (K, K - e_a, K - e_b, K - e_a - e_b)
UP = ((1, 0, 0), (0, 1, 0), (0, 0, 1))
DOWN = ((-1, 0, 0), (0, -1, 0), (0, 0, -1))
CORNERS = tuple(((0, 0, 0), DOWN[a], DOWN[b], tuple(DOWN[a][c] + DOWN[b][c] for c in range(3)))
                for a, b in PAIRS)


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
            # the viscosities between neighbouring faces (coefficients): per cell and axis, and per
            # edge (one more layer on each wall axis of the pair: the edges on the walls)
            grow = [0 if p else 1 for p in fluid.periodic]
            self.edge_shapes = tuple(tuple(n + (grow[c] if c in pair else 0) for c, n in enumerate(self.shape))
                                     for pair in PAIRS)
            self.edge_extent = tuple(max(e[c] for e in self.edge_shapes) for c in range(3))
            self.along = tuple(runtime.field(float, self.shape) for _ in range(3))
            self.edge = tuple(runtime.field(float, e) for e in self.edge_shapes)
        # the walk's (dt / Sc_t, 2 dt / Sc_t), dt its time step (WALK_EVERY substeps), made once per substep
        # before the flakes read them: fast_math may regroup a product of loop invariants differently in
        # the fused and the profiled step (see snow.py)
        self.dts = runtime.vector(2, float, ())

    def fields(self) -> dict:
        """What a later substep reads of what the last update made (the checkpoint's)."""
        out = {"nu": self.nu}
        if self.momentum:
            out.update({f"along{a}": f for a, f in enumerate(self.along)})
            out.update({f"edge{k}": f for k, f in enumerate(self.edge)})
        return out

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
        """nu_t = l^2 |S| on fluid cells (0 elsewhere), from the projected velocity, every
        EDDIES_EVERY-th substep; and the walk's time step, WALK_EVERY substeps, over Sc_t."""
        self.dts[None] = ti.Vector([dt, 2.0 * dt]) * ti.static(WALK_EVERY * self.inv_schmidt)
        ti.loop_config(serialize=self.serial)
        fresh = sub % EDDIES_EVERY == 0
        for I in ti.grouped(ti.ndrange(*self.shape)):       # (the test inside: a loop under an if is serial)
            if fresh:
                self.nu[I] = self.strain(I)
        if ti.static(self.momentum and not self.f.moving_solids):
            self.coefficients(fresh)

    @ti.func
    def walks(self, sub) -> bool:
        """Whether the flakes take their random step in substep `sub` (every WALK_EVERY-th)."""
        return sub % WALK_EVERY == 0

    @ti.func
    def strain(self, I):
        """l^2 |S| at cell I (0 in a solid), |S| = sqrt(2 S_ij S_ij), S from central differences of
        the cell-centred velocity (one-sided at a wall)."""
        f = self.f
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
        return k

    @ti.func
    def dispersal(self, idx, frac, U):
        """The random displacement over the walk's time step (dts) of a flake whose wind stencil is
        (idx, frac) (Mac.stencils): grad K dt + sqrt(2 K dt) xi, with K = nu_t / Sc_t trilinear over the cell
        centres (Sc_t folded into dts), grad K its gradient, and xi = sqrt(3) (2 U - 1). Along each
        axis b the cell centres' stencil is that of the velocity components across b, which the wind
        read has found: within half a cell of a wall both its cells are the wall's own (the ghost
        mirrored inside), so K is constant there and its gradient 0."""
        nu = ti.static(self.nu)
        # along b, u[(b + 1) % 3]'s stencil: its faces sit at the cells' centres along b
        x0, x1, wx = idx[1, 0], idx[1, 1], frac[1, 0]
        y0, y1, wy = idx[2, 2], idx[2, 3], frac[2, 1]
        z0, z1, wz = idx[0, 4], idx[0, 5], frac[0, 2]
        a00, a01, a10, a11 = nu[x0, y0, z0], nu[x0, y1, z0], nu[x1, y0, z0], nu[x1, y1, z0]
        b00, b01, b10, b11 = nu[x0, y0, z1], nu[x0, y1, z1], nu[x1, y0, z1], nu[x1, y1, z1]
        c00, c01 = a00 + wz * (b00 - a00), a01 + wz * (b01 - a01)       # along z, at (x0|x1, y0|y1)
        c10, c11 = a10 + wz * (b10 - a10), a11 + wz * (b11 - a11)
        d0, d1 = c00 + wy * (c01 - c00), c10 + wy * (c11 - c10)         # then along y
        k = d0 + wx * (d1 - d0)
        e0 = (b00 - a00) + wy * ((b01 - a01) - (b00 - a00))             # d/dz, bilinear in x and y
        e1 = (b10 - a10) + wy * ((b11 - a11) - (b10 - a10))
        grad = ti.Vector([(d1 - d0) * ti.static(1.0 / self.h[0]),
                          ((c01 - c00) + wx * ((c11 - c10) - (c01 - c00))) * ti.static(1.0 / self.h[1]),
                          (e0 + wx * (e1 - e0)) * ti.static(1.0 / self.h[2])])
        xi = (U * 2.0 - 1.0) * UNIT_VARIANCE
        dts = self.dts[None]
        return grad * dts[0] + ti.sqrt(dts[1] * ti.max(k, 0.0)) * xi

    # -- the eddy viscosity in the momentum ----------------------------------------------------
    @ti.func
    def wet(self, I, d: ti.template(), axes: ti.template()):
        """(nu_t at cell I + d, whether it is a fluid cell), d a static offset; the axes of `axes`
        (those of d and any that I itself may leave) tested: (0, False) beyond a wall axis, wrapped
        on periodic ones."""
        J = I
        wet = True
        for b in ti.static(axes):
            J[b] = I[b] + d[b]
            if ti.static(self.f.periodic[b]):
                J[b] = wrap_index(J[b], self.shape[b])
            else:
                wet = wet and J[b] >= 0 and J[b] < self.shape[b]
                J[b] = ti.min(ti.max(J[b], 0), self.shape[b] - 1)
        nu = 0.0
        if wet:
            wet = self.f.cell_fluid(J)
            nu = self.nu[J]
        return nu, wet

    @ti.func
    def coefficients(self, fresh):
        """The stress's viscosities between neighbouring faces, 0 where flux does not pass (into a
        wall's face or a solid's): `along[a][I]`, between the faces of u_a on either side of cell I
        (nu_t there, if the cells on both sides of it are fluid too); `edge[ab][K]`, between the
        faces of u_a (and of u_b) that meet at the edge along the third axis at the lower a and b
        corner of cell K (the mean of its 4 cells, if all are fluid). Where `fresh`: with nu_t
        (every EDDIES_EVERY-th substep) where the solids stand still, and every substep, before the
        advection, where movers' cells come and go."""
        ti.loop_config(serialize=self.serial)
        for I in ti.grouped(ti.ndrange(*self.edge_extent)):
            if fresh:
                inside = True
                for b in ti.static(range(3)):
                    if ti.static(self.edge_extent[b] > self.shape[b]):
                        inside = inside and I[b] < self.shape[b]
                if inside:
                    nu, ok = self.wet(I, ti.static((0, 0, 0)), ti.static(()))
                    for a in ti.static(range(3)):
                        _, lo = self.wet(I, ti.static(DOWN[a]), ti.static((a,)))
                        _, hi = self.wet(I, ti.static(UP[a]), ti.static((a,)))
                        self.along[a][I] = nu if ok and lo and hi else 0.0
                for k in ti.static(range(3)):
                    a, b = ti.static(PAIRS[k])
                    fits = True
                    for c in ti.static(range(3)):
                        if ti.static(self.edge_shapes[k][c] < self.edge_extent[c]):
                            fits = fits and I[c] < self.edge_shapes[k][c]
                    if fits:
                        c0, c1, c2, c3 = ti.static(CORNERS[k])
                        n0, w0 = self.wet(I, c0, ti.static(PAIRS[k]))
                        n1, w1 = self.wet(I, c1, ti.static(PAIRS[k]))
                        n2, w2 = self.wet(I, c2, ti.static(PAIRS[k]))
                        n3, w3 = self.wet(I, c3, ti.static(PAIRS[k]))
                        self.edge[k][I] = 0.25 * ((n0 + n1) + (n2 + n3)) if w0 and w1 and w2 and w3 else 0.0

    @ti.func
    def stress(self, a: ti.template(), I, dt):
        """dt sum_b d_b(nu_t d_b u_a) at free face I of u_a, from u before this substep's advection
        (the advection adds it in its last pass: grid/advect.py), with the viscosities between the
        faces that `coefficients` made, capped at the explicit limit."""
        f = self.f
        v = f.u[a][I]
        cap = ti.static(NU_SAFETY / self.stiffness) / dt
        du = 0.0
        for b in ti.static(range(3)):
            for step in ti.static((-1, 1)):
                J = I
                J[b] = I[b] + step
                w = f.u[a][f.wrap_face(a, J)]          # clamped in range where no flux passes
                nu = 0.0
                if ti.static(b == a):                  # the cell between the two faces
                    C = I
                    if ti.static(step < 0):
                        C[a] = I[a] - 1
                    nu = self.along[a][f.wrap_cell(C)]
                else:                                  # the edge between them
                    K = I
                    if ti.static(step > 0):
                        K[b] = I[b] + 1
                    nu = self.edge[PAIR_OF[a][b]][self.edge_index(K)]
                du += ti.min(nu, cap) * (w - v) * ti.static(1.0 / self.h[b] ** 2)
        return dt * du

    @ti.func
    def edge_index(self, K):
        """An edge's index K wrapped on the periodic axes."""
        out = K
        for c in ti.static(range(3)):
            if ti.static(self.f.periodic[c]):
                out[c] = wrap_index(K[c], self.shape[c])
        return out
