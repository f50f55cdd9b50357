"""The staggered (MAC) layout: where the faces are, how they wrap, and trilinear sampling.

u[a] holds the a-component of the velocity on the faces normal to axis a. Face I of u[a] sits at
(I + 0.5 - 0.5 e_a) * h: on the low face of cell I. Along a wall axis u[a] has n_a + 1 faces (0 and
n_a are the walls); along a periodic axis n_a faces (face n_a is face 0). Along the other axes the
faces are at cell centres, so sampling there needs a ghost value beyond a wall: the mirrored face
(free slip, zero normal gradient of the tangential velocity) or 2 u_wall - mirrored (no-slip,
the wall's tangential velocity reached exactly on the wall).
"""
import numpy as np

import taichi as ti

WALL_MODES = ("free", "no-slip")


def face_shape(shape, periodic, a: int) -> tuple:
    """The shape of u[a]: one more face along a on a wall axis."""
    return tuple(n + (1 if (b == a and not periodic[b]) else 0) for b, n in enumerate(shape))


@ti.func
def wrap_index(i, n: ti.template()):
    """i % n (in [0, n)) for a periodic axis; an index one period out costs no division."""
    j = i
    if j < 0:
        j += n
    elif j >= n:
        j -= n
    if j < 0 or j >= n:
        j = i % n
    return j


@ti.func
def trilinear(f: ti.template(), x0, x1, y0, y1, z0, z1, wx, wy, wz):
    """f blended over the 8 indices (x0|x1, y0|y1, z0|z1) with upper weights w, as nested lerps."""
    return ((1.0 - wx) * ((1.0 - wy) * ((1.0 - wz) * f[x0, y0, z0] + wz * f[x0, y0, z1])
                          + wy * ((1.0 - wz) * f[x0, y1, z0] + wz * f[x0, y1, z1]))
            + wx * ((1.0 - wy) * ((1.0 - wz) * f[x1, y0, z0] + wz * f[x1, y0, z1])
                    + wy * ((1.0 - wz) * f[x1, y1, z0] + wz * f[x1, y1, z1])))


@ti.data_oriented
class Mac:
    """Geometry of the staggered grid; the fields (u, wall_vel) belong to the subclass."""

    def __init__(self, shape, size, periodic, walls="free"):
        if walls not in WALL_MODES:
            raise ValueError(f"walls must be one of {WALL_MODES}, not {walls!r}")
        self.shape = tuple(int(n) for n in shape)
        if len(self.shape) != 3 or min(self.shape) < 1:
            raise ValueError(f"grid shape must be 3 whole numbers >= 1, not {shape!r}")
        self.size = tuple(float(s) for s in size)
        self.h = tuple(s / n for s, n in zip(self.size, self.shape))
        self.periodic = tuple(bool(p) for p in periodic)
        self.walls = walls
        self.no_slip_walls = walls == "no-slip"
        self.face_shapes = tuple(face_shape(self.shape, self.periodic, a) for a in range(3))
        self.cells = int(np.prod(self.shape))

    # ---- indices -------------------------------------------------------------------------------
    @ti.func
    def wrap_cell(self, I):
        """Cell index wrapped on periodic axes, clamped on wall axes."""
        J = I
        for b in ti.static(range(3)):
            if ti.static(self.periodic[b]):
                J[b] = wrap_index(I[b], self.shape[b])
            else:
                J[b] = ti.min(ti.max(I[b], 0), self.shape[b] - 1)
        return J

    @ti.func
    def wrap_face(self, a: ti.template(), I):
        """Face index of u[a] wrapped on periodic axes, clamped into range on wall axes."""
        J = I
        for b in ti.static(range(3)):
            n = ti.static(self.face_shapes[a][b])
            if ti.static(self.periodic[b]):
                J[b] = wrap_index(I[b], n)
            else:
                J[b] = ti.min(ti.max(I[b], 0), n - 1)
        return J

    @ti.func
    def face_pos(self, a: ti.template(), I):
        """Position of face I of u[a] in metres."""
        p = ti.Vector([0.0, 0.0, 0.0])
        for b in ti.static(range(3)):
            off = ti.static(0.0 if b == a else 0.5)
            p[b] = (I[b] + off) * self.h[b]
        return p

    @ti.func
    def is_wall_face(self, a: ti.template(), I) -> bool:
        out = False
        if ti.static(not self.periodic[a]):
            out = I[a] == 0 or I[a] == self.shape[a]
        return out

    # ---- sampling ------------------------------------------------------------------------------
    @ti.func
    def axis_stencil(self, a: ti.template(), b: ti.template(), pb):
        """Along axis b, for u[a] at coordinate pb: k, the lower face index before wrapping (-1 or
        n - 1 on a transverse wall axis means one of the two is the ghost beyond the wall), the
        two face indices blended (wrapped, or the ghost mirrored inside), and the upper weight.
        Beyond a wall the face is mirrored inside (the free-slip ghost), so the 2x2x2 weights sum
        to 1 over faces of the grid: the transposed weights of a splat conserve what is splatted."""
        n = ti.static(self.face_shapes[a][b])
        x = pb * ti.static(1.0 / self.h[b]) - ti.static(0.0 if b == a else 0.5)
        if ti.static(not self.periodic[b]):
            if ti.static(b == a):
                x = ti.min(ti.max(x, 0.0), float(n - 1))
            else:   # one ghost face beyond each wall, half a cell out
                x = ti.min(ti.max(x, -0.5), n - 0.5)
        fb = ti.floor(x)
        if ti.static(not self.periodic[b] and b == a):
            fb = ti.min(fb, float(n - 2))
        k = ti.cast(fb, ti.i32)
        w = x - fb
        i0, i1 = k, k + 1
        if ti.static(self.periodic[b]):
            i0 = ti.min(ti.max(wrap_index(k, n), 0), n - 1)   # a stray p (NaN) still reads in bounds
            i1 = i0 + 1
            if i1 >= n:
                i1 = 0
        elif ti.static(b != a):
            i0, i1 = ti.max(k, 0), ti.min(k + 1, n - 1)
        else:
            i0 = ti.min(ti.max(k, 0), n - 2)            # in bounds for a stray p too
            i1 = i0 + 1
        return k, i0, i1, w

    @ti.func
    def wall_ghost(self, a: ti.template(), b: ti.template(), k, up: ti.template(), val):
        """val reflected about the wall velocity where the face along b is a ghost (no-slip)."""
        out = val
        if ti.static(b != a and not self.periodic[b]):
            if ti.static(up):
                if k + 1 >= self.shape[b]:
                    out = 2.0 * self.wall_vel[2 * b + 1][a] - val
            elif k < 0:
                out = 2.0 * self.wall_vel[2 * b][a] - val
        return out

    @ti.func
    def sample_comp(self, a: ti.template(), f: ti.template(), p):
        """Trilinear value of face field f (component a) at p, with the walls' ghost faces."""
        kx, x0, x1, wx = self.axis_stencil(a, 0, p[0])
        ky, y0, y1, wy = self.axis_stencil(a, 1, p[1])
        kz, z0, z1, wz = self.axis_stencil(a, 2, p[2])
        v = 0.0
        if ti.static(not self.no_slip_walls):
            v = trilinear(f, x0, x1, y0, y1, z0, z1, wx, wy, wz)
        else:
            for d in ti.static(ti.grouped(ti.ndrange(2, 2, 2))):
                wt = (wx if ti.static(d[0]) else 1.0 - wx) * (wy if ti.static(d[1]) else 1.0 - wy) \
                    * (wz if ti.static(d[2]) else 1.0 - wz)
                val = f[x1 if ti.static(d[0]) else x0, y1 if ti.static(d[1]) else y0,
                        z1 if ti.static(d[2]) else z0]
                val = self.wall_ghost(a, 0, kx, d[0], val)
                val = self.wall_ghost(a, 1, ky, d[1], val)
                val = self.wall_ghost(a, 2, kz, d[2], val)
                v += wt * val
        return v

    @ti.func
    def ghost_value(self, a: ti.template(), f: ti.template(), I):
        """f[I] for a face index that may lie one face beyond a wall on a transverse axis."""
        J = self.wrap_face(a, I)
        v = f[J]
        if ti.static(self.no_slip_walls):
            for b in ti.static(range(3)):
                if ti.static(b != a and not self.periodic[b]):
                    if I[b] < 0:
                        v = 2.0 * self.wall_vel[2 * b][a] - v
                    elif I[b] >= self.shape[b]:
                        v = 2.0 * self.wall_vel[2 * b + 1][a] - v
        return v

    @ti.func
    def sample_from(self, g: ti.template(), p):
        """The velocity of the face fields g (a tuple of 3) at p."""
        out = ti.Vector([0.0, 0.0, 0.0])
        if ti.static(not self.no_slip_walls):
            idx, frac = self.stencils(p)
            out = self.gather(g, idx, frac)
        else:
            out = ti.Vector([self.sample_comp(0, g[0], p), self.sample_comp(1, g[1], p),
                             self.sample_comp(2, g[2], p)])
        return out

    @ti.func
    def stencils(self, p):
        """For each component a, the 2x2x2 faces of u[a] blended at p (axis_stencil, with the
        free-slip ghosts): idx[a, 2b + d] the face index along b, frac[a, b] the upper weight.
        Along b, u[b]'s faces sit on cell faces and the other two's at cell centres, so six
        axis stencils serve all three components."""
        idx = ti.Matrix.zero(ti.i32, 3, 6)
        frac = ti.Matrix.zero(float, 3, 3)
        for b in ti.static(range(3)):
            _, n0, n1, nw = self.axis_stencil(b, b, p[b])
            _, c0, c1, cw = self.axis_stencil((b + 1) % 3, b, p[b])
            for a in ti.static(range(3)):
                if ti.static(a == b):
                    idx[a, 2 * b], idx[a, 2 * b + 1], frac[a, b] = n0, n1, nw
                else:
                    idx[a, 2 * b], idx[a, 2 * b + 1], frac[a, b] = c0, c1, cw
        return idx, frac

    @ti.func
    def gather(self, g: ti.template(), idx, frac):
        """The velocity of face fields g over stencils (idx, frac): per component, trilinear
        (sample_comp's free-slip arithmetic, so the same bits)."""
        out = ti.Vector([0.0, 0.0, 0.0])
        for a in ti.static(range(3)):
            f = ti.static(g[a])
            x0, x1, y0, y1, z0, z1 = idx[a, 0], idx[a, 1], idx[a, 2], idx[a, 3], idx[a, 4], idx[a, 5]
            out[a] = trilinear(f, x0, x1, y0, y1, z0, z1, frac[a, 0], frac[a, 1], frac[a, 2])
        return out

    @ti.func
    def clamp_pos(self, p):
        """p moved into the domain on wall axes, wrapped into [0, size) on periodic ones."""
        q = p
        for b in ti.static(range(3)):
            if ti.static(self.periodic[b]):
                q[b] = p[b] - ti.floor(p[b] / self.size[b]) * self.size[b]
            else:
                q[b] = ti.min(ti.max(p[b], 0.0), self.size[b])
        return q
