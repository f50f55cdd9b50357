"""The flakes' reaction sums on the faces, bounded by the flakes' footprint: each chunk's row over
its slab of faces, and the faces outside it in a list.

The reaction (grid/coupling.py) adds every flake's impulse into per-chunk rows (chunk_sums.py):
each chunk of flakes is one serial run writing its own row, and the rows are added in order, so
the sums are the same bytes on any thread count. Whole rows cost `chunks` reads of every face a
substep. But the flakes are sorted by cell every SORT_EVERY steps, x slowest (bins.Bins), so just
after a sort chunk c's flakes hold a slab of x-cells [lo_c, hi_c] (`home`, run at the sort). Its
row is then written and read only on the faces whose x index lies within HALO of that slab
(cyclic on a periodic x): one cell of the stencil's reach and one of drift since the sort.

A face outside its chunk's slab (a flake that respawned, or drifted further in x since the sort)
goes to the chunk's outlier list instead, in the order of the chunk's run; the lists are added
after the rows, chunk by chunk, serially (`outlier`). Every face's sum keeps one fixed order, so
the bytes stay the same on any thread count, and a substep costs the slabs' rows plus the
outliers, not `chunks` whole-grid rows. A list that fills marks its chunk wide: its row then
takes every face until the next sort, which is correct and as dear as the whole rows.

    sums.run(n, item, sub, dt)   # the flakes' loop, chunk by chunk (ChunkSums.run)
    sums.add(i, x, j, v)         # from flake i's item: v into face j, whose x index is x
    sums.take(x, j)              # face j's rows in order, cleared (the caller's loop over faces)
    sums.outlier(c, k)           # list c's entry k: (face, value), after the takes; then reset()

On a GPU (atomic) or a serial loop there is one row, and no slabs.
"""
import numpy as np
import taichi as ti

from .. import runtime
from ..chunk_sums import ChunkSums
from ..limits import outlier_capacity

HALO = 2               # x-faces beyond a chunk's slab that its row holds: the stencil's cell and one of drift

@ti.data_oriented
class SlabSums:
    def __init__(self, pos, owners: int, targets: int, chunks: int, atomic: bool, serial: bool,
                 nx: int, hx: float, periodic_x: bool):
        """pos: the flakes' positions (read at the sort); owners: the flakes; targets: the faces;
        nx: the x-faces (the largest face count along x); hx: the cell's x size."""
        self.rows = ChunkSums(1, owners, targets, chunks, atomic, serial)
        self.pos = pos
        self.chunks = self.rows.chunks
        self.chunk_len = self.rows.chunk_len
        self.slabbed = self.chunks > 1
        assert self.chunks <= 31, "a chunk is one bit of an i32 mask"
        self.nx = int(nx)
        self.hx = float(hx)
        self.periodic_x = bool(periodic_x)
        self.serial_take = runtime.serial(targets * (2 if self.slabbed else self.chunks))   # the caller's take() loop
        if self.slabbed:
            self.cap = outlier_capacity(self.chunk_len)
            # bit c: chunk c's row holds the faces of this x index; every bit before the first sort
            self.mask = runtime.field(ti.i32, self.nx)
            runtime.fill(self.mask, np.full(self.nx, (1 << self.chunks) - 1, np.int32))
            self.slab = runtime.vector(2, ti.i32, self.chunks)       # [lo, hi] x-cells, made at the sort
            self.wide = runtime.field(ti.i32, self.chunks)           # the list filled: the row takes all
            self.wide_bits = runtime.field(ti.i32, ())
            self.count = runtime.field(ti.i32, self.chunks)
            self.face = runtime.field(ti.i32, (self.chunks, self.cap))
            self.value = runtime.field(float, (self.chunks, self.cap))

    @ti.func
    def run(self, n, item: ti.template(), sub, dt):
        self.rows.run(n, item, sub, dt)

    @ti.func
    def add(self, owner, x, j, v):
        """v into face j (x index x), from flake `owner`'s item (only its chunk's run writes its row and list)."""
        if ti.static(not self.slabbed):
            self.rows.add(owner, j, ti.Vector([v]))
        else:
            c = owner // self.chunk_len
            if (self.mask[x] >> c) & 1:      # (plain stores: += on a field is an atomic add)
                self.rows.buf[c, j][0] = self.rows.buf[c, j][0] + v
            else:
                k = self.count[c]
                if k < self.cap:
                    self.face[c, k] = j
                    self.value[c, k] = v
                    self.count[c] = k + 1
                else:
                    self.wide[c] = 1
                    self.rows.buf[c, j][0] = self.rows.buf[c, j][0] + v

    @ti.func
    def begin_take(self):
        """Before the caller's loop of takes: the wide chunks' bits (one serial iteration)."""
        if ti.static(self.slabbed):
            ti.loop_config(serialize=True)
            for _ in range(1):
                bits = 0
                for c in range(self.chunks):
                    if self.wide[c] != 0:
                        bits |= 1 << c
                self.wide_bits[None] = bits

    @ti.func
    def take(self, x, j):
        """Face j's sum over the rows that hold it, in chunk order; those rows are cleared."""
        s = 0.0
        if ti.static(not self.slabbed):
            s = self.rows.take(j)[0]
        else:
            m = self.mask[x] | self.wide_bits[None]
            for c in range(self.chunks):
                if (m >> c) & 1:
                    s += self.rows.buf[c, j][0]
                    self.rows.buf[c, j][0] = 0.0
        return s

    @ti.func
    def outlier(self, c, k):
        """Entry k of chunk c's list: (face, value)."""
        return self.face[c, k], self.value[c, k]

    @ti.func
    def reset(self):
        """After the takes and the lists: every list empty, no chunk wide."""
        if ti.static(self.slabbed):
            ti.loop_config(serialize=True)
            for c in range(self.chunks):
                self.count[c] = 0
                self.wide[c] = 0

    # -- at the sort: each chunk's slab -------------------------------------------------------
    @ti.func
    def cell_x(self, p):
        return ti.min(ti.max(ti.cast(ti.floor(p[0] * ti.static(1.0 / self.hx)), ti.i32), 0), self.nx - 1)

    @ti.func
    def widen(self, i, sub, dt):
        """(An item of rows.run) flake i's x-cell into its chunk's slab."""
        c = i // self.chunk_len
        x = self.cell_x(self.pos[i])
        s = self.slab[c]
        self.slab[c] = ti.Vector([ti.min(s[0], x), ti.max(s[1], x)])

    @ti.func
    def holds(self, c, x):
        """Whether chunk c's slab, grown by HALO, holds x index x (cyclic on a periodic x)."""
        lo, hi = self.slab[c][0] - HALO, self.slab[c][1] + HALO
        inside = lo <= x and x <= hi
        if ti.static(self.periodic_x):
            n = ti.static(self.nx)
            inside = hi - lo + 1 >= n or (x - lo + n) % n <= hi - lo
        return inside

    @ti.kernel
    def home(self, n: ti.i32):
        """Each chunk's slab of the first n flakes, and the x indices' bits (between steps, the rows empty)."""
        if ti.static(self.slabbed):
            ti.loop_config(serialize=True)
            for c in range(self.chunks):
                self.slab[c] = ti.Vector([self.nx, -1])
            self.rows.run(n, self.widen, 0, 0.0)
            for x in range(self.nx):
                m = 0
                for c in range(self.chunks):
                    if self.slab[c][1] >= self.slab[c][0] and self.holds(c, x):
                        m |= 1 << c
                self.mask[x] = m

    def fields(self) -> dict:
        """The checkpoint's: the slabs' bits, so a loaded run splits its sums as the saved one would."""
        return {"mask": self.mask} if self.slabbed else {}
