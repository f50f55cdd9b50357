"""The snow's dispersion by the eddies the grid does not resolve (a random-displacement model).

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
"""
import math

import taichi as ti

from .. import runtime
from .mac import wrap_index

SMAGORINSKY = 0.17       # C_s, Lilly's value for isotropic turbulence
SCHMIDT = 1.0            # Sc_t: the snow mixes like momentum
UNIT_VARIANCE = math.sqrt(3.0)   # 2 U - 1 for U uniform on [0, 1) has variance 1/3


@ti.data_oriented
class Dispersion:
    def __init__(self, fluid, serial: bool, c_s: float = SMAGORINSKY, schmidt: float = SCHMIDT):
        self.f = fluid
        self.shape = fluid.shape
        self.h = tuple(float(x) for x in fluid.h)
        delta = (self.h[0] * self.h[1] * self.h[2]) ** (1.0 / 3.0)
        self.coef = (c_s * delta) ** 2 / schmidt          # K = coef |S|
        self.serial = serial
        self.K = runtime.field(float, self.shape)         # cell-centred diffusivity, m^2/s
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
        """K = coef |S| on fluid cells (0 elsewhere), from the projected velocity; and dt."""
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
                k = self.coef * ti.sqrt(2.0 * (S * S).sum())
            self.K[I] = k

    @ti.func
    def dispersal(self, p, U, dt):
        """The random displacement over dt of a flake at p: grad K dt + sqrt(2 K dt) xi, with
        K trilinear over the cell centres (constant within half a cell of a wall), grad K its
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
            v = self.K[self.f.wrap_cell(base + d)]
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
