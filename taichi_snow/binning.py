"""Dynamic grid binning: a stable counting sort of particles into a uniform grid.

Every step: count particles per cell, exclusive scan, scatter ids. There is no per-cell
capacity, so nothing overflows. Cells are at least `cell_min` wide; periodic axes wrap.
`for_each_neighbor` is the one neighbour loop of the project: every interaction (repulsion,
drag, collision, reaction) is a per-pair task handed to it.
"""
import math

import taichi as ti

from . import runtime


@ti.data_oriented
class Grid:
    def __init__(self, pos: ti.template(), count: int, size, cell_min: float, periodic):
        """Bin the first `count` entries of the vector field `pos` over the box [0, size]."""
        self.pos = pos
        self.count = count
        self.size = tuple(float(s) for s in size)
        self.periodic = tuple(bool(p) for p in periodic)
        dims = []
        for s, p in zip(self.size, self.periodic):
            n = max(1, int(math.floor(s / cell_min + 1e-9)))
            if p and n < 3:
                n = 1  # with 1 or 2 cells the +-1 offsets would alias; one cell + minimum image
            dims.append(n)
        self.dims = tuple(dims)
        self.cell = tuple(s / n for s, n in zip(self.size, self.dims))
        self.n_cells = dims[0] * dims[1] * dims[2]
        cap = max(1, count)
        self.cell_of = runtime.field(ti.i32, cap)
        self.ids = runtime.field(ti.i32, cap)
        self.cell_count = runtime.field(ti.i32, self.n_cells)
        self.cell_start = runtime.field(ti.i32, self.n_cells + 1)

    @ti.func
    def cell_coord(self, p):
        c = ti.Vector([0, 0, 0])
        for d in ti.static(range(3)):
            k = ti.cast(ti.floor(p[d] / self.cell[d]), ti.i32)
            if ti.static(self.periodic[d]):
                k = k % self.dims[d]  # Taichi's % follows Python: result is in [0, dims)
            else:
                k = ti.min(ti.max(k, 0), self.dims[d] - 1)
            c[d] = k
        return c

    @ti.func
    def linear(self, c):
        return (c[0] * self.dims[1] + c[1]) * self.dims[2] + c[2]

    @ti.func
    def min_image(self, d):
        for a in ti.static(range(3)):
            if ti.static(self.periodic[a]):
                d[a] -= self.size[a] * ti.round(d[a] / self.size[a])
        return d

    @ti.kernel
    def build(self):
        for c in self.cell_count:
            self.cell_count[c] = 0
        for i in range(self.count):
            c = self.linear(self.cell_coord(self.pos[i]))
            self.cell_of[i] = c
            ti.atomic_add(self.cell_count[c], 1)
        # Exclusive scan and scatter run serially: deterministic, stable (ids ascend within
        # a cell), and valid on the CPU where PrefixSumExecutor is unavailable.
        ti.loop_config(serialize=True)
        for c in range(self.n_cells):
            if c == 0:
                self.cell_start[0] = 0
            self.cell_start[c + 1] = self.cell_start[c] + self.cell_count[c]
            self.cell_count[c] = self.cell_start[c]  # reuse as the scatter cursor
        ti.loop_config(serialize=True)
        for i in range(self.count):
            c = self.cell_of[i]
            self.ids[self.cell_count[c]] = i
            self.cell_count[c] += 1

    @ti.func
    def _visit(self, i, p, r2max, first, last, task: ti.template(), acc: ti.template()):
        """Visit the particles of the cells first..last (contiguous in memory)."""
        for k in range(self.cell_start[first], self.cell_start[last + 1]):
            j = self.ids[k]
            d = self.min_image(self.pos[j] - p)
            r2 = d.dot(d)
            if r2 <= r2max:
                task(i, j, d, ti.sqrt(r2), acc)

    @ti.func
    def for_each_neighbor(self, i, p, radius, task: ti.template(), acc: ti.template()):
        """Call task(i, j, d, r, acc) for every binned j with |d| = r <= radius, d = pos[j] - p.

        d is the minimum-image displacement. The caller excludes j == i where it must.
        The 3x3 columns of cells are visited in a runtime loop (unrolling 27 cells made each
        kernel take ~5 s to compile); the 3 cells along z are contiguous, so one column is one
        range of ids (two where it wraps across a periodic face).
        """
        base = self.cell_coord(p)
        r2max = radius * radius
        nz = self.dims[2]
        for o in range(9):
            c = base + ti.Vector([o // 3 - 1, o % 3 - 1, 0])
            valid = True
            for a in ti.static(range(2)):
                if ti.static(self.periodic[a]):
                    if ti.static(self.dims[a] == 1):
                        valid = valid and c[a] == base[a]
                    c[a] = (c[a] + self.dims[a]) % self.dims[a]
                elif c[a] < 0 or c[a] >= self.dims[a]:
                    valid = False
            if valid:
                row = (c[0] * self.dims[1] + c[1]) * nz
                z0, z1 = base[2] - 1, base[2] + 1
                if ti.static(not self.periodic[2] or self.dims[2] == 1):
                    self._visit(i, p, r2max, row + ti.max(z0, 0), row + ti.min(z1, nz - 1), task, acc)
                else:
                    if z0 < 0:
                        self._visit(i, p, r2max, row + nz - 1, row + nz - 1, task, acc)
                        z0 = 0
                    if z1 >= nz:
                        self._visit(i, p, r2max, row, row, task, acc)
                        z1 = nz - 1
                    self._visit(i, p, r2max, row + z0, row + z1, task, acc)
