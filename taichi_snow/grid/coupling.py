"""The snow on the grid air: the wind at a flake, and the flakes' reaction on the faces.

A flake reads the wind by trilinear interpolation of each staggered component over the 2x2x2
faces of Mac.stencils (no neighbour search), and gives its drag impulse back to the same faces
with the same weights (the transposed interpolation), so air and snow exchange momentum exactly:

    du_face = -alpha_b (spacing^3 / (hx hy hz)) sum_i w_face(r_i) J_i,   J_i = u_i' - u_i - g dt

(a flake's mass is alpha_b times one air particle's, rho_air spacing^3, as in the particle model;
impulse landing on a wall or solid face goes to the solid, whose faces the next enforce resets).
The sums are grid/slab_sums.SlabSums over the faces: on the CPU per chunk of flakes, each chunk one
serial run writing its own row over its slab of faces (and a list of the faces outside it), the
rows and then the lists added in order (the same bytes on any thread count); on a GPU one row, by
atomics.
"""
import numpy as np
import taichi as ti

from .mac import face_shape
from .slab_sums import SlabSums


@ti.data_oriented
class Coupling:
    force_atomic = False      # tests: run the GPU's atomic reaction sums on the CPU

    def __init__(self, air, count: int, spacing: float, cfg, serial: bool):
        """air: the GridAir; count: the flakes; serial: the flake loop runs serially."""
        self.air = air
        self.fluid = air.fluid
        self.reacts = cfg.reacts
        shapes = [face_shape(self.fluid.shape, self.fluid.periodic, a) for a in range(3)]
        self.face_shapes = tuple(tuple(int(n) for n in s) for s in shapes)
        sizes = [int(np.prod(s)) for s in shapes]
        self.offsets = (0, sizes[0], sizes[0] + sizes[1])
        self.n_faces = sum(sizes)
        hx, hy, hz = self.fluid.h
        self.volume_ratio = float(spacing) ** 3 / (hx * hy * hz)     # a flake's air-particle volume, in cells
        self.atomic = Coupling.force_atomic or cfg.atomic
        self.sizes = tuple(sizes)
        self.sums = (SlabSums(air.snow.pos, count, self.n_faces, cfg.chunks, self.atomic, serial,
                              nx=max(s[0] for s in shapes), hx=self.fluid.h[0], periodic_x=self.fluid.periodic[0])
                     if self.reacts else None)

    @ti.func
    def face_index(self, a: ti.template(), x, y, z):
        n = ti.static(self.face_shapes[a])
        return ti.static(self.offsets[a]) + (x * n[1] + y) * n[2] + z

    @ti.func
    def stencils(self, p):
        """The faces and weights each component blends at p (Mac.stencils): once per flake."""
        return self.fluid.stencils(p)

    @ti.func
    def wind(self, idx, frac):
        """The air's velocity at the flake: each component trilinear over its stencil's 8 faces."""
        return self.fluid.gather(self.fluid.u, idx, frac)

    @ti.func
    def weight(self, frac, a: ti.template(), d: ti.template()):
        w = 1.0
        for b in ti.static(range(3)):
            w *= frac[a, b] if ti.static(d[b]) else 1.0 - frac[a, b]
        return w

    @ti.func
    def splat(self, i, idx, frac, J):
        """Flake i's drag impulse J (velocity change) onto the faces that gave it the wind, with
        the same weights."""
        for a in ti.static(range(3)):
            for d in ti.static(ti.grouped(ti.ndrange(2, 2, 2))):
                x = idx[a, d[0]]
                j = self.face_index(a, x, idx[a, 2 + d[1]], idx[a, 4 + d[2]])
                self.sums.add(i, x, j, self.weight(frac, a, d) * J[a])

    @ti.func
    def reaction(self, alpha_b):
        """du_face = -alpha_b (spacing^3 / (hx hy hz)) sum_i w_face J_i; the sums are cleared."""
        c = -alpha_b * self.volume_ratio
        self.sums.begin_take()
        for a in ti.static(range(3)):
            ti.loop_config(serialize=self.sums.serial_take)
            for I in ti.grouped(ti.ndrange(*self.face_shapes[a])):
                s = self.sums.take(I[0], self.face_index(a, I[0], I[1], I[2]))
                self.fluid.u[a][I] = self.fluid.u[a][I] + c * s   # (a plain store: += is atomic)
        if ti.static(self.sums.slabbed):     # then the faces outside the slabs, list by list in order
            ti.loop_config(serialize=True)
            for k in range(self.sums.chunks):
                for e in range(self.sums.count[k]):
                    j, v = self.sums.outlier(k, e)
                    self.add_face(j, c * v)
        self.sums.reset()

    @ti.func
    def add_face(self, j, dv):
        """dv onto the face of flat index j (face_index's inverse)."""
        for a in ti.static(range(3)):
            lo = ti.static(self.offsets[a])
            if lo <= j and j < lo + ti.static(self.sizes[a]):
                n = ti.static(self.face_shapes[a])
                r = j - lo
                I = ti.Vector([r // (n[1] * n[2]), (r // n[2]) % n[1], r % n[2]])
                self.fluid.u[a][I] = self.fluid.u[a][I] + dv
