"""Time the pressure solve's two launch strategies on the same input, interleaved A/B in one process.

    PYTHONPATH=. python tools/pressure_ab.py [--shapes 13x8x13 26x16x26 64x32x64] [--repeats 9]

For each grid: a Fluid with a solid block (periodic x and z, walls top and bottom, 2 m cells, a
4 m/s wind along x plus unit noise on every face), and two Pressure objects on it, one launch
(one_launch=True) and host-iterated (one_launch=False). Each repeat solves the same cold problem
(phi = 0) with A then B, then once more warm (each from its own cold answer, after one advection
step of the projected flow). Prints medians (ms), iterations and the final max residual as JSON lines.
"""
import argparse
import json
import statistics
import time

import numpy as np


def block(shape):
    m = np.zeros(shape, np.int32)
    nx, ny, nz = shape
    m[nx // 3: nx // 2 + 1, : ny // 2, nz // 3: nz // 2 + 1] = 1
    return m


def timed(p):
    import taichi as ti
    ti.sync()
    t0 = time.perf_counter()
    n = p.solve()
    ti.sync()
    return time.perf_counter() - t0, n, float(p.maxr[None])


def run(shape, repeats, threads, say):
    import taichi as ti
    from taichi_snow import runtime
    from taichi_snow.grid.fluid import Fluid
    from taichi_snow.grid.pressure import Pressure
    with runtime.arena():
        f = Fluid(shape, tuple(2.0 * n for n in shape), (True, False, True), tolerance=1e-3, max_iterations=500)
        ps = {"one launch": Pressure(f, 1e-3, 500, "mg", one_launch=True),
              "host-iterated": Pressure(f, 1e-3, 500, "mg", one_launch=False)}
    f.solid.from_numpy(block(shape))
    rng = np.random.default_rng(1)
    start = [(4.0 * (a == 0) + rng.standard_normal(s)).astype(np.float32) for a, s in enumerate(f.face_shapes)]
    t = {k: {"cold": [], "warm": []} for k in ps}
    its = {k: {"cold": [], "warm": []} for k in ps}
    res = {k: {} for k in ps}
    compile_s = {}
    for rep in range(repeats + 1):
        for a in range(3):
            f.u[a].from_numpy(start[a])
        f._enforce()
        for k, p in ps.items():
            p.phi.fill(0.0)
            dt, n, r = timed(p)
            if rep == 0:
                compile_s[k] = dt
            else:
                t[k]["cold"].append(dt), its[k]["cold"].append(n)
            res[k]["cold"] = r
        f.pressure = ps["one launch"]
        f._apply_pressure()
        f._pre(0.1)
        for k, p in ps.items():
            dt, n, r = timed(p)
            if rep:
                t[k]["warm"].append(dt), its[k]["warm"].append(n)
            res[k]["warm"] = r
    for k in ps:
        row = {"shape": "x".join(map(str, shape)), "cells": int(np.prod(shape)), "strategy": k,
               "threads": threads, "repeats": repeats, "first_s": round(compile_s[k], 2),
               "levels": ps[k].levels}
        for w in ("cold", "warm"):
            row[f"{w}_ms"] = round(1e3 * statistics.median(t[k][w]), 3)
            row[f"{w}_its"] = sorted(set(its[k][w]))
            row[f"{w}_maxr"] = float(f"{res[k][w]:.3g}")
        say(json.dumps(row))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shapes", nargs="*", default=["13x8x13", "26x16x26", "64x32x64"])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    from taichi_snow import runtime
    runtime.ensure("cpu", "f32", threads=a.threads)
    for s in a.shapes:
        run(tuple(int(x) for x in s.split("x")), a.repeats, a.threads, lambda m: print(m, flush=True))


if __name__ == "__main__":
    main()
