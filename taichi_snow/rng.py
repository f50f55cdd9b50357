"""Counter-based random numbers for kernels: a hash of (particle, step, stream, seed).

ti.random() in a parallel loop depends on thread scheduling; a hash does not, so a run is
reproducible on any number of threads and on any backend.
"""
import taichi as ti


@ti.func
def _mix(h):
    # PCG-style output permutation on a 32-bit state (wraps modulo 2^32).
    h = h * ti.u32(747796405) + ti.u32(2891336453)
    w = ((h >> ((h >> ti.u32(28)) + ti.u32(4))) ^ h) * ti.u32(277803737)
    return (w >> ti.u32(22)) ^ w


@ti.func
def uniform(i, step, stream, seed):
    """A number in [0, 1) that depends only on its four integer arguments."""
    h = _mix(ti.cast(i, ti.u32) ^ _mix(ti.cast(seed, ti.u32)))
    h = _mix(h ^ ti.cast(step, ti.u32) * ti.u32(0x9E3779B9))
    h = _mix(h ^ ti.cast(stream, ti.u32) * ti.u32(0x85EBCA6B))
    return ti.cast(h >> ti.u32(8), ti.f32) * (1.0 / 16777216.0)


@ti.func
def uniform3(i, step, stream, seed):
    return ti.Vector([uniform(i, step, 3 * stream, seed),
                      uniform(i, step, 3 * stream + 1, seed),
                      uniform(i, step, 3 * stream + 2, seed)])
