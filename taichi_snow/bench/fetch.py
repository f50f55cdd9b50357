"""`python -m taichi_snow.bench.fetch`: an empty open fetch in the boundary-layer wind. Does the log
law that flows in stay the log law down the domain (horizontal homogeneity)?

The scene: an empty domain, LENGTH m long, HEIGHT m high, WIDTH m wide, with open sides; a
`boundary_layer` wind of U at Z_REF over roughness Z0 blows in at x = 0 and out at x = LENGTH; the
ground is a rough wall of the same z0 (the wall function and the inflow must agree: DRIFT.md);
MacCormack advection; no snow. The mean profile over the second half of the run, at 3/4 of the
length (the cross-wind mean), is set beside the log law. The target: within 10 % from the second
cell up to half the domain's height. Run with each closure of the eddies.
"""
import argparse
import time

import numpy as np

from .timing import machine, write_outputs

U, Z_REF, Z0 = 5.0, 10.0, 0.03
LENGTH, HEIGHT, WIDTH = 256.0, 64.0, 32.0
FLOW_THROUGHS = 3.0              # the run, in LENGTH / U; the second half averaged
CELLS = (4.0, 2.0)               # m
CLOSURES = ("smagorinsky", "mixing_length")
BAND = 0.10


def scene(cell, turbulence):
    from ..scene import Scene
    return Scene.from_dict({
        "name": "empty fetch",
        "domain": {"cells": [int(LENGTH / cell), int(HEIGHT / cell), int(WIDTH / cell)], "spacing": cell, "sides": "open"},
        "time": {"dt": 0.5 * cell / U}, "air": {"model": "grid", "advection": "maccormack", "turbulence": turbulence},
        "snow": {"count": 0}, "wind": [{"type": "boundary_layer", "speed": U, "height": Z_REF, "roughness": Z0}]})


def run_one(cell, turbulence, say=print):
    from ..physics import log_law
    from ..simulation import Simulation
    sc = scene(cell, turbulence)
    seconds = FLOW_THROUGHS * LENGTH / U
    t0 = time.perf_counter()
    with Simulation(sc) as sim:
        i = int(round(0.75 * LENGTH / cell))
        acc, n = 0.0, 0
        steps = int(round(seconds / sim.dt))
        for s in range(steps):
            sim.step(1)
            if (s + 1) * sim.dt > 0.5 * seconds:
                acc = acc + sim.air.fluid.u[0].to_numpy()[i].astype(np.float64).mean(axis=1)
                n += 1
    prof = acc / n
    y = (np.arange(len(prof)) + 0.5) * cell
    law = U * log_law(y, Z_REF, Z0)
    err = prof / law - 1.0
    band = slice(1, len(prof) // 2)                  # the second cell up to half the height
    out = {"cell": cell, "turbulence": turbulence, "cells": [int(c) for c in sc.domain.cells], "seconds": seconds,
           "wall_s": time.perf_counter() - t0, "y": y.tolist(), "u": prof.tolist(), "law": law.tolist(),
           "first_cell_error": float(err[0]), "band_error": float(np.abs(err[band]).max()),
           "passes": bool(np.abs(err[band]).max() <= BAND)}
    say(f"fetch {cell:g} m, {turbulence}: first cell {err[0]:+.1%}, band max |err| {out['band_error']:.1%} "
        f"({out['wall_s']:.0f} s)")
    return out


def markdown(out) -> str:
    lines = [f"The empty open fetch ({out['machine']}; `python -m taichi_snow.bench.fetch`): {LENGTH:g} x {HEIGHT:g} x "
             f"{WIDTH:g} m, {U:g} m/s at {Z_REF:g} m over z0 = {Z0:g} m, {FLOW_THROUGHS:g} flow-throughs, the second "
             "half averaged, the profile at 3/4 of the length against the log law.", "",
             "| cell | eddies | first cell | max error, 2nd cell to half height | within 10 % | wall s |",
             "|---|---|---|---|---|---|"]
    for r in out["rows"]:
        lines.append(f"| {r['cell']:g} m | {r['turbulence']} | {r['first_cell_error']:+.1%} | {r['band_error']:.1%} | "
                     f"{'yes' if r['passes'] else 'no'} | {r['wall_s']:.0f} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m taichi_snow.bench.fetch", description=__doc__.split("\n")[0])
    p.add_argument("--cell", type=float, action="append", help="cell size in m (repeatable; default 4 and 2)")
    p.add_argument("--turbulence", action="append", choices=CLOSURES, help="the eddies (repeatable; default both)")
    p.add_argument("--json", default="docs/results/fetch.json")
    p.add_argument("--md", default="docs/results/fetch.md")
    a = p.parse_args(argv)
    from .. import runtime
    runtime.ensure("cpu")
    out = {"machine": machine(), "rows": [run_one(c, t) for c in (a.cell or CELLS) for t in (a.turbulence or CLOSURES)]}
    print(write_outputs(out, markdown(out), a.json, a.md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
