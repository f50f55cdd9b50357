"""The pressure projection's Poisson solve: multigrid-preconditioned conjugate gradients.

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
coarse-grid rediscretisation), cells coarsened by ceil(n/2) per axis. A coarse cell is active
when any fine cell under it is. Periodic axes wrap at every level.

On the CPU, grids of at most SMALL_CELLS cells solve in ONE serial kernel launch
(pressure_small.SmallSolve: the same method on flat arrays, levels a run-time loop, so it compiles
in a few seconds at any size; the host reads the iteration count only). On the 2-core CPU it beats
the kernel-per-iteration path below at every size measured up to 128 x 32 x 128 (docs/results/solvers.md):
that path pays a parallel loop's start (~80 us, far more on loaded cores) about 30 times an
iteration. The kernel-per-iteration path serves the GPU and larger grids: its dot products are
summed in CHUNKS fixed runs (the same bytes on any thread count); the largest |residual| uses
atomic max, which is exact.
"""
import numpy as np

import taichi as ti

from .. import runtime
from .pressure_small import SmallSolve

CHUNKS = 16             # fixed runs of the dot products (config.CHUNKS's idea)
SMALL_CELLS = 1 << 20   # at most this many cells (CPU): the whole solve in one serial launch
COARSEST_CELLS = 64     # coarsen until a level has at most this many cells
SMOOTH = 2              # red-black sweeps before and after the coarse correction
BOTTOM_SWEEPS = 24      # red-black sweeps on the coarsest level
PRECONDITIONERS = ("mg", "jacobi", "none")


def level_shapes(shape) -> list:
    """Multigrid level shapes, finest first: ceil(n/2) per axis until COARSEST_CELLS cells."""
    out = [tuple(shape)]
    while np.prod(out[-1]) > COARSEST_CELLS and max(out[-1]) > 1:
        out.append(tuple((n + 1) // 2 for n in out[-1]))
    return out


@ti.data_oriented
class Pressure:
    def __init__(self, fluid, tolerance=1e-3, max_iterations=200, preconditioner="mg", one_launch=None):
        """one_launch: solve in one serial launch (pressure_small); None: on the CPU at most
        SMALL_CELLS cells."""
        if preconditioner not in PRECONDITIONERS:
            raise ValueError(f"preconditioner must be one of {PRECONDITIONERS}")
        self.f = fluid
        self.tolerance = float(tolerance)
        self.max_iterations = int(max_iterations)
        self.kind = preconditioner
        self.shapes = level_shapes(fluid.shape) if preconditioner == "mg" else [tuple(fluid.shape)]
        self.levels = len(self.shapes)
        self.ratio = [tuple(2 if n > 1 else 1 for n in s) for s in self.shapes]
        if one_launch is None:
            one_launch = runtime.on_cpu() and fluid.cells <= SMALL_CELLS
        self.small = bool(one_launch)
        self.cpu = runtime.on_cpu()
        self.cells = fluid.cells
        # serial loops: small levels, and levels whose red-black colouring wraps badly (an odd
        # periodic axis makes neighbours share a colour: parallel sweeps would race there)
        self.serial = [runtime.serial(int(np.prod(s)), 20.0) or not self._colourable(s)
                       for s in self.shapes]
        F, V = runtime.field, runtime.vector
        shape = self.shapes[0]
        self.phi = F(float, shape)     # the pressure (dt / rho), kept for the warm start
        self.maxr = F(float, ())
        if self.small:   # the one-launch solve keeps its own flat arrays; r[0], diag[0] are copies
            self.r, self.diag = [F(float, shape)], [F(float, shape)]
            self.one_launch = SmallSolve(self, SMOOTH, BOTTOM_SWEEPS)
            return
        self.one_launch = None
        self.coef = [V(3, float, s) for s in self.shapes]   # low-face coefficients
        self.diag = [F(float, s) for s in self.shapes]
        self.r = [F(float, s) for s in self.shapes]
        self.z = [F(float, s) for s in self.shapes]
        self.res = [F(float, s) for s in self.shapes[:-1]]   # r - A z before restriction
        self.d = F(float, shape)
        self.q = F(float, shape)
        self.partial = F(ti.f64, CHUNKS)
        self.rz = F(float, ())
        self.dot_out = F(ti.f64, ())
        self.alpha = F(float, ())
        self.beta = F(float, ())
        self.chunk_len = -(-self.cells // CHUNKS)

    def _colourable(self, s) -> bool:
        return all(not p or n == 1 or n % 2 == 0 for p, n in zip(self.f.periodic, s))

    # ---- operator --------------------------------------------------------------------------
    @ti.func
    def up(self, l: ti.template(), I, b: ti.template()):
        """Index of the cell above I along b (wrapped) and the coefficient of the face between."""
        s = ti.static(self.shapes[l])
        J = I
        J[b] = I[b] + 1
        c = 0.0
        if ti.static(self.f.periodic[b]):
            J[b] = J[b] % s[b]
            c = self.coef[l][J][b]
        elif J[b] < s[b]:
            c = self.coef[l][J][b]
        else:
            J[b] = I[b]
        return J, c

    @ti.func
    def down(self, l: ti.template(), I, b: ti.template()):
        s = ti.static(self.shapes[l])
        J = I
        J[b] = I[b] - 1
        if ti.static(self.f.periodic[b]):
            J[b] = (J[b] + s[b]) % s[b]
        else:
            J[b] = ti.max(J[b], 0)
        return J, self.coef[l][I][b]

    @ti.func
    def neighbours(self, l: ti.template(), x: ti.template(), I):
        """sum over faces of c_f x_neighbour."""
        s = 0.0
        for b in ti.static(range(3)):
            J, c = self.up(l, I, b)
            K, c2 = self.down(l, I, b)
            s += c * x[J] + c2 * x[K]
        return s

    @ti.func
    def apply_A(self, l: ti.template(), x: ti.template(), I):
        return self.diag[l][I] * x[I] - self.neighbours(l, x, I)

    # ---- setup: coefficients from the solids ------------------------------------------------
    @ti.func
    def setup(self):
        f = self.f
        n = ti.static(f.shape)
        ti.loop_config(serialize=ti.static(self.serial[0]))
        for I in ti.grouped(ti.ndrange(*n)):
            c = ti.Vector([0.0, 0.0, 0.0])
            for b in ti.static(range(3)):
                open_ = f.cell_fluid(I)
                if ti.static(f.periodic[b]):
                    if ti.static(n[b] == 1):
                        open_ = False
                elif I[b] == 0:
                    open_ = False
                J = I
                J[b] = (I[b] - 1 + n[b]) % n[b]
                if open_ and f.cell_fluid(J):
                    c[b] = 1.0 / ti.static(f.h[b] ** 2)
            self.coef[0][I] = c
        for l in ti.static(range(1, self.levels)):
            self.coarsen(l)
        for l in ti.static(range(self.levels)):
            self.make_diag(l)

    @ti.func
    def coarsen(self, l: ti.template()):
        fine, s, r = ti.static(self.shapes[l - 1], self.shapes[l], self.ratio[l - 1])
        ti.loop_config(serialize=ti.static(self.serial[l]))
        for C in ti.grouped(ti.ndrange(*s)):
            c = ti.Vector([0.0, 0.0, 0.0])
            for b in ti.static(range(3)):
                if ti.static(not (self.f.periodic[b] and s[b] == 1)):
                    acc = 0.0
                    for d in ti.static(ti.grouped(ti.ndrange(*[1 if a == b else r[a] for a in range(3)]))):
                        K = C * ti.Vector(r) + d
                        inside = True
                        for a in ti.static(range(3)):
                            if K[a] >= fine[a]:
                                inside = False
                        if inside:
                            acc += self.coef[l - 1][K][b]
                    c[b] = acc / ti.static(r[b])
            self.coef[l][C] = c

    @ti.func
    def make_diag(self, l: ti.template()):
        ti.loop_config(serialize=ti.static(self.serial[l]))
        for I in ti.grouped(ti.ndrange(*self.shapes[l])):
            s = 0.0
            for b in ti.static(range(3)):
                _, c = self.up(l, I, b)
                s += c + self.coef[l][I][b]
            self.diag[l][I] = s

    # ---- reductions --------------------------------------------------------------------------
    @ti.func
    def unflat(self, idx):
        n = ti.static(self.f.shape)
        return ti.Vector([idx // (n[1] * n[2]), (idx // n[2]) % n[1], idx % n[2]])

    @ti.func
    def dot(self, a: ti.template(), b: ti.template()):
        """self.dot_out = sum a * b over the finest grid, in a fixed order."""
        if ti.static(self.cpu):
            for v in range(CHUNKS * runtime.CPU_BLOCK):
                if v % runtime.CPU_BLOCK == 0:
                    c = v // runtime.CPU_BLOCK
                    s = ti.f64(0.0)
                    for idx in range(c * self.chunk_len, ti.min((c + 1) * self.chunk_len, self.cells)):
                        I = self.unflat(idx)
                        s += ti.f64(a[I] * b[I])
                    self.partial[c] = s
            for _ in range(1):
                s = ti.f64(0.0)
                for c in range(CHUNKS):
                    s += self.partial[c]
                self.dot_out[None] = s
        else:
            for _ in range(1):
                self.dot_out[None] = 0.0
            for I in ti.grouped(ti.ndrange(*self.shapes[0])):
                self.dot_out[None] += ti.f64(a[I] * b[I])

    @ti.func
    def max_residual(self):
        for _ in range(1):
            self.maxr[None] = 0.0
        ti.loop_config(serialize=ti.static(self.serial[0]))
        for I in ti.grouped(ti.ndrange(*self.shapes[0])):
            ti.atomic_max(self.maxr[None], ti.abs(self.r[0][I]))

    # ---- multigrid ---------------------------------------------------------------------------
    @ti.func
    def relax(self, l: ti.template(), I):
        dg = self.diag[l][I]
        if dg > 0.0:
            self.z[l][I] = (self.r[l][I] + self.neighbours(l, self.z[l], I)) / dg

    @ti.func
    def smooth(self, l: ti.template(), sweeps: ti.template(), first: ti.template()):
        """`sweeps` red-black Gauss-Seidel sweeps on level l, colour `first` first in each."""
        if ti.static(self.serial[l]):
            # one serial task with a run-time loop: compact code for small levels
            for _ in range(1):
                for s in range(sweeps):
                    for colour in ti.static((first, 1 - first)):
                        for I in ti.grouped(ti.ndrange(*self.shapes[l])):
                            if (I[0] + I[1] + I[2]) & 1 == colour:
                                self.relax(l, I)
        else:
            for s in ti.static(range(sweeps)):
                for colour in ti.static((first, 1 - first)):
                    for I in ti.grouped(ti.ndrange(*self.shapes[l])):
                        if (I[0] + I[1] + I[2]) & 1 == colour:
                            self.relax(l, I)

    @ti.func
    def restrict(self, l: ti.template()):
        """r[l+1] = R (r[l] - A z[l]), the children summed by a gather; z[l+1] = 0."""
        fine, r = ti.static(self.shapes[l], self.ratio[l])
        ti.loop_config(serialize=ti.static(self.serial[l]))
        for I in ti.grouped(ti.ndrange(*fine)):
            self.res[l][I] = self.r[l][I] - self.apply_A(l, self.z[l], I)
        ti.loop_config(serialize=ti.static(self.serial[l + 1]))
        for C in ti.grouped(ti.ndrange(*self.shapes[l + 1])):
            acc = 0.0
            for d in ti.static(ti.grouped(ti.ndrange(*r))):
                K = ti.min(C * ti.Vector(r) + d, ti.Vector(fine) - 1)
                if all(C * ti.Vector(r) + d < ti.Vector(fine)):
                    acc += self.res[l][K]
            self.r[l + 1][C] = acc
            self.z[l + 1][C] = 0.0

    @ti.func
    def prolong(self, l: ti.template()):
        r = ti.static(self.ratio[l])
        ti.loop_config(serialize=ti.static(self.serial[l]))
        for I in ti.grouped(ti.ndrange(*self.shapes[l])):
            self.z[l][I] += self.z[l + 1][I // ti.Vector(r)]

    @ti.func
    def precondition(self):
        """z[0] = M r[0]."""
        if ti.static(self.kind == "mg"):
            ti.loop_config(serialize=ti.static(self.serial[0]))
            for I in ti.grouped(ti.ndrange(*self.shapes[0])):
                self.z[0][I] = 0.0
            for l in ti.static(range(self.levels - 1)):
                self.smooth(l, SMOOTH, 0)
                self.restrict(l)
            L = ti.static(self.levels - 1)
            self.smooth(L, ti.static(BOTTOM_SWEEPS if L > 0 else SMOOTH), 0)
            self.smooth(L, ti.static(BOTTOM_SWEEPS if L > 0 else SMOOTH), 1)
            for l in ti.static(list(reversed(range(self.levels - 1)))):
                self.prolong(l)
                self.smooth(l, SMOOTH, 1)
        else:
            ti.loop_config(serialize=ti.static(self.serial[0]))
            for I in ti.grouped(ti.ndrange(*self.shapes[0])):
                dg = self.diag[0][I]
                z = 0.0
                if dg > 0.0:
                    z = self.r[0][I] / dg if ti.static(self.kind == "jacobi") else self.r[0][I]
                self.z[0][I] = z


    # ---- CG ----------------------------------------------------------------------------------
    @ti.func
    def begin(self):
        """Coefficients, r = -div - mean, r -= A phi (warm start), max |r|; rz = 0 (restart)."""
        self.setup()
        f = self.f
        ti.loop_config(serialize=ti.static(self.serial[0]))
        for I in ti.grouped(ti.ndrange(*self.shapes[0])):
            v = 0.0
            if self.diag[0][I] > 0.0:
                v = -f.cell_divergence(I)
            self.r[0][I] = v
            self.d[I] = 1.0 if self.diag[0][I] > 0.0 else 0.0    # the active mask, for the mean
        self.dot(self.r[0], self.d)
        for _ in range(1):
            self.alpha[None] = ti.cast(self.dot_out[None], float)
        self.dot(self.d, self.d)
        ti.loop_config(serialize=ti.static(self.serial[0]))
        for I in ti.grouped(ti.ndrange(*self.shapes[0])):
            if self.diag[0][I] > 0.0:
                mean = self.alpha[None] / ti.cast(ti.max(self.dot_out[None], 1.0), float)
                self.r[0][I] = self.r[0][I] - mean - self.apply_A(0, self.phi, I)
            self.d[I] = 0.0
        for _ in range(1):
            self.rz[None] = 0.0
        self.max_residual()

    @ti.func
    def iterate(self):
        """One preconditioned CG iteration; leaves max |r| in maxr."""
        self.precondition()
        self.dot(self.r[0], self.z[0])
        for _ in range(1):
            rz_new = ti.cast(self.dot_out[None], float)
            b = 0.0
            if self.rz[None] > 0.0:
                b = rz_new / self.rz[None]
            self.beta[None] = b
            self.rz[None] = rz_new
        ti.loop_config(serialize=ti.static(self.serial[0]))
        for I in ti.grouped(ti.ndrange(*self.shapes[0])):
            self.d[I] = self.z[0][I] + self.beta[None] * self.d[I]
        ti.loop_config(serialize=ti.static(self.serial[0]))
        for I in ti.grouped(ti.ndrange(*self.shapes[0])):
            self.q[I] = self.apply_A(0, self.d, I)
        self.dot(self.d, self.q)
        for _ in range(1):
            a = 0.0
            if self.dot_out[None] > 0.0:
                a = ti.cast(self.rz[None] / self.dot_out[None], float)
            self.alpha[None] = a
        ti.loop_config(serialize=ti.static(self.serial[0]))
        for I in ti.grouped(ti.ndrange(*self.shapes[0])):
            self.phi[I] += self.alpha[None] * self.d[I]
            self.r[0][I] -= self.alpha[None] * self.q[I]
        self.max_residual()

    @ti.kernel
    def _begin(self):
        self.begin()

    @ti.kernel
    def _iterate(self):
        self.iterate()

    def solve(self) -> int:
        """phi with max |A phi + div| <= tolerance (or max_iterations); returns iterations."""
        if self.small:
            return int(self.one_launch.solve(self.tolerance, self.max_iterations))
        self._begin()
        n = 0
        while n < self.max_iterations and self.maxr[None] > self.tolerance:
            self._iterate()
            n += 1
        return n
