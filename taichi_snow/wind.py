"""Wind forcing: global sources on a seeded fraction of the free air, local sources on a box
or sphere, each a constant `force` or a `velocity` target with `relax`, optionally gusting.

The structure of the sources (how many, which type, which mode, gusts or not) is compiled
in with ti.static; a scene with no wind compiles to nothing. Their vectors live in a field,
scaled by `strength`, so a UI can change them without a recompile.

`accel` drives one air particle; `face_accel` drives one face of the grid air (grid/grid_air.py),
where a global source acts on every fluid face at `fraction` of its strength (the same
domain-mean forcing as on `fraction` of the particles) and a local one on the faces in its region.

A `boundary_layer` source is the surface layer's log law,

    U(y) = (u* / kappa) ln((y + z0) / z0),   u* = kappa speed / ln((height + z0) / z0),

along its direction (`vec` holds speed * direction, so set_wind turns and scales it as any other).
On the particle air it is a `velocity` target of that profile on a `fraction` of the free air; the
grid holds its flow rate by a body force and gives its walls the log law's stress instead
(grid/boundary_layer.py), so `face_accel` leaves it out.
"""
import math

import numpy as np
import taichi as ti

from . import runtime

from .runtime import fill


@ti.func
def inside_box(p, lo, hi):
    return lo[0] <= p[0] <= hi[0] and lo[1] <= p[1] <= hi[1] and lo[2] <= p[2] <= hi[2]


@ti.data_oriented
class Wind:
    def __init__(self, sources, exact: bool = False):
        self.exact = exact          # the stable integrator relaxes toward a target exactly
        self.n = len(sources)
        if self.n > 32:
            raise ValueError("at most 32 wind sources are supported")
        self.type = tuple(s.type for s in sources)
        self.shape = tuple("box" if s.type == "local" and hasattr(s.region, "max") else
                           "sphere" if s.type == "local" else "" for s in sources)
        self.relax = tuple(float(s.relax) for s in sources)
        self.fraction = tuple(float(s.fraction) if s.type != "local" else 1.0 for s in sources)
        self.layered = tuple(s.type == "boundary_layer" for s in sources)
        # per source, the log law's (height, z0); None on the others
        self.law = tuple((float(s.height), float(s.roughness)) if s.type == "boundary_layer" else None
                         for s in sources)
        self.target = tuple(s.velocity is not None or s.type == "boundary_layer" for s in sources)
        self.has_gust = tuple(s.gust is not None for s in sources)
        self.gust = tuple((float(s.gust.period), float(s.gust.amplitude)) if s.gust else (1.0, 0.0) for s in sources)
        m = max(1, self.n)
        self.vec = runtime.vector(3, float, m)
        self.lo = runtime.vector(3, float, m)   # box min, or sphere centre
        self.hi = runtime.vector(3, float, m)   # box max, or (radius, 0, 0)
        self.strength = runtime.field(float, ())
        fill(self.strength, 1.0)
        vec, lo, hi = np.zeros((m, 3)), np.zeros((m, 3)), np.zeros((m, 3))
        for w, s in enumerate(sources):
            vec[w] = s.vector()
            if self.shape[w] == "box":
                lo[w], hi[w] = s.region.min, s.region.max
            elif self.shape[w] == "sphere":
                lo[w], hi[w] = s.region.center, (s.region.radius, 0.0, 0.0)
        fill(self.vec, vec)
        fill(self.lo, lo)
        fill(self.hi, hi)

    @ti.func
    def source(self, w: ti.template(), t):
        """Source w's vector (force, or target velocity) at time t: scaled by strength, gusting."""
        g = self.vec[w] * self.strength[None]
        if ti.static(self.has_gust[w]):
            period, amp = ti.static(self.gust[w])
            g *= 1.0 + amp * ti.sin(2.0 * math.pi * t / period)
        return g

    @ti.func
    def profile(self, w: ti.template(), y):
        """Source w's log law at height y: U(y) / speed (1 on the sources without one)."""
        out = 1.0
        if ti.static(self.layered[w]):
            height, z0 = ti.static(self.law[w])
            out = ti.log((ti.max(y, 0.0) + z0) / z0) * ti.static(1.0 / math.log((height + z0) / z0))
        return out

    @ti.func
    def inside(self, w: ti.template(), p):
        """Whether p lies in local source w's region (box or sphere)."""
        on = False
        if ti.static(self.shape[w] == "box"):
            on = inside_box(p, self.lo[w], self.hi[w])
        else:
            on = (p - self.lo[w]).norm_sqr() <= self.hi[w][0] ** 2
        return on

    @ti.func
    def accel(self, mask, p, u, t, dt):
        """External acceleration on one free air particle at p with velocity u, time t."""
        f = ti.Vector([0.0, 0.0, 0.0])
        for w in ti.static(range(self.n)):
            on = False
            if ti.static(self.type[w] != "local"):    # global and boundary_layer: the chosen fraction
                on = (mask >> ti.u32(w)) & ti.u32(1) != ti.u32(0)
            elif ti.static(self.shape[w] == "box"):
                on = inside_box(p, self.lo[w], self.hi[w])
            else:
                on = (p - self.lo[w]).norm_sqr() <= self.hi[w][0] ** 2
            if on:
                g = self.source(w, t) * self.profile(w, p[1])
                if ti.static(self.target[w]):
                    if ti.static(self.exact):   # u -> g exactly over dt: stable for any dt/relax
                        g = (g - u) * (-ti.math.exp(-dt / ti.static(self.relax[w])) + 1.0) / dt
                    else:
                        g = (g - u) / ti.static(self.relax[w])
                f += g
        return f

    @ti.func
    def face_accel(self, a: ti.template(), p, u, t, dt):
        """The a-component of the acceleration on a grid face at p whose a-velocity is u.

        A global source acts on every face with share s = fraction, a local one with s = 1 on
        the faces in its region: `force` adds s * force; `velocity` relaxes u toward the target
        at rate s / relax, exactly over dt with the stable integrator (u += (g - u)(1 - exp(-s dt
        / relax))), explicitly with paper."""
        f = 0.0
        for w in ti.static(range(self.n)):
            if ti.static(not self.layered[w]):     # the grid holds a boundary layer's flow rate itself
                on = True
                if ti.static(self.type[w] == "local"):
                    on = self.inside(w, p)
                if on:
                    g = self.source(w, t)[a]
                    s = ti.static(self.fraction[w])
                    if ti.static(self.target[w]):
                        rate = ti.static(s / self.relax[w])
                        if ti.static(self.exact):
                            g = (g - u) * (-ti.math.exp(-rate * dt) + 1.0) / dt
                        else:
                            g = (g - u) * rate
                    else:
                        g = g * s
                    f += g
        return f
