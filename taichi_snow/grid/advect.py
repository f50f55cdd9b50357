"""Advection of the face velocities, and the explicit viscosity.

Semi-Lagrangian (Stam 1999): each free face takes the velocity found at its departure point,
traced back over dt with the midpoint rule (RK2) through the trilinear velocity.
MacCormack (Selle, Fedkiw, Kim, Liu & Rossignac 2008, J. Sci. Comput. 35:350): a forward
semi-Lagrangian step u^ = A(u), a backward one u_ = A^R(u^) (traced forward in time through the
same velocity), then u^{n+1} = u^ + (u - u_) / 2, clamped to the range of the 8 faces the forward
step interpolated (the limiter that keeps it stable and free of new extrema).
Viscosity: u += nu dt lap u, explicit, stable for dt <= min(h)^2 / (6 nu) (3D).
"""
import taichi as ti

from ..scene.schema import ADVECTIONS



@ti.data_oriented
class Advection:
    def __init__(self, fluid, scheme, viscosity, serial):
        if scheme not in ADVECTIONS:
            raise ValueError(f"advection must be one of {ADVECTIONS}, not {scheme!r}")
        self.f = fluid
        self.scheme = scheme
        self.nu = float(viscosity)
        self.serial = bool(serial)
        self.mac = scheme == "maccormack"
        self.eddies = None       # grid/turbulence.Eddies, whose stress the last pass adds (set by it)
        self.eddying = False
        from .. import runtime
        shapes = fluid.face_shapes
        self.extent = tuple(max(s[b] for s in shapes) for b in range(3))   # each_face's loop
        self.tmp = tuple(runtime.field(float, s) for s in shapes)     # u^ (and the diffused u)
        if self.mac:       # MacCormack's corrected u, and the limiter's range
            self.back = tuple(runtime.field(float, s) for s in shapes)
            self.lo = tuple(runtime.field(float, s) for s in shapes)
            self.hi = tuple(runtime.field(float, s) for s in shapes)

    @ti.func
    def departure(self, a: ti.template(), I, dt):
        """Where the fluid at face I of u[a] was dt ago (dt < 0: where it will be): the midpoint
        rule (RK2), starting from the face's own velocity (its component, and the 4-face means
        of the other two)."""
        f = self.f
        p = f.face_pos(a, I)
        v1 = f.face_velocity(a, I)
        v2 = f.sample_from(f.u, f.clamp_pos(p - 0.5 * dt * v1))
        return f.clamp_pos(p - dt * v2)

    @ti.func
    def range_at(self, a: ti.template(), g: ti.template(), p):
        """(min, max) of the 8 faces of g (component a) that sample_comp blends at p."""
        f = self.f
        kx, x0, x1, _ = f.axis_stencil(a, 0, p[0])
        ky, y0, y1, _ = f.axis_stencil(a, 1, p[1])
        kz, z0, z1, _ = f.axis_stencil(a, 2, p[2])
        lo, hi = 1e30, -1e30
        for d in ti.static(ti.grouped(ti.ndrange(2, 2, 2))):
            v = g[x1 if ti.static(d[0]) else x0, y1 if ti.static(d[1]) else y0, z1 if ti.static(d[2]) else z0]
            if ti.static(f.no_slip_walls):
                v = f.wall_ghost(a, 0, kx, d[0], v)
                v = f.wall_ghost(a, 1, ky, d[1], v)
                v = f.wall_ghost(a, 2, kz, d[2], v)
            lo = ti.min(lo, v)
            hi = ti.max(hi, v)
        return lo, hi

    @ti.func
    def each_face(self, body: ti.template(), dt):
        """body(a, I, dt) for every face I of every component a, in one parallel loop over the
        cells (the three faces of a cell together: one launch, and the neighbours they read are
        near in memory), with the extra faces of the wall axes in the last layer."""
        f = self.f
        ti.loop_config(serialize=self.serial)
        for I in ti.grouped(ti.ndrange(*self.extent)):
            for a in ti.static(range(3)):
                inside = True
                for b in ti.static(range(3)):
                    if ti.static(f.face_shapes[a][b] < self.extent[b]):
                        inside = inside and I[b] < f.face_shapes[a][b]
                if inside:
                    body(a, I, dt)

    @ti.func
    def forward(self, a: ti.template(), I, dt):
        """u^ = u at the departure point (and MacCormack's limiter range there); semi-Lagrangian's
        last pass, which adds the eddies' stress."""
        f = self.f
        v = f.u[a][I]
        if f.face_free(a, I):
            p0 = self.departure(a, I, dt)
            v = f.sample_comp(a, f.u[a], p0)
            if ti.static(self.mac):
                self.lo[a][I], self.hi[a][I] = self.range_at(a, f.u[a], p0)
            elif ti.static(self.eddying):
                v += self.eddies.stress(a, I, dt)
        self.tmp[a][I] = v

    @ti.func
    def corrected(self, a: ti.template(), I, dt):
        """MacCormack: u_ = u^ traced forward in time, then u^ + (u - u_) / 2 clamped to the
        forward step's range, into `back` (u^ itself on the faces that do not move)."""
        f = self.f
        v = self.tmp[a][I]
        if f.face_free(a, I):
            back = f.sample_comp(a, self.tmp[a], self.departure(a, I, -dt))
            v = ti.min(ti.max(v + 0.5 * (f.u[a][I] - back), self.lo[a][I]), self.hi[a][I])
            if ti.static(self.eddying):      # the eddies' stress, as in forward
                v += self.eddies.stress(a, I, dt)
        self.back[a][I] = v

    @ti.func
    def copy(self, a: ti.template(), I, dt):
        """u = the pass's result: u^ (tmp), or MacCormack's corrected one (back)."""
        if ti.static(self.mac):
            self.f.u[a][I] = self.back[a][I]
        else:
            self.f.u[a][I] = self.tmp[a][I]

    @ti.func
    def copy_tmp(self, a: ti.template(), I, dt):
        self.f.u[a][I] = self.tmp[a][I]

    @ti.func
    def advect(self, dt):
        if ti.static(self.eddying and self.f.moving_solids):    # (static solids: made with nu_t)
            self.eddies.coefficients(True)
        self.each_face(self.forward, dt)
        if ti.static(self.mac):
            self.each_face(self.corrected, dt)
        self.each_face(self.copy, dt)

    @ti.func
    def viscous(self, a: ti.template(), I, dt):
        """u + nu dt lap u, the walls' ghosts included."""
        f = self.f
        v = f.u[a][I]
        if f.face_free(a, I):
            lap = 0.0
            for b in ti.static(range(3)):
                e = ti.Vector([1 if c == b else 0 for c in range(3)])
                lap += (f.ghost_value(a, f.u[a], I + e) + f.ghost_value(a, f.u[a], I - e)
                        - 2.0 * v) * ti.static(1.0 / f.h[b] ** 2)
            v += self.nu * dt * lap
        self.tmp[a][I] = v

    @ti.func
    def diffuse(self, dt):
        self.each_face(self.viscous, dt)
        self.each_face(self.copy_tmp, dt)
