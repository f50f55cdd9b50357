"""`taichi-snow bench trade --cover`: the trade on what users see, the snow cover.

The lee errors of `bench trade` are the air's and the flakes' just behind one block. A user of a cover
scene sees the map of h/h0. So each boundary-layer cover scene (SCENES) is run for STEPS steps at each
of COVER_POINTS (the trade points of the grid air, coarse to fine, and the seed's particle air), from the
same start, and its map is held against the finest run's (the trade's reference point, REFERENCE):

- h/h0 is each run's depth over its own open-ground mean (h0: every column off the buildings'
  footprints), averaged over tiles of TILE x TILE m (the columns whose tile is whole);
- the error is the RMS of the tiles' difference, over the footprint (every tile) and near the buildings
  (the tiles whose centre is within one building height of a box, its roof included);
- the noise floor is the reference against itself on another seed (CHECK_SEED), the same two numbers:
  an error under it is no error that this many landings can show;
- the cost is the median ms/step of the run's chunks of steps (compile apart), on this machine.
"""
import math
import statistics
import time

import numpy as np
import taichi as ti

from .. import data, runtime
from ..presets import BY_ID, REFERENCE, configure
from ..scene import Scene
from ..simulation import Simulation
from .drift_pattern import h_over_h0
from .timing import machine, write_outputs

SCENES = ("drift", "roof_step", "storm")
STEPS = 1440             # the shipped scenes' hour (or storm's six) of snowfall in a simulated minute
TILE = 3.0               # m: the map is compared in tiles of TILE x TILE
CHUNK = 60               # steps per timed chunk
CHECK_SEED = 1           # the reference on the scene's seed + CHECK_SEED: the noise floor
PARTICLES = dict(BY_ID["seed"].knobs, air="particles")     # the fast preset's point on a cover scene
COVER_POINTS = [("seed", "seed: particle air, 4 m", PARTICLES)] + [
    (i, BY_ID[i].label, BY_ID[i].knobs) for i in ("grid_4m_sl", "grid_4m_mc", "grid_2m_sl", "grid_2m_mc")]


def tiles(ratio, cell, tile=TILE):
    """The map (m_x, m_z) averaged over tiles of `tile` m (whole tiles only), and the tiles' centres."""
    k = [max(1, int(round(tile / c))) for c in cell]
    nx, nz = ratio.shape[0] // k[0], ratio.shape[1] // k[1]
    t = ratio[:nx * k[0], :nz * k[1]].reshape(nx, k[0], nz, k[1]).mean(axis=(1, 3))
    cx = (np.arange(nx) + 0.5) * k[0] * cell[0]
    cz = (np.arange(nz) + 0.5) * k[1] * cell[1]
    return t, cx, cz


def near(scene, cx, cz):
    """Tiles whose centre is within one building height of a box (horizontally; on its roof too)."""
    out = np.zeros((len(cx), len(cz)), bool)
    X, Z = np.meshgrid(cx, cz, indexing="ij")
    for lo, hi in scene.boxes():
        h = hi[1] - lo[1]
        d = np.maximum(np.maximum(lo[0] - X, X - hi[0]), np.maximum(lo[2] - Z, Z - hi[2]))
        out |= d <= h
    return out


def map_error(scene, depth, ref_depth):
    """{footprint, near}: the RMS of the tiled h/h0 against the reference's."""
    a, _, cell = h_over_h0(scene, depth)
    b, _, _ = h_over_h0(scene, ref_depth)
    ta, cx, cz = tiles(a, cell)
    tb, _, _ = tiles(b, cell)
    d = ta - tb
    m = near(scene, cx, cz)
    return {"footprint": float(np.sqrt(np.mean(d ** 2))), "near": float(np.sqrt(np.mean(d[m] ** 2)))}


def run_point(scene, knobs, steps=STEPS, chunk=CHUNK):
    """One point's map after `steps` steps, and its cost (median ms/step over chunks, compile apart)."""
    sc = configure(scene, knobs)
    t0 = time.perf_counter()
    with Simulation(sc, precision=knobs.get("precision", "f32")) as sim:
        sim.step(1)
        compile_s = time.perf_counter() - t0
        ms, done = [], 1
        while done < steps:
            n = min(chunk, steps - done)
            t = time.perf_counter()
            sim.step(n)
            ti.sync()
            ms.append(1000.0 * (time.perf_counter() - t) / n)
            done += n
        depth = sim.snapshot()["cover_depth"]
        cells = sim.stats().get("grid_cells")
    return depth, {"ms_per_step": statistics.median(ms), "compile_s": compile_s,
                   "wall_s": time.perf_counter() - t0, "grid_cells": cells}


def run_scene(name, steps=STEPS, say=print, points=None):
    """The scene's rows: the reference, its other seed (the noise floor), and each point."""
    scene = Scene.load(data.scene_path(name))
    rows = []
    say(f"cover trade, {name}: {REFERENCE.label} ...")
    ref_depth, cost = run_point(scene, REFERENCE.knobs, steps)
    rows.append({"id": REFERENCE.id, "name": REFERENCE.label, "knobs": dict(REFERENCE.knobs), **cost})
    todo = [("noise_floor", f"{REFERENCE.label}, seed +{CHECK_SEED}", dict(REFERENCE.knobs, seed=CHECK_SEED))]
    todo += [p for p in COVER_POINTS if points is None or p[0] in points]
    for pid, label, knobs in todo:
        say(f"cover trade, {name}: {label} ...")
        depth, cost = run_point(scene, knobs, steps)
        r = {"id": pid, "name": label, "knobs": dict(knobs), **cost, "error": map_error(scene, depth, ref_depth)}
        say(f"  RMS footprint {r['error']['footprint']:.3f}, near {r['error']['near']:.3f}, "
            f"{r['ms_per_step']:.0f} ms/step ({r['wall_s']:.0f} s)")
        rows.append(r)
    return {"scene": name, "steps": steps, "rows": rows}


def run(json_path=None, md_path=None, scenes=SCENES, steps=STEPS, say=print, points=None):
    """Every scene's rows; the outputs are written again after each scene (a long run keeps what it has)."""
    runtime.ensure("cpu", "f32")
    out = {"machine": machine(), "tile_m": TILE, "reference": REFERENCE.id, "scenes": []}
    for s in scenes:
        out["scenes"].append(run_scene(s, steps, say, points))
        table = write_outputs(out, markdown(out), json_path, md_path)
    return out, table


def _f(x):
    return "-" if x is None or not math.isfinite(x) else f"{x:.2f}"


def markdown(out):
    L = [f"Machine: {out['machine']}", "",
         f"The h/h0 map after each scene's steps, in tiles of {out['tile_m']:g} x {out['tile_m']:g} m, against the "
         "finest run's (RMS of the difference over every tile, and over the tiles within one building height of a "
         "box); the noise floor is the finest run against itself on another seed.", ""]
    for s in out["scenes"]:
        ref = s["rows"][0]
        L += [f"**{s['scene']}** ({s['steps']} steps; the reference {ref['ms_per_step']:.0f} ms/step):", "",
              "| run | RMS, footprint | RMS, near the buildings | ms/step | cost / reference |", "|---|---|---|---|---|"]
        for r in s["rows"][1:]:
            e = r["error"]
            L.append(f"| {r['name']} | {_f(e['footprint'])} | {_f(e['near'])} | {r['ms_per_step']:.0f} | "
                     f"{r['ms_per_step'] / ref['ms_per_step']:.2f} |")
        L.append("")
    return "\n".join(L)


def main(argv=None):
    import argparse
    ap = argparse.ArgumentParser(prog="python -m taichi_snow.bench.cover_trade", description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", default=",".join(SCENES))
    ap.add_argument("--steps", type=int, default=STEPS)
    ap.add_argument("--points", help="a comma-separated subset of " + ",".join(p[0] for p in COVER_POINTS))
    ap.add_argument("--json", default="docs/results/trade_cover.json")
    ap.add_argument("--md", default="docs/results/trade_cover.md")
    a = ap.parse_args(argv)
    print(run(a.json, a.md, a.scenes.split(","), a.steps, points=a.points.split(",") if a.points else None)[1])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
