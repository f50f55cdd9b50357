"""Taichi initialisation, done once per process and redone only when the arch, precision or
CPU thread count changes."""
import contextlib
import os
import sys

import numpy as np

import taichi as ti

from . import backends

TI_ARCH = {name: getattr(ti, name) for name in backends.ARCHS}             # Taichi's arch of each name
TI_PRECISION = {name: getattr(ti, name) for name in backends.PRECISIONS}

_current = None  # (arch, precision, threads) of the live Taichi runtime

# TAICHI_SNOW_FAST_COMPILE=1 switches Taichi's own IR passes (ti.init's advanced_optimization) off
# on the CPU: a grid Simulation with every option then compiles in 6 s instead of 53 here, and the
# steps run as fast on the grid air (1M flakes on 64x32x64, the same ms/step within the noise) but
# 15-20 % slower on the particle air (131k air + 100k flakes, two A/B pairs); LLVM still optimises
# every kernel. The test suite sets it (tests/conftest.py): it compiles hundreds of scenes and steps
# each a little. A user's run keeps Taichi's default, which the offline cache compiles once.
FAST_COMPILE = "TAICHI_SNOW_FAST_COMPILE"


def advanced_optimization(arch: str) -> bool:
    """Whether ti.init runs Taichi's IR passes: yes, unless on the CPU with FAST_COMPILE=1."""
    return not (arch == "cpu" and os.environ.get(FAST_COMPILE) == "1")


def ensure(arch: str = "cpu", precision: str = "f32", threads=None, fresh=False) -> None:
    """Initialise Taichi for `arch` and `precision` unless it already is (`fresh`: a new runtime even so).

    threads: the CPU thread pool's size (ti.init's cpu_max_num_threads); None keeps the live
    runtime's (at the first init, Taichi's default: every core). Results do not depend on it.
    Re-initialising invalidates every field made before, so a process that switches arch,
    precision or threads must not use Simulations built under the old runtime.
    """
    global _current
    if arch not in TI_ARCH:
        raise ValueError(f"unknown arch {arch!r}; choose from {', '.join(backends.ARCHS)}")
    if precision not in TI_PRECISION:
        raise ValueError(f"unknown precision {precision!r}; choose f32 or f64")
    if threads is not None and (int(threads) != threads or threads < 1):
        raise ValueError(f"threads must be a whole number >= 1, not {threads!r}")
    if threads is None and _current is not None:
        threads = _current[2]
    key = (arch, precision, None if threads is None else int(threads))
    if _current == key and not fresh:
        return
    if _current is not None:
        ti.reset()
    extra = {} if threads is None else {"cpu_max_num_threads": int(threads)}
    extra["advanced_optimization"] = advanced_optimization(arch)
    with contextlib.redirect_stdout(sys.stderr):  # ti.init prints the arch on stdout
        ti.init(
            arch=TI_ARCH[arch],
            default_fp=TI_PRECISION[precision],
            offline_cache=True,
            debug=os.environ.get("TAICHI_SNOW_DEBUG") == "1",
            log_level=ti.WARN,
            **extra,
        )
    _current = key


def threads():
    """The CPU thread pool's size of the live runtime (Taichi's default where never set)."""
    return ti.lang.impl.current_cfg().cpu_max_num_threads


# A kernel with one parallel loop over 1352 items costs ~80 us a call on the 2-core development
# machine, the same loop serial ~13 us, an empty kernel ~10 us (bench speed's launch line): the
# thread pool's start dominates small loops, so they run serially. Work = items x ns per item.
PARALLEL_LAUNCH_NS = 75_000


def on_cpu() -> bool:
    return ti.lang.impl.current_cfg().arch in (ti.x64, ti.arm64)


def serial(items: int, ns_per_item: float = 10.0) -> bool:
    """Whether a loop is cheaper run serially than in parallel (on the CPU only)."""
    return on_cpu() and items * ns_per_item < 2 * PARALLEL_LAUNCH_NS


# Taichi's CPU range-for hands a thread blocks of >= 512 iterations (loop_config's block_dim is not
# used there), so a loop meant to run `chunks` serial runs in parallel puts run c at iteration c * 512
# (chunk_sums.ChunkSums; the number of runs is limits.CHUNKS, fixed for every machine).
CPU_BLOCK = 512


def current_arch_name() -> str:
    """The backend Taichi actually runs on (it falls back to the CPU when a GPU is missing)."""
    return str(ti.lang.impl.current_cfg().arch).split(".")[-1]


class Arena:
    """The fields of one Simulation, in one SNode tree that close() frees.

    Taichi's LLVM backends hold at most 512 SNode trees per process, and every materialisation of
    loose fields makes one; a sweep that builds hundreds of Simulations must free them.
    """

    def __init__(self):
        self.builder = ti.FieldsBuilder()
        self.pending = []      # writes to fields made before the tree exists
        self.tree = None
        self.empty = True

    def destroy(self):
        if self.tree is not None:
            self.tree.destroy()
            self.tree = None


_arena = None


@contextlib.contextmanager
def arena():
    """Fields made inside (with runtime.field/vector) go into one tree, finalised on exit."""
    global _arena
    a, _arena = Arena(), None
    _arena = a
    try:
        yield a
    finally:
        _arena = None
    if not a.empty:
        a.tree = a.builder.finalize()
    for f, v in a.pending:
        _write(f, v)
    a.pending.clear()


def _make(f, shape):
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    if _arena is None:
        return None
    _arena.empty = False
    if shape == ():
        _arena.builder.place(f)
    else:
        _arena.builder.dense(ti.axes(*range(len(shape))), shape).place(f)
    return f


def field(dtype, shape):
    """A scalar field, in the current arena if there is one."""
    return _make(ti.field(dtype), shape) if _arena is not None else ti.field(dtype, shape)


def vector(n, dtype, shape):
    """A vector field, in the current arena if there is one."""
    return _make(ti.Vector.field(n, dtype), shape) if _arena is not None else ti.Vector.field(n, dtype, shape)


def _write(field, value):
    if field.shape == ():
        field[None] = value
    else:
        field.from_numpy(np.ascontiguousarray(value, dtype=ti.lang.util.to_numpy_type(field.dtype)))


def fill(field, value) -> None:
    """Copy a value or NumPy array into a field, cast to its dtype; deferred inside an arena."""
    if _arena is not None:
        _arena.pending.append((field, value))
    else:
        _write(field, value)


def max_norm(v, n: int) -> float:
    """The largest |v[i]| over the first n entries of a vector field (0 when n is 0)."""
    return _max_norm(v, n, serial(n))


@ti.kernel
def _max_norm(v: ti.template(), n: int, serialize: ti.template()) -> float:
    m = 0.0
    ti.loop_config(serialize=serialize)
    for i in range(n):
        ti.atomic_max(m, v[i].norm())
    return m
