"""`python -m taichi_snow.bench.layer_cube`: the surface-mounted cube in the boundary-layer wind, on the
product's own grid air (a scene through Simulation), against Martinuzzi & Tropea (1993).

The scene: a cube of H = 1 m on the floor of a periodic domain 14 H long, 2 H high (as the experiment's
channel) and 6 H wide, its windward face 3 H from the start; a `boundary_layer` wind of 1 m/s at H over
roughness 1e-4 H, so the grid holds the flow rate by a body force, the floor and the cube's faces are
rough walls and the eddy viscosity is on: the default mixing length (Blackadar's, limited to
CHANNEL_LIMIT H) or Smagorinsky's (C_s 0.1) beside it; MacCormack advection; no snow. The approach flow is the layer the periodic domain develops (no fringe: relaxing the air to a
uniform inflow in front of the cube, as grid/validation's cube does, left a boundary layer too thin
for a horseshoe vortex; measured at 8 cells per H: X_R 3.50 H and reverse flow in front over one
cell only).

Read from the floor flow on the centreline (the lowest cells' faces, the two middle rows of the cube's
width), averaged over the second half of the run:
- X_R, the reattachment behind the cube: where the reversed flow behind its lee face turns forward;
- x_F, the horseshoe vortex's separation in front of it: how far upstream of the windward face the
  floor flow runs backward (0: not at all).
Published: X_R = 1.61 H, x_F = 1.04 H (Re = 40 000, a fully developed channel flow).
"""
import argparse
import json
import time
from pathlib import Path

import numpy as np

from .timing import machine, write_outputs
from .validation import H, crossing, reattachment

U = 1.0
LENGTH, HEIGHT, WIDTH = 14.0, 2.0, 6.0
FRONT = 3.0                      # the windward face's x, m
ROUGHNESS = 1e-4                 # m
PUBLISHED = {"X_R": 1.61, "x_F": 1.04}
CITATION = "Martinuzzi & Tropea 1993, J. Fluids Eng. 115:85-92 (Re = 40 000, channel 2 H high)"
SECONDS = 60.0                   # H/U simulated; the second half averaged
RESOLUTIONS = (4, 8)             # cells per H (16: 688k cells, 80 min on the 2-core EPYC)


CHANNEL_LIMIT = 0.28             # Nikuradse: 0.14 of the half-height of the channel that the free-slip lid mirrors (2 H)


def scene(n_per_h, turbulence="mixing_length"):
    from ..scene import Scene
    h = H / n_per_h
    z0 = (WIDTH - H) / 2
    return Scene.from_dict({
        "name": "layer cube", "domain": {"cells": [int(LENGTH * n_per_h), int(HEIGHT * n_per_h), int(WIDTH * n_per_h)],
                                         "spacing": h},
        "time": {"dt": 0.5 * h / U}, "air": {"model": "grid", "advection": "maccormack", "turbulence": turbulence,
                                             "mixing_limit": CHANNEL_LIMIT * H}, "snow": {"count": 0},
        "wind": [{"type": "boundary_layer", "speed": U, "height": H, "roughness": ROUGHNESS}],
        "buildings": [{"box": {"min": [FRONT, 0, z0], "max": [FRONT + H, H, z0 + H]}}]})


def run_one(n_per_h, seconds=SECONDS, say=print, turbulence="mixing_length"):
    from ..simulation import Simulation
    sc = scene(n_per_h, turbulence)
    h = H / n_per_h
    t0 = time.perf_counter()
    with Simulation(sc) as sim:
        k0 = int(round((WIDTH - H) / 2 / h)) + n_per_h // 2
        rows = [k0 - 1, k0] if n_per_h % 2 == 0 else [k0]
        i_front = int(round(FRONT / h))
        i_lee = i_front + n_per_h
        steps = int(round(seconds / sim.dt))
        acc, n = 0.0, 0
        for s in range(steps):
            sim.step(1)
            if (s + 1) * sim.dt > 0.5 * seconds:
                acc = acc + sim.air.fluid.u[0].to_numpy()[:, 0, rows].astype(np.float64).mean(axis=1)
                n += 1
        floor = acc / n
        profile = sim.air.fluid.u[0].to_numpy()[int(round(1.5 / h)), :, :].astype(np.float64).mean(axis=1)
    # behind: the faces from the lee face on (the face at i_lee is the cube's own, 0); in front: from the
    # windward face's cell upstream (face i_front is the cube's; the floor flow at half a cell out first)
    x_r = reattachment(floor, i_lee, h)
    x_f = crossing(floor[:i_front][::-1], h)
    x_f = x_f + 0.5 * h / H if x_f > 0 else 0.0
    out = {"n_per_h": n_per_h, "turbulence": turbulence, "cells": [int(c) for c in sc.domain.cells], "seconds": seconds,
           "wall_s": time.perf_counter() - t0, "X_R": x_r, "x_F": x_f, "reverse_in_front": bool(floor[i_front - 1] < 0),
           "floor_u": floor.tolist(), "approach_profile": profile.tolist(), "h": h}
    say(f"layer cube {n_per_h}/H, {turbulence}: X_R {x_r:.2f} H, x_F {x_f:.2f} H ({out['wall_s']:.0f} s)")
    return out


def markdown(out) -> str:
    lines = [f"The surface-mounted cube in the boundary-layer wind ({out['machine']}; "
             "`python -m taichi_snow.bench.layer_cube`): periodic, the wall function and the eddies on, "
             f"MacCormack, {out['rows'][0]['seconds']:.0f} H/U, the second half averaged.", "",
             "| cells per H | eddies | cells | X_R / H | published | x_F / H (horseshoe) | published | reverse flow in front | wall s | run |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in out["rows"]:
        lines.append(f"| {r['n_per_h']} | {r.get('turbulence', 'smagorinsky')} | {' x '.join(map(str, r['cells']))} | {r['X_R']:.2f} | {PUBLISHED['X_R']} | "
                     f"{r['x_F']:.2f} | {PUBLISHED['x_F']} | {'yes' if r['reverse_in_front'] else 'no'} | {r['wall_s']:.0f} | "
                     f"{r.get('run', out['machine'])} |")
    lines += ["", f"Published: {CITATION}."]
    return "\n".join(lines) + "\n"


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m taichi_snow.bench.layer_cube", description=__doc__.split("\n")[0])
    p.add_argument("--n", type=int, action="append", help="cells per H (repeatable; default 4 and 8)")
    p.add_argument("--seconds", type=float, default=SECONDS)
    p.add_argument("--turbulence", action="append", choices=("smagorinsky", "mixing_length"),
                   help="the eddies (repeatable; default both)")
    p.add_argument("--json", default="docs/results/layer_cube.json")
    p.add_argument("--md", default="docs/results/layer_cube.md")
    p.add_argument("--keep", metavar="OLD.json", help="keep the rows of earlier results that this run does not redo")
    p.add_argument("--label", default="", help="said beside this run's rows (e.g. the commit)")
    a = p.parse_args(argv)
    from .. import runtime
    runtime.ensure("cpu")
    rows = [dict(run_one(n, a.seconds, turbulence=t), run=f"{machine()}, {a.label}" if a.label else machine())
            for n in (a.n or RESOLUTIONS) for t in (a.turbulence or ("mixing_length", "smagorinsky"))]
    if a.keep:                       # the earlier results' other rows, as they were run
        new = {(r["n_per_h"], r["turbulence"]) for r in rows}
        old = json.loads(Path(a.keep).read_text())
        rows = [dict(r, run=r.get("run", old["machine"])) for r in old["rows"]
                if (r["n_per_h"], r.get("turbulence", "smagorinsky")) not in new] + rows
        rows.sort(key=lambda r: (r["n_per_h"], r.get("turbulence", "smagorinsky") != "mixing_length"))
    out = {"machine": machine(), "rows": rows, "published": PUBLISHED, "citation": CITATION}
    print(write_outputs(out, markdown(out), a.json, a.md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
