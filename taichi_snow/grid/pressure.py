"""The pressure projection's Poisson solve: multigrid-preconditioned conjugate gradients, written once,
with two launch strategies.

With phi = p dt / rho, a free face's velocity becomes u_a -= (phi_hi - phi_lo) / h_a, so a fluid
cell's divergence becomes div + (A phi), where

    (A phi)_I = sum over open faces f of I:  c_f (phi_I - phi_neighbour),   c_f = 1 / h_a^2

(a face is open when both its cells are fluid and it is not a wall; walls, solids and the faces
between them are Neumann: their velocity is imposed). The solve is A phi = -div. A is symmetric,
positive semi-definite, with the constants of each connected fluid region as its null space
(every boundary is Neumann); the right-hand side's mean is removed so that the system is
consistent, and phi's constant does not matter.

CG (Hestenes-Stiefel) is preconditioned by one multigrid V-cycle, after
taichi/examples/algorithm/mgpcg.py: red-black Gauss-Seidel smoothing (red then black going down,
black then red coming up, so the cycle is a symmetric operator), restriction by summing the 2x2x2
children (R = P^T), piecewise-constant prolongation P, coarse face coefficients the sum of the
fine ones across the coarse face over the coarsening ratio r_a (0.5 Galerkin in 3D: the
coarse-grid rediscretisation). A coarse cell is active when any fine cell under it is. Every level
lives in flat arrays (levels.py), so that one code path serves all levels. It stops when
max |A phi + div| <= tolerance, or after max_iterations.

Two launch strategies run these same ti.funcs:

- one launch (the default on the CPU for at most SMALL_CELLS cells): the whole solve is one serial
  task (coefficients, residual, the CG `while` loop, the copy back), the level loops at run time,
  so it compiles in seconds at any size; the host reads the iteration count only. On the 2-core
  CPU a parallel loop's start (~80 us) costs more than the work of a level on these grids.
- host-iterated (GPUs, larger CPU grids): kernels for the start, each CG iteration and the copy
  back, the host reading max |r| after each iteration; the levels unrolled, every flat loop a
  parallel loop, serial where a level is small or red-black does not hold on it (an odd periodic
  axis: neighbours share a colour, so parallel sweeps would race).

They differ only in the order of the sums (the dot products, the mean): one launch adds in flat
order; host-iterated in CHUNKS fixed runs on the CPU (the same bytes on any thread count) and with
atomics on a GPU. Gathers (restriction, coarse coefficients) add children in ascending order in
both, and max |r| is exact.
"""
import numpy as np

import taichi as ti

from .. import runtime
from ..limits import CHUNKS   # fixed runs of the host-iterated dot products, as the other per-chunk sums
from .levels import flat_layout, level_shapes

SMALL_CELLS = 1 << 20   # at most this many cells (CPU): the whole solve in one serial launch
SMOOTH = 2              # red-black sweeps before and after the coarse correction
BOTTOM_SWEEPS = 24      # red-black sweeps on the coarsest level
PRECONDITIONERS = ("mg", "jacobi", "none")


@ti.data_oriented
class Pressure:
    def __init__(self, fluid, tolerance=1e-3, max_iterations=200, preconditioner="mg", one_launch=None):
        """one_launch: the launch strategy (None: one launch on the CPU for at most SMALL_CELLS cells)."""
        if preconditioner not in PRECONDITIONERS:
            raise ValueError(f"preconditioner must be one of {PRECONDITIONERS}")
        self.f = fluid
        self.tolerance = float(tolerance)
        self.max_iterations = int(max_iterations)
        self.kind = preconditioner
        self.shapes = level_shapes(fluid.shape) if preconditioner == "mg" else [tuple(fluid.shape)]
        self.levels = len(self.shapes)
        self.cells = fluid.cells
        self.cpu = runtime.on_cpu()
        if one_launch is None:
            one_launch = self.cpu and self.cells <= SMALL_CELLS
        self.one = bool(one_launch)
        self.bottom = BOTTOM_SWEEPS if self.levels > 1 else SMOOTH
        lay = flat_layout(self.shapes, fluid.periodic)
        self.order = lay["order"]        # flat[order]: a row-major array over the grid
        n = int(lay["off"][-1])
        # host-iterated: the levels whose loops run serially (small, or red-black does not hold there)
        self.serial = [runtime.serial(int(np.prod(s)), 20.0) or not c for s, c in zip(self.shapes, lay["colourable"])]
        self.chunk_len = -(-self.cells // CHUNKS)
        F, V = runtime.field, runtime.vector
        self.phi = F(float, fluid.shape)   # the pressure (dt / rho): applied, checkpointed, the warm start
        self.maxr, self.mean, self.rz, self.alpha, self.beta = (F(float, ()) for _ in range(5))
        self.dot_out, self.total, self.changed = F(ti.f64, ()), F(ti.f64, ()), F(ti.i32, ())
        self.partial = F(ti.f64, CHUNKS)
        self.off, self.mid = F(ti.i32, self.levels + 1), F(ti.i32, self.levels)
        self.colourable, self.ratio = F(ti.i32, self.levels), V(3, float, self.levels)
        self.nb, self.par, self.low = V(6, ti.i32, n), F(ti.i32, n), F(ti.i32, n)
        self.kids, self.cell = V(8, ti.i32, lay["kids"].shape[0]), V(3, ti.i32, self.cells)
        self.fluid = F(ti.i32, self.cells)    # the solid flags the coefficients were built from
        self.cf, self.dg = V(6, float, n), F(float, n)     # face coefficients (nb's order), diagonal
        self.r, self.z = F(float, n), F(float, n)           # residual and correction, every level
        self.x, self.d, self.q = F(float, self.cells), F(float, self.cells), F(float, self.cells)
        for name in ("off", "mid", "colourable", "ratio", "nb", "par", "low", "kids", "cell"):
            runtime.fill(getattr(self, name), lay[name])
        runtime.fill(self.fluid, np.full(self.cells, -1, np.int32))   # the first solve builds

    def serial_at(self, l) -> bool:
        """Whether level l's loops run serially (at compile time; l is a run-time value in one launch)."""
        return True if self.one else self.serial[l]

    # ---- operator --------------------------------------------------------------------------------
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

    # ---- coefficients ------------------------------------------------------------------------------
    @ti.func
    def build(self):
        """Coefficients and diagonals of every level, rebuilt when a cell's solid flag changed since
        the last solve (a moving solid), else kept."""
        for _ in range(1):
            self.changed[None] = 0
        ti.loop_config(serialize=ti.static(self.serial_at(0)))
        for i in range(self.cells):
            fl = 1 if self.f.cell_fluid(self.cell[i]) else 0
            if fl != self.fluid[i]:
                self.changed[None] = 1
            self.fluid[i] = fl
        h = ti.static(self.f.h)
        ti.loop_config(serialize=ti.static(self.serial_at(0)))
        for i in range(self.cells):   # level 0: a face is open between two distinct fluid cells
            if self.changed[None]:
                c = ti.Vector([0.0] * 6)
                for k in ti.static(range(6)):
                    j = self.nb[i][k]
                    if j != i and self.fluid[i] == 1 and self.fluid[j] == 1:
                        c[k] = 1.0 / ti.static(h[k // 2] ** 2)
                self.cf[i] = c
        if ti.static(self.one):
            for l in range(1, self.levels):
                self.coarsen(l)
        else:
            for l in ti.static(range(1, self.levels)):
                self.coarsen(l)
        ti.loop_config(serialize=ti.static(self.serial_at(0)))
        for i in range(self.off[self.levels]):
            if self.changed[None]:
                self.dg[i] = self.cf[i].sum()

    @ti.func
    def coarsen(self, l: ti.template()):
        """Level l's faces from level l-1's: a coarse low face is its fine low faces' sum over r_b
        (none past a wall or along a periodic axis of one cell); the up face is the up neighbour's low."""
        ti.loop_config(serialize=ti.static(self.serial_at(l)))
        for j in range(self.off[l], self.off[l + 1]):
            if self.changed[None]:
                c = ti.Vector([0.0] * 6)
                for k in ti.static(range(8)):
                    i = self.kids[j - self.cells][k]
                    if i >= 0:
                        for b in ti.static(range(3)):
                            if self.low[i] & (1 << b):
                                c[2 * b + 1] += self.cf[i][2 * b + 1] / self.ratio[l - 1][b]
                for b in ti.static(range(3)):
                    if self.nb[j][2 * b + 1] == j:
                        c[2 * b + 1] = 0.0
                self.cf[j] = c
        ti.loop_config(serialize=ti.static(self.serial_at(l)))
        for j in range(self.off[l], self.off[l + 1]):
            if self.changed[None]:
                for b in ti.static(range(3)):
                    up = self.nb[j][2 * b]
                    self.cf[j][2 * b] = 0.0 if up == j else self.cf[up][2 * b + 1]

    # ---- multigrid ---------------------------------------------------------------------------------
    @ti.func
    def sweep(self, l: ti.template(), colour: ti.template()):
        """Gauss-Seidel over one colour of level l (a contiguous run)."""
        lo = self.mid[l] if ti.static(colour) else self.off[l]
        hi = self.off[l + 1] if ti.static(colour) else self.mid[l]
        ti.loop_config(serialize=ti.static(self.serial_at(l)))
        for i in range(lo, hi):
            if self.dg[i] > 0.0:
                self.z[i] = (self.r[i] + self.nbr(self.z, i)) / self.dg[i]

    @ti.func
    def smooth(self, l: ti.template(), sweeps: ti.template(), first: ti.template()):
        """`sweeps` red-black sweeps on level l, colour `first` first in each."""
        if ti.static(self.serial_at(l)):
            ti.loop_config(serialize=True)
            for _ in range(1):      # one serial task, the sweeps a run-time loop
                for _s in range(sweeps):
                    self.sweep(l, first)
                    self.sweep(l, 1 - first)
        else:
            for _s in ti.static(range(sweeps)):
                self.sweep(l, first)
                self.sweep(l, 1 - first)

    @ti.func
    def restrict(self, l: ti.template()):
        """r[l+1] = R (r - A z) of level l, each coarse cell its children's sum in ascending order;
        z[l+1] = 0. Colour 1 was relaxed last, so where red-black holds its residual is 0 and colour
        0 alone is summed. One launch scatters (a serial loop over the fine cells), host-iterated
        gathers (a parallel loop over the coarse cells): the same sums, but fast math contracts the
        multiply-adds of the two loops differently, so their last bits may differ."""
        if ti.static(self.one):
            for j in range(self.off[l + 1], self.off[l + 2]):
                self.r[j] = 0.0
                self.z[j] = 0.0
            hi = self.mid[l] if self.colourable[l] else self.off[l + 1]
            for i in range(self.off[l], hi):
                pa = self.par[i]
                self.r[pa] = self.r[pa] + (self.r[i] - self.apply_A(self.z, i))
        else:
            ti.loop_config(serialize=ti.static(self.serial_at(l + 1)))
            for j in range(self.off[l + 1], self.off[l + 2]):
                hi = self.mid[l] if self.colourable[l] else self.off[l + 1]
                acc = 0.0
                for k in ti.static(range(8)):
                    i = self.kids[j - self.cells][k]
                    if i >= 0 and i < hi:
                        acc += self.r[i] - self.apply_A(self.z, i)
                self.r[j] = acc
                self.z[j] = 0.0

    @ti.func
    def prolong(self, l: ti.template()):
        """z of level l += its parents' z (piecewise constant)."""
        ti.loop_config(serialize=ti.static(self.serial_at(l)))
        for i in range(self.off[l], self.off[l + 1]):
            self.z[i] += self.z[self.par[i]]

    @ti.func
    def down(self, l: ti.template()):
        self.smooth(l, SMOOTH, 0)
        self.restrict(l)

    @ti.func
    def up(self, l: ti.template()):
        self.prolong(l)
        self.smooth(l, SMOOTH, 1)

    @ti.func
    def precondition(self):
        """z = M r on the finest level: a V-cycle (red first going down, black first coming up, so
        symmetric), or Jacobi, or none."""
        if ti.static(self.kind == "mg"):
            L = ti.static(self.levels - 1)
            ti.loop_config(serialize=ti.static(self.serial_at(0)))
            for i in range(self.cells):
                self.z[i] = 0.0
            if ti.static(self.one):
                for l in range(L):
                    self.down(l)
            else:
                for l in ti.static(range(L)):
                    self.down(l)
            self.smooth(L, ti.static(self.bottom), 0)
            self.smooth(L, ti.static(self.bottom), 1)
            if ti.static(self.one):
                for k in range(L):
                    self.up(L - 1 - k)
            else:
                for k in ti.static(range(L)):
                    self.up(L - 1 - k)
        else:
            ti.loop_config(serialize=ti.static(self.serial_at(0)))
            for i in range(self.cells):
                z = 0.0
                if self.dg[i] > 0.0:
                    z = self.r[i] / self.dg[i] if ti.static(self.kind == "jacobi") else self.r[i]
                self.z[i] = z

    # ---- reductions --------------------------------------------------------------------------------
    @ti.func
    def dot(self, a: ti.template(), b: ti.template()):
        """dot_out = sum of a b over the finest level, in f64 and a fixed order."""
        if ti.static(self.one):
            s = ti.f64(0.0)
            for i in range(self.cells):
                s += ti.f64(a[i] * b[i])
            self.dot_out[None] = s
        elif ti.static(self.cpu):
            for v in range(CHUNKS * runtime.CPU_BLOCK):   # run c at iteration c * CPU_BLOCK
                if v % runtime.CPU_BLOCK == 0:
                    c = v // runtime.CPU_BLOCK
                    s = ti.f64(0.0)
                    for i in range(c * self.chunk_len, ti.min((c + 1) * self.chunk_len, self.cells)):
                        s += ti.f64(a[i] * b[i])
                    self.partial[c] = s
            for _ in range(1):
                s = ti.f64(0.0)
                for c in range(CHUNKS):
                    s += self.partial[c]
                self.dot_out[None] = s
        else:
            for _ in range(1):
                self.dot_out[None] = 0.0
            for i in range(self.cells):
                self.dot_out[None] += ti.f64(a[i] * b[i])

    @ti.func
    def matvec_dot(self):
        """q = A d and dot_out = d . q: in one launch a single loop, host-iterated the loop, then dot
        (the same q and sum order; the fused loop is one launch's form, whose bytes it keeps)."""
        if ti.static(self.one):
            s = ti.f64(0.0)
            for i in range(self.cells):
                self.q[i] = self.apply_A(self.d, i)
                s += ti.f64(self.d[i] * self.q[i])
            self.dot_out[None] = s
        else:
            ti.loop_config(serialize=ti.static(self.serial_at(0)))
            for i in range(self.cells):
                self.q[i] = self.apply_A(self.d, i)
            self.dot(self.d, self.q)

    @ti.func
    def note_max(self, v):
        """maxr = max(maxr, v) (exact in any order)."""
        if ti.static(self.one):
            self.maxr[None] = ti.max(self.maxr[None], v)
        else:
            ti.atomic_max(self.maxr[None], v)

    # ---- CG ----------------------------------------------------------------------------------------
    @ti.func
    def begin(self):
        """Coefficients; x = phi (the warm start); r = -div - mean - A x on fluid cells; max |r|;
        d = 0 and rz = 0 (CG restarts)."""
        self.build()
        ti.loop_config(serialize=ti.static(self.serial_at(0)))
        for i in range(self.cells):
            I = self.cell[i]
            self.x[i] = self.phi[I]
            self.d[i] = 0.0
            v, m = 0.0, 0.0
            if self.dg[i] > 0.0:
                v, m = -self.f.cell_divergence(I), 1.0
            self.r[i] = v
            self.q[i] = m        # the fluid cells, for the mean
        self.dot(self.r, self.q)
        for _ in range(1):
            self.total[None] = self.dot_out[None]
        self.dot(self.q, self.q)
        for _ in range(1):
            self.mean[None] = ti.cast(self.total[None] / ti.max(self.dot_out[None], 1.0), float)
            self.maxr[None] = 0.0
            self.rz[None] = 0.0
        ti.loop_config(serialize=ti.static(self.serial_at(0)))
        for i in range(self.cells):
            if self.dg[i] > 0.0:
                self.r[i] = self.r[i] - self.mean[None] - self.apply_A(self.x, i)
                self.note_max(ti.abs(self.r[i]))

    @ti.func
    def iterate(self):
        """One preconditioned CG iteration; leaves max |r| in maxr."""
        self.precondition()
        self.dot(self.r, self.z)
        for _ in range(1):
            rz_new = ti.cast(self.dot_out[None], float)
            beta = 0.0
            if self.rz[None] > 0.0:
                beta = rz_new / self.rz[None]
            self.beta[None] = beta
            self.rz[None] = rz_new
        ti.loop_config(serialize=ti.static(self.serial_at(0)))
        for i in range(self.cells):
            self.d[i] = self.z[i] + self.beta[None] * self.d[i]
        self.matvec_dot()
        for _ in range(1):
            alpha = 0.0
            if self.dot_out[None] > 0.0:
                alpha = ti.cast(self.rz[None] / self.dot_out[None], float)
            self.alpha[None] = alpha
            self.maxr[None] = 0.0
        ti.loop_config(serialize=ti.static(self.serial_at(0)))
        for i in range(self.cells):
            self.x[i] += self.alpha[None] * self.d[i]
            self.r[i] -= self.alpha[None] * self.q[i]
            self.note_max(ti.abs(self.r[i]))

    @ti.func
    def finish(self):
        ti.loop_config(serialize=ti.static(self.serial_at(0)))
        for i in range(self.cells):
            self.phi[self.cell[i]] = self.x[i]

    # ---- the two launch strategies -----------------------------------------------------------------
    @ti.kernel
    def _one_launch(self, tol: float, cap: ti.i32) -> ti.i32:
        it = 0
        ti.loop_config(serialize=True)
        for _ in range(1):
            self.begin()
            while it < cap and self.maxr[None] > tol:
                self.iterate()
                it += 1
            self.finish()
        return it

    @ti.kernel
    def _begin(self):
        self.begin()

    @ti.kernel
    def _iterate(self):
        self.iterate()

    @ti.kernel
    def _finish(self):
        self.finish()

    def solve(self) -> int:
        """phi with max |A phi + div| <= tolerance (or max_iterations); returns the iterations."""
        if self.one:
            return int(self._one_launch(self.tolerance, self.max_iterations))
        self._begin()
        n = 0
        while n < self.max_iterations and self.maxr[None] > self.tolerance:
            self._iterate()
            n += 1
        self._finish()
        return n

    def final_residual(self) -> tuple:
        """(r, fluid) of the last solve as row-major arrays over the grid: r = -div - A phi (the
        divergence the projection leaves), fluid = the cells the solve covers."""
        return self.r.to_numpy()[self.order], self.dg.to_numpy()[self.order] > 0.0
