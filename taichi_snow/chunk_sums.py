"""Per-chunk sums: many owners add into shared targets with no float atomics and a fixed order.

The repulsion's partner shares (2.8) and the snow's reaction (2.13) are sums over pairs, written
from one side of the pair (the owner) into the other (the target). On the CPU the owners are cut
into `chunks` consecutive runs; each run is serial and writes only its own row of the buffer, and
the rows are added in order. The result is then the same bytes on any number of threads. On a GPU
(or where the work is too small for threads) there is one row, summed with atomics.

    sums = ChunkSums(width, owners, targets, chunks, atomic)
    sums.run(n, item, sub, dt)    # item(i, sub, dt) for every owner i, chunk by chunk (ti.func)
    sums.add(i, j, v)             # from owner i's item: v into target j (ti.func)
    total = sums.take(j)          # the rows added in order, and cleared (ti.func)

The grid's reaction keeps its rows over each chunk's slab of faces (grid/slab_sums.py).
"""
import taichi as ti

from . import runtime


@ti.data_oriented
class ChunkSums:
    def __init__(self, width: int, owners: int, targets: int, chunks: int, atomic: bool, serial: bool = False):
        """width: components of a sum; owners: items run; targets: sums kept; chunks: runs of
        owners on the CPU (1 when `atomic`, or when `serial`: the whole loop is one run)."""
        self.atomic = bool(atomic)
        self.serial = bool(serial)
        self.chunks = 1 if (self.atomic or self.serial) else int(chunks)
        self.width = width
        self.chunk_len = max(1, -(-max(1, owners) // self.chunks))
        self.targets = max(1, targets)
        self.buf = runtime.vector(width, float, (self.chunks, self.targets))
        self.serial_take = runtime.serial(targets * self.chunks)   # the caller's take() loop

    @ti.func
    def run(self, n, item: ti.template(), sub, dt):
        """item(i, sub, dt) for i in [0, n): chunk c as one serial run, the chunks in parallel."""
        if ti.static(self.chunks > 1):
            # Taichi's CPU range-for hands a thread blocks of CPU_BLOCK iterations, so chunk c
            # runs at iteration c * CPU_BLOCK and the other iterations of its block do nothing.
            for v in range(self.chunks * runtime.CPU_BLOCK):
                if v % runtime.CPU_BLOCK == 0:
                    c = v // runtime.CPU_BLOCK
                    for i in range(c * self.chunk_len, ti.min((c + 1) * self.chunk_len, n)):
                        item(i, sub, dt)
        else:
            ti.loop_config(serialize=self.serial)
            for i in range(n):
                item(i, sub, dt)

    @ti.func
    def add(self, owner, j, v):
        """Add v to target j, from the item of `owner` (only its chunk's run writes that row)."""
        if ti.static(self.atomic):
            ti.atomic_add(self.buf[0, j], v)
        else:
            c = owner // self.chunk_len
            self.buf[c, j] = self.buf[c, j] + v

    @ti.func
    def take(self, j):
        """Target j's sum, the rows added in order; the rows are cleared for the next pass."""
        s = ti.Vector([0.0] * self.width)
        for c in range(self.chunks):
            s += self.buf[c, j]
            self.buf[c, j] = ti.Vector([0.0] * self.width)
        return s
