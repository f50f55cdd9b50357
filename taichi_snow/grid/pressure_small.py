"""The pressure solve of a small grid in ONE kernel launch (Pressure uses it on the CPU for grids
of at most pressure.SMALL_CELLS cells).

The same MGPCG as pressure.py (same levels, coarse coefficients, red-black sweeps, V-cycle and
CG), but every level lives in flat arrays, so that one generic code path serves all levels with
run-time loops: nothing is unrolled per level, and the whole solve is one serial task (setup,
residual, the CG `while` loop to the tolerance, the copies back). The host reads one number, the
iteration count. A parallel loop's start (~80 us) and a launch (~10 us) cost more than the work
on these grids, which is why nothing here runs in parallel.

Layout (built once, on the host): level l holds cells off[l] .. off[l+1]-1, its colour-0 cells
first and its colour-1 cells from mid[l] (each in row-major order), so a red-black half sweep is
a contiguous run. Each cell has its 6 neighbours (up then down, per axis; itself past a wall or
along a periodic axis of one cell), its parent on the next level and which of its parent's faces
it lies on. The coefficients follow the solids: they are rebuilt when a cell's solid flag changed
since the last solve (a moving solid), else kept.
"""
import numpy as np

import taichi as ti

from .. import runtime


def flat_layout(shapes, ratio, periodic):
    """Host arrays of the layout (see the module docstring)."""
    n_all = sum(int(np.prod(s)) for s in shapes)
    order = []      # per level: flat position of each row-major cell
    off, mid = [0], []
    for s in shapes:
        I = np.indices(s).reshape(3, -1)
        colour = (I[0] + I[1] + I[2]) & 1
        rank = np.empty(colour.size, np.int64)
        zero = np.flatnonzero(colour == 0)
        one = np.flatnonzero(colour == 1)
        rank[zero] = np.arange(zero.size)
        rank[one] = zero.size + np.arange(one.size)
        order.append(rank + off[-1])
        mid.append(off[-1] + zero.size)
        off.append(off[-1] + colour.size)
    nb = np.zeros((n_all, 6), np.int32)
    par = np.full(n_all, -1, np.int32)
    low = np.zeros(n_all, np.int32)       # bit b: the cell is its parent's low child along b
    cell = np.zeros((int(np.prod(shapes[0])), 3), np.int32)
    for l, s in enumerate(shapes):
        pos = order[l].reshape(s)
        I = np.indices(s)
        cols = []
        for b in range(3):
            for step in (1, -1):
                if periodic[b]:
                    cols.append(np.roll(pos, -step, axis=b))
                else:
                    k = np.clip(np.arange(s[b]) + step, 0, s[b] - 1)
                    cols.append(np.take(pos, k, axis=b))
        nb[pos.ravel()] = np.stack(cols, -1).reshape(-1, 6)
        if l + 1 < len(shapes):
            C = [I[a] // ratio[l][a] for a in range(3)]
            par[pos.ravel()] = order[l + 1][np.ravel_multi_index(C, shapes[l + 1]).ravel()]
            bits = sum(((I[a] % ratio[l][a]) == 0).astype(np.int32) << a for a in range(3))
            low[pos.ravel()] = bits.ravel()
        if l == 0:
            cell[pos.ravel()] = I.reshape(3, -1).T
    return dict(off=np.array(off, np.int32), mid=np.array(mid, np.int32), nb=nb, par=par, low=low, cell=cell)


@ti.data_oriented
class SmallSolve:
    def __init__(self, p, smooth: int, bottom_sweeps: int):
        """p: the Pressure (shapes, ratio, kind, phi, r[0], diag[0], maxr, the fluid)."""
        self.p, self.f = p, p.f
        self.levels, self.cells = p.levels, p.cells
        self.smooth_sweeps = smooth
        self.bottom = bottom_sweeps if p.levels > 1 else smooth
        lay = flat_layout(p.shapes, p.ratio, self.f.periodic)
        n = int(lay["off"][-1])
        # per level: whether red-black holds (no odd periodic axis), so a colour-1 half sweep
        # leaves a zero residual on colour 1
        colourable = [int(p._colourable(s)) for s in p.shapes]
        F, V = runtime.field, runtime.vector
        self.off, self.mid = F(ti.i32, self.levels + 1), F(ti.i32, self.levels)
        self.colourable = F(ti.i32, self.levels)
        self.ratio = V(3, float, self.levels)
        self.nb, self.par, self.low = V(6, ti.i32, n), F(ti.i32, n), F(ti.i32, n)
        self.cell = V(3, ti.i32, self.cells)
        self.fluid = F(ti.i32, self.cells)    # the solid flags the coefficients were built from
        self.cf, self.dg = V(6, float, n), F(float, n)
        self.r, self.z = F(float, n), F(float, n)
        self.phi, self.d, self.q = F(float, self.cells), F(float, self.cells), F(float, self.cells)
        for name in ("off", "mid", "nb", "par", "low", "cell"):
            runtime.fill(getattr(self, name), lay[name])
        runtime.fill(self.colourable, np.array(colourable, np.int32))
        runtime.fill(self.ratio, np.array(p.ratio, np.float64))
        runtime.fill(self.fluid, np.full(self.cells, -1, np.int32))   # first solve: build

    # ---- coefficients --------------------------------------------------------------------------
    @ti.func
    def build(self):
        """Coefficients and diagonals of every level, when a solid flag changed (else kept)."""
        changed = 0
        for i in range(self.cells):
            fl = 1 if self.f.cell_fluid(self.cell[i]) else 0
            if fl != self.fluid[i]:
                changed = 1
            self.fluid[i] = fl
        if changed:
            h = ti.static(self.f.h)
            for i in range(self.cells):   # level 0: a face is open between two distinct fluid cells
                c = ti.Vector([0.0] * 6)
                for k in ti.static(range(6)):
                    j = self.nb[i][k]
                    if j != i and self.fluid[i] == 1 and self.fluid[j] == 1:
                        c[k] = 1.0 / ti.static(h[k // 2] ** 2)
                self.cf[i] = c
            for l in range(1, self.levels):   # a coarse low face: its fine low faces / r_b
                for j in range(self.off[l], self.off[l + 1]):
                    self.cf[j] = ti.Vector([0.0] * 6)
                for i in range(self.off[l - 1], self.off[l]):
                    pa = self.par[i]
                    for b in ti.static(range(3)):
                        if self.low[i] & (1 << b):
                            self.cf[pa][2 * b + 1] += self.cf[i][2 * b + 1] / self.ratio[l - 1][b]
                for j in range(self.off[l], self.off[l + 1]):
                    for b in ti.static(range(3)):
                        if self.nb[j][2 * b + 1] == j:    # a wall, or a periodic axis of one cell
                            self.cf[j][2 * b + 1] = 0.0
                for j in range(self.off[l], self.off[l + 1]):   # up face = the up neighbour's low face
                    for b in ti.static(range(3)):
                        up = self.nb[j][2 * b]
                        self.cf[j][2 * b] = 0.0 if up == j else self.cf[up][2 * b + 1]
            for i in range(self.off[self.levels]):
                self.dg[i] = self.cf[i].sum()

    # ---- multigrid -------------------------------------------------------------------------------
    @ti.func
    def nbr(self, x: ti.template(), i):
        """sum over faces of c_f x_neighbour."""
        c, n = self.cf[i], self.nb[i]
        s = 0.0
        for k in ti.static(range(6)):
            s += c[k] * x[n[k]]
        return s

    @ti.func
    def apply_A(self, x: ti.template(), i):
        return self.dg[i] * x[i] - self.nbr(x, i)

    @ti.func
    def sweep(self, lo, hi):
        """Gauss-Seidel over cells lo .. hi-1 (one colour of one level)."""
        for i in range(lo, hi):
            if self.dg[i] > 0.0:
                self.z[i] = (self.r[i] + self.nbr(self.z, i)) / self.dg[i]

    @ti.func
    def smooth(self, l, sweeps, first):
        for _ in range(sweeps):
            if first == 0:
                self.sweep(self.off[l], self.mid[l])
                self.sweep(self.mid[l], self.off[l + 1])
            else:
                self.sweep(self.mid[l], self.off[l + 1])
                self.sweep(self.off[l], self.mid[l])

    @ti.func
    def precondition(self):
        """z = M r on the finest level: a V-cycle (down 0 then 1, up 1 then 0: symmetric)."""
        if ti.static(self.p.kind == "mg"):
            L = ti.static(self.levels - 1)
            for i in range(self.cells):
                self.z[i] = 0.0
            for l in range(L):
                self.smooth(l, self.smooth_sweeps, 0)
                for j in range(self.off[l + 1], self.off[l + 2]):
                    self.r[j] = 0.0
                    self.z[j] = 0.0
                # r[l+1] = R (r - A z): colour 1 was relaxed last, so its residual is 0 there
                hi = self.mid[l] if self.colourable[l] else self.off[l + 1]
                for i in range(self.off[l], hi):
                    pa = self.par[i]
                    self.r[pa] = self.r[pa] + (self.r[i] - self.apply_A(self.z, i))
            self.smooth(L, self.bottom, 0)
            self.smooth(L, self.bottom, 1)
            for k in range(L):
                l = L - 1 - k
                for i in range(self.off[l], self.off[l + 1]):
                    self.z[i] += self.z[self.par[i]]
                self.smooth(l, self.smooth_sweeps, 1)
        else:
            for i in range(self.cells):
                z = 0.0
                if self.dg[i] > 0.0:
                    z = self.r[i] / self.dg[i] if ti.static(self.p.kind == "jacobi") else self.r[i]
                self.z[i] = z

    # ---- the solve ---------------------------------------------------------------------------------
    @ti.kernel
    def solve(self, tol: float, cap: ti.i32) -> ti.i32:
        """phi (warm) to max |r| <= tol or cap iterations; r, diag[0], phi copied back; iterations."""
        p, f = self.p, self.f
        it = 0
        ti.loop_config(serialize=True)
        for _ in range(1):
            self.build()
            total, count = ti.f64(0.0), 0
            for i in range(self.cells):
                I = self.cell[i]
                self.phi[i] = p.phi[I]
                self.d[i] = 0.0
                v = 0.0
                if self.dg[i] > 0.0:
                    v = -f.cell_divergence(I)
                    total += ti.f64(v)
                    count += 1
                self.r[i] = v
            mean = ti.cast(total / ti.max(count, 1), float)
            maxr = 0.0
            for i in range(self.cells):
                if self.dg[i] > 0.0:
                    self.r[i] = self.r[i] - mean - self.apply_A(self.phi, i)
                    maxr = ti.max(maxr, ti.abs(self.r[i]))
            rz = 0.0
            while it < cap and maxr > tol:
                self.precondition()
                rz_new = ti.f64(0.0)
                for i in range(self.cells):
                    rz_new += ti.f64(self.r[i] * self.z[i])
                beta = 0.0
                if rz > 0.0:
                    beta = ti.cast(rz_new, float) / rz
                rz = ti.cast(rz_new, float)
                for i in range(self.cells):
                    self.d[i] = self.z[i] + beta * self.d[i]
                dq = ti.f64(0.0)
                for i in range(self.cells):
                    self.q[i] = self.apply_A(self.d, i)
                    dq += ti.f64(self.d[i] * self.q[i])
                alpha = 0.0
                if dq > 0.0:
                    alpha = ti.cast(rz / dq, float)
                maxr = 0.0
                for i in range(self.cells):
                    self.phi[i] += alpha * self.d[i]
                    self.r[i] -= alpha * self.q[i]
                    maxr = ti.max(maxr, ti.abs(self.r[i]))
                it += 1
            p.maxr[None] = maxr
            for i in range(self.cells):
                I = self.cell[i]
                p.phi[I] = self.phi[i]
                p.r[0][I] = self.r[i]
                p.diag[0][I] = self.dg[i]
        return it
