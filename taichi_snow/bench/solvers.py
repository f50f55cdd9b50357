"""`python -m taichi_snow.bench.solvers`: the pressure solvers side by side.

The same Poisson problem for each (the projection of a Fluid: a 4 m/s wind along x plus unit
noise on every face, a building-like solid block inside, periodic x and z, walls top and bottom,
2 m cells), solved to max |A phi + div| <= TOLERANCE (1/s):

- mgpcg (one launch): the shipped solver on the CPU (grid/pressure.py's one-launch strategy);
- mgpcg (kernel per iteration): the same solver host-iterated, kernels per CG iteration (the GPU path);
- cg + jacobi (one launch): the MG preconditioner off;
- ti.linalg.MatrixFreeCG: Taichi's CG with a LinearOperator whose matvec is Pressure.apply_A (on the
  solver's flat cell order; without a preconditioner it has one level, the grid's cells).
  It stops on the L2 norm, sqrt(r.r) < tol; given tol = TOLERANCE that implies the max-norm
  criterion (|r|_max <= |r|_2), so it does somewhat more than the others. Its kernels are
  defined inside the call, so every call compiles (or loads from the offline cache) anew.

cold: phi = 0 and the same field each repeat; warm: phi from the last solve, after an advection
step of the projected flow (what a simulation step sees). ms per solve are medians of REPEATS;
compile s = the first solve's time less a cold solve's, with an empty offline cache (a fresh
cache folder; --warm-cache keeps the user's, where earlier runs stored the kernels).
"""
import argparse
import os
import statistics
import sys
import tempfile
import time

import numpy as np
import taichi as ti

from .. import runtime
from ..grid.fluid import Fluid
from ..grid.pressure import Pressure
from .speed import load_note
from .timing import machine, write_outputs

SIZES = [(13, 8, 13), (64, 16, 64), (128, 32, 128)]
QUICK = [(13, 8, 13), (32, 8, 32)]
SOLVERS = ["mgpcg (one launch)", "mgpcg (kernel per iteration)", "cg + jacobi (one launch)",
           "ti.linalg.MatrixFreeCG"]
TOLERANCE = 1e-3
MAX_ITERATIONS = 2000
REPEATS = 5
CELL = 2.0           # m
DT = 0.1             # s, the warm steps' advection
WIND = 4.0           # m/s


def block(shape):
    m = np.zeros(shape, np.int32)
    nx, ny, nz = shape
    m[nx // 3: nx // 2 + 1, : ny // 2, nz // 3: nz // 2 + 1] = 1
    return m


@ti.data_oriented
class MatrixFree:
    """ti.linalg.MatrixFreeCG on the projection's system, through a Pressure for the matrix."""

    def __init__(self, fluid):
        self.f = fluid
        with runtime.arena():
            self.p = Pressure(fluid, TOLERANCE, MAX_ITERATIONS, "none", one_launch=False)
            self.x = runtime.field(float, fluid.cells)    # the warm start, kept between solves
            self.maxr = runtime.field(float, ())
        fluid.pressure = self.p             # _apply_pressure reads this phi
        self.calls = 0
        self.op = ti.linalg.LinearOperator(self.matvec)

    @ti.kernel
    def matvec(self, v: ti.template(), out: ti.template()):
        for i in range(self.p.cells):
            out[i] = self.p.apply_A(v, i)

    def counted(self, v, out):
        self.calls += 1
        self.matvec(v, out)

    @ti.kernel
    def finish(self):
        """phi = x; the largest |b - A x| over active cells (b = r, set by _begin)."""
        for i in range(self.p.cells):
            self.p.phi[self.p.cell[i]] = self.x[i]
        for i in range(self.p.cells):
            if self.p.dg[i] > 0.0:
                ti.atomic_max(self.maxr[None], ti.abs(self.p.r[i] - self.p.apply_A(self.x, i)))

    def solve(self) -> int:
        self.p.phi.fill(0.0)
        self.p._begin()                     # coefficients, r = b = -div - mean (phi = 0)
        self.calls = 0
        self.op = ti.linalg.LinearOperator(self.counted)
        ti.linalg.MatrixFreeCG(self.op, self.p.r, self.x, tol=TOLERANCE, maxiter=MAX_ITERATIONS)
        self.maxr[None] = 0.0
        self.finish()
        return max(self.calls - 1, 0)       # one matvec is the initial residual

    def reset(self):
        self.x.fill(0.0)


class Case:
    """One solver on one grid: the fluid, its start field and its solve."""

    def __init__(self, shape, solver):
        with runtime.arena():
            kind = "jacobi" if "jacobi" in solver else "mg"
            self.f = Fluid(shape, tuple(CELL * n for n in shape), (True, False, True), tolerance=TOLERANCE,
                           max_iterations=MAX_ITERATIONS, preconditioner=kind)
            if solver == "mgpcg (kernel per iteration)":
                self.f.pressure = Pressure(self.f, TOLERANCE, MAX_ITERATIONS, "mg", one_launch=False)
        self.mf = MatrixFree(self.f) if solver == "ti.linalg.MatrixFreeCG" else None
        self.f.solid.from_numpy(block(shape))
        rng = np.random.default_rng(1)
        self.start = [(WIND * (a == 0) + rng.standard_normal(s)).astype(np.float32) for a, s in
                      enumerate(self.f.face_shapes)]

    def solve(self) -> int:
        return self.mf.solve() if self.mf else self.f.pressure.solve()

    def residual(self) -> float:
        if self.mf:
            return float(self.mf.maxr[None])
        return self.f.projected_divergence()[0]

    def cold(self):
        for a in range(3):
            self.f.u[a].from_numpy(self.start[a])
        self.f._enforce()
        self.f.pressure.phi.fill(0.0)
        if self.mf:
            self.mf.reset()
        return self.timed_solve()

    def warm(self):
        self.f._pre(DT)
        return self.timed_solve()

    def timed_solve(self):
        """(seconds, iterations) of one solve; the pressure is then applied to the faces."""
        ti.sync()
        t0 = time.perf_counter()
        n = self.solve()
        ti.sync()
        dt = time.perf_counter() - t0
        self.f._apply_pressure()
        return dt, n


def measure(shape, solver, say=print):
    case = Case(shape, solver)
    first, n0 = case.cold()
    cold = [case.cold() for _ in range(REPEATS)]
    cold_res = case.residual()
    for _ in range(3):                       # the flow leaves the noise; the warm start settles
        case.warm()
    warm = [case.warm() for _ in range(REPEATS)]
    warm_res = case.residual()
    cold_ms = 1e3 * statistics.median(t for t, _ in cold)
    row = {"shape": list(shape), "cells": int(np.prod(shape)), "solver": solver,
           "compile_s": max(first - cold_ms / 1e3, 0.0),
           "cold_ms": cold_ms, "cold_iterations": statistics.mean(n for _, n in cold),
           "cold_residual_max": cold_res,
           "warm_ms": 1e3 * statistics.median(t for t, _ in warm),
           "warm_iterations": statistics.mean(n for _, n in warm), "warm_residual_max": warm_res}
    say(f"solvers: {shape} {solver}: compile {row['compile_s']:.1f} s, cold {row['cold_ms']:.2f} ms "
        f"({row['cold_iterations']:.1f} its), warm {row['warm_ms']:.2f} ms ({row['warm_iterations']:.2f} its)")
    return row


def table(out) -> str:
    lines = [f"# Pressure solvers (`{out['command']}`)", "",
             f"Machine: {out['machine']}; {out['load']} (at the start) / {out['load_end']} (at the end); "
             f"{out['threads']} CPU threads. The same Poisson problem (see taichi_snow/bench/solvers.py), "
             f"tolerance max |div u| <= {out['tolerance']:g} 1/s, medians of {out['repeats']} solves.", "",
             "| grid | solver | compile s | cold ms | cold its | warm ms | warm its | max residual (cold / warm) |",
             "|---|---|---:|---:|---:|---:|---:|---|"]
    for r in out["rows"]:
        lines.append(f"| {'x'.join(map(str, r['shape']))} | {r['solver']} | {r['compile_s']:.1f} | "
                     f"{r['cold_ms']:.2f} | {r['cold_iterations']:.1f} | {r['warm_ms']:.2f} | "
                     f"{r['warm_iterations']:.2f} | {r['cold_residual_max']:.1e} / {r['warm_residual_max']:.1e} |")
    lines += ["", "compile s: with an empty offline cache; the first solver of the run also pays Taichi's own "
              "first-kernel cost. MatrixFreeCG's ms include compiling (or loading) its kernels, which it "
              "defines at every call, and it stops on the L2 norm of the residual (see the module docstring).",
              "Where the load is high, the ms are several times an idle machine's; the ratios between rows "
              "measured in the same run are what to read."]
    return "\n".join(lines) + "\n"


def run(sizes, solvers, json_path=None, md_path=None, command="", say=print):
    runtime.ensure("cpu", "f32")
    out = {"command": command, "machine": machine(runtime.current_arch_name()), "load": load_note(),
           "offline_cache": os.environ.get("TI_OFFLINE_CACHE_FILE_PATH", "the default folder"),
           "threads": runtime.threads(), "tolerance": TOLERANCE, "repeats": REPEATS, "rows": []}
    for shape in sizes:
        for solver in solvers:
            out["rows"].append(measure(shape, solver, say))
    out["load_end"] = load_note()
    return out, write_outputs(out, table(out), json_path, md_path)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="13x8x13 and 32x8x32 only")
    p.add_argument("--sizes", nargs="*", help="grids as NXxNYxNZ (default 13x8x13 64x16x64 128x32x128)")
    p.add_argument("--solvers", nargs="*", type=int, help=f"indices into {SOLVERS}")
    p.add_argument("--warm-cache", action="store_true", help="keep the offline cache (compile s then mostly loads)")
    p.add_argument("--json", default=None)
    p.add_argument("--md", default=None)
    p.add_argument("--render", metavar="JSON", help="write the table of an earlier run's JSON and stop")
    a = p.parse_args(argv)
    if a.render:
        import json
        with open(a.render) as f:
            out = json.load(f)
        print(write_outputs(out, table(out), None, a.md))
        return 0
    sizes = ([tuple(int(v) for v in s.split("x")) for s in a.sizes] if a.sizes else (QUICK if a.quick else SIZES))
    solvers = [SOLVERS[i] for i in a.solvers] if a.solvers else SOLVERS
    if not a.warm_cache:    # read by ti.init (Taichi takes TI_<option> from the environment)
        os.environ["TI_OFFLINE_CACHE_FILE_PATH"] = tempfile.mkdtemp(prefix="taichi-snow-solvers-")
    command = "python -m taichi_snow.bench.solvers" + "".join(" " + x for x in (argv or sys.argv[1:]))
    _, text = run(sizes, solvers, a.json, a.md, command, say=lambda m: print(m, flush=True))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
