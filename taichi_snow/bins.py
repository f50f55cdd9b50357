"""Dynamic grid binning: a stable counting sort of particles into a uniform grid.

Every step: count particles per cell, exclusive scan, scatter ids. There is no per-cell
capacity, so nothing overflows. Cells are at least `cell_min` wide; periodic axes wrap.
`for_each_neighbor` is the one neighbour loop of the project: every interaction (repulsion,
drag, collision, reaction) is a per-pair task handed to it.
"""
import math

import taichi as ti

from . import runtime

SCAN_BLOCK = 1024   # cells per block of the parallel scan


@ti.func
def wrap(x, length):
    """x moved into [0, length) along a periodic axis. The bare floor formula can round to
    exactly `length`, which the grid would bin at 0 while the coordinate says `length`."""
    if x < 0.0 or x >= length:    # inside already (nearly always): no division
        x -= length * ti.floor(x / length)
        if x >= length:
            x -= length
    return x


@ti.func
def min_image(d, size: ti.template(), periodic: ti.template()):
    """The displacement d to its nearest periodic image (size, periodic: per axis, static)."""
    for a in ti.static(range(3)):
        if ti.static(periodic[a]):
            d[a] -= size[a] * ti.round(d[a] / size[a])
    return d


@ti.data_oriented
class Bins:
    force_parallel = False    # tests: run the GPU's parallel scan and scatter on the CPU

    def __init__(self, pos: ti.template(), count: int, size, cell_min: float, periodic):
        """Bin the first `count` entries of the vector field `pos` over the box [0, size].

        Positions on periodic axes must already be wrapped into [0, size] (see `wrap`).
        """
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
        self.serial = runtime.serial(max(count, self.n_cells))
        # GPUs scan and scatter in parallel (a serial loop there is one slow thread)
        self.parallel = Bins.force_parallel or not runtime.on_cpu()
        if self.parallel:
            self.n_blocks = -(-self.n_cells // SCAN_BLOCK)
            self.block_sum = runtime.field(ti.i32, self.n_blocks)
            self.block_start = runtime.field(ti.i32, self.n_blocks + 1)

    @ti.func
    def cell_coord(self, p):
        c = ti.Vector([0, 0, 0])
        for d in ti.static(range(3)):
            # clamped on periodic axes too: a binned coordinate rounded to exactly 0 or `size`
            # keeps its value, so it must sit in the cell at that face, not in its wrapped image
            k = ti.cast(ti.floor(p[d] / self.cell[d]), ti.i32)
            c[d] = ti.min(ti.max(k, 0), self.dims[d] - 1)
        return c

    @ti.func
    def linear(self, c):
        return (c[0] * self.dims[1] + c[1]) * self.dims[2] + c[2]

    @ti.func
    def min_image(self, d):
        return min_image(d, self.size, self.periodic)

    @ti.kernel
    def build(self):
        self._build()

    @ti.func
    def rebuild(self, t, dt, sub, step):
        """_build as a phase of the step (step.phases())."""
        self._build()

    @ti.func
    def _build(self):
        ti.loop_config(serialize=self.serial)
        for c in range(self.n_cells):
            self.cell_count[c] = 0
        ti.loop_config(serialize=self.serial)
        for i in range(self.count):
            c = self.linear(self.cell_coord(self.pos[i]))
            self.cell_of[i] = c
            ti.atomic_add(self.cell_count[c], 1)
        if ti.static(self.parallel):
            self._scan_blocks()
            for c in range(self.n_cells):
                self.cell_count[c] = self.cell_start[c]  # reuse as the scatter cursor
            for i in range(self.count):                  # the order inside a cell varies run to run
                self.ids[ti.atomic_add(self.cell_count[self.cell_of[i]], 1)] = i
        else:
            # On the CPU the scan and scatter run serially: deterministic and stable (ids ascend
            # within a cell), and a serial pass is cheap next to the thread pool's start-up.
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

    @ti.kernel
    def reorder(self, field: ti.template(), tmp: ti.template()):
        """Put the first `count` entries of `field` in the order of the last build (cell order);
        tmp is scratch of the same type. Sorting particles so keeps neighbours near in memory."""
        ti.loop_config(serialize=self.serial)
        for k in range(self.count):
            tmp[k] = field[self.ids[k]]
        ti.loop_config(serialize=self.serial)
        for k in range(self.count):
            field[k] = tmp[k]

    @ti.func
    def _scan_blocks(self):
        """Exclusive scan of cell_count into cell_start, in parallel over blocks of SCAN_BLOCK
        cells: sum each block, scan the block sums serially (few), then scan inside each block.
        (PrefixSumExecutor does this on GPUs only; this runs, and is tested, on the CPU too.)"""
        for b in range(self.n_blocks):
            s = 0
            for c in range(b * SCAN_BLOCK, ti.min((b + 1) * SCAN_BLOCK, self.n_cells)):
                s += self.cell_count[c]
            self.block_sum[b] = s
        ti.loop_config(serialize=True)
        for b in range(self.n_blocks):
            if b == 0:
                self.block_start[0] = 0
            self.block_start[b + 1] = self.block_start[b] + self.block_sum[b]
        for b in range(self.n_blocks):
            s = self.block_start[b]
            for c in range(b * SCAN_BLOCK, ti.min((b + 1) * SCAN_BLOCK, self.n_cells)):
                self.cell_start[c] = s
                s += self.cell_count[c]
        self.cell_start[self.n_cells] = self.block_start[self.n_blocks]

    @ti.func
    def _visit(self, i, q, r2max, first, last, task: ti.template(), acc: ti.template(), after: ti.template()):
        """Visit the particles of the cells first..last (contiguous in memory), d = pos[j] - q;
        with `after`, only those with j > i."""
        for k in range(self.cell_start[first], self.cell_start[last + 1]):
            j = self.ids[k]
            d = self.pos[j] - q
            for a in ti.static(range(3)):
                if ti.static(self.periodic[a] and self.dims[a] == 1):
                    d[a] -= self.size[a] * ti.round(d[a] / self.size[a])
            r2 = d.dot(d)
            if r2 <= r2max and (not ti.static(after) or j > i):
                task(i, j, d, ti.sqrt(r2), acc)

    @ti.func
    def for_each_neighbor(self, i, p, radius, task: ti.template(), acc: ti.template()):
        """Call task(i, j, d, r, acc) for every binned j with |d| = r <= radius, d = pos[j] - p."""
        self._neighbors(i, p, radius, task, acc, False)

    @ti.func
    def for_each_pair_once(self, i, p, radius, task: ti.template(), acc: ti.template()):
        """As for_each_neighbor from binned particle i at p, but over half the stencil: the 4
        columns after the centre one, the next cell up the centre column, and in i's own cell
        only j > i. Run from every binned particle, it meets each pair within radius once, so
        a symmetric interaction (Newton's third law) does half the work."""
        self._neighbors(i, p, radius, task, acc, True)

    @ti.func
    def _neighbors(self, i, p, radius, task: ti.template(), acc: ti.template(), half: ti.template()):
        """The neighbour loop.

        d is the minimum-image displacement. The caller excludes j == i where it must.
        The 3x3 columns of cells are visited in a runtime loop (unrolling 27 cells made each
        kernel take ~5 s to compile); the 3 cells along z are contiguous, so one column is one
        range of ids (two where it wraps across a periodic face). Each column's periodic image
        is applied to the query once, not to every candidate.
        """
        for a in ti.static(range(3)):
            if ti.static(self.periodic[a]):
                p[a] = wrap(p[a], self.size[a])
        base = self.cell_coord(p)
        r2max = radius * radius
        nz = self.dims[2]
        for o in range(ti.static(4 if half else 0), 9):
            c = base + ti.Vector([o // 3 - 1, o % 3 - 1, 0])
            q = p
            valid = True
            for a in ti.static(range(2)):
                if ti.static(self.periodic[a]):
                    if ti.static(self.dims[a] == 1):
                        valid = valid and c[a] == base[a]
                    else:
                        if c[a] < 0:
                            c[a] += self.dims[a]
                            q[a] += self.size[a]
                        elif c[a] >= self.dims[a]:
                            c[a] -= self.dims[a]
                            q[a] -= self.size[a]
                elif c[a] < 0 or c[a] >= self.dims[a]:
                    valid = False
            if valid:
                row = (c[0] * self.dims[1] + c[1]) * nz
                z0, z1 = base[2] - 1, base[2] + 1
                if ti.static(half):
                    if o == 4:                      # the centre column: own cell (j > i), next cell
                        self._visit(i, q, r2max, row + base[2], row + base[2], task, acc, True)
                        z0 = base[2] + 1
                        if ti.static(self.periodic[2] and self.dims[2] == 1):
                            z0 = nz                 # one cell along z: nothing more
                if ti.static(not self.periodic[2] or self.dims[2] == 1):
                    z0, z1 = ti.max(z0, 0), ti.min(z1, nz - 1)
                    if z0 <= z1:
                        self._visit(i, q, r2max, row + z0, row + z1, task, acc, False)
                else:
                    if z0 < 0:
                        self._visit(i, q + ti.Vector([0.0, 0.0, self.size[2]]), r2max, row + nz - 1, row + nz - 1, task, acc, False)
                        z0 = 0
                    if z1 >= nz:
                        self._visit(i, q - ti.Vector([0.0, 0.0, self.size[2]]), r2max, row, row, task, acc, False)
                        z1 = nz - 1
                    if z0 <= z1:
                        self._visit(i, q, r2max, row + z0, row + z1, task, acc, False)
