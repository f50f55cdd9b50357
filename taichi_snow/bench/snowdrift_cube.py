"""`python -m taichi_snow.bench.snowdrift_cube`: the snowdrift round a 1 m cube, after the field test
in Sapporo (Oikawa et al.) and its CFD reproduction (Tominaga et al. 2011), through a scene.

The setup is Tominaga's: H = 1 m, a boundary-layer wind of 3 m/s at 1 m over z0 = 2e-4 m, the erosion
threshold u*t = 0.15 m/s, the erosion coefficient A = 7e-4, settled snow of 150 kg/m^3, a 24 h storm
(here accelerated into one simulated minute). The domain: periodic, 12 H along the wind (the cube's
windward face 4 H from the start), 3 H high, 8 H across; 8 cells per H; 400 000 flakes of physical
snowfall at 0.5 m/s (snowFoam's fall speed). u* in the open is 0.96 of u*t, as in the field.

Written: docs/results/snowdrift_cube.json (the zones, drift_pattern.py), the h/h0 map
screenshots/snowdrift_cube_map.png and a Markdown table beside the field's pattern.
"""
import argparse
import time

from .timing import machine, write_outputs

H = 1.0
FIELD = {"windward": "the deepest drift", "corners": "eroded", "sides": "eroded",
         "beyond the sides": "drifts (second deepest)", "lee": "a drift (third)"}
CITATION = ("Oikawa, Tomabechi & Ishihara 1999 (the field test, Sapporo); Tominaga, Okaze & Mochida 2011, "
            "Build. Environ. 46:899 (the CFD setup)")


def scene(n_per_h=8, count=400_000, hours=24.0, seconds=60.0):
    from ..scene import Scene
    h = H / n_per_h
    return Scene.from_dict({
        "name": "snowdrift_cube", "seed": 21,
        "domain": {"cells": [12, 3, 8], "spacing": H},
        "time": {"dt": 0.25 * h / 3.0},
        "air": {"model": "grid", "cell": h, "advection": "maccormack"},
        "snow": {"count": count, "fall_speed": 0.5},
        "wind": [{"type": "boundary_layer", "speed": 3.0, "height": H, "roughness": 2e-4}],
        "buildings": [{"box": {"min": [4 * H, 0, 3.5 * H], "max": [5 * H, H, 4.5 * H]}}],
        "cover": {"cell": h, "rate": 3.0, "accelerate": hours * 3600.0 / seconds, "density": 150.0,
                  "erosion": {"friction_threshold": 0.15, "rate": 7e-4}}})


def run(seconds=60.0, n_per_h=8, count=400_000, map_path="screenshots/snowdrift_cube_map.png", say=print):
    from ..bench.drift_pattern import pattern
    from ..cover import maps
    from ..simulation import Simulation
    sc = scene(n_per_h, count, seconds=seconds)
    t0 = time.perf_counter()
    with Simulation(sc) as sim:
        steps = int(round(seconds / sim.dt))
        sim.step(steps)
        snap = sim.snapshot()
        stats = sim.stats()
        if map_path:
            maps.plot_depth(map_path, snap, sc, sim.cover.open)
    p = pattern(sc, snap["cover_depth"])
    p.update({"steps": steps, "wall_s": time.perf_counter() - t0, "n_per_h": n_per_h, "count": count,
              "settled": stats["snow_deposited"], "columns": int(snap["cover_depth"].size)})
    say(f"snowdrift cube: h0 {p['h0_m'] * 100:.1f} cm, {p['wall_s']:.0f} s")
    return p


def markdown(p) -> str:
    lines = [f"The snowdrift cube ({p['machine']}; `python -m taichi_snow.bench.snowdrift_cube`): H = 1 m, "
             f"{p['n_per_h']} cells per H, {p['count']} flakes ({p['settled'] / p['columns']:.0f} settled per "
             f"column), h0 = {p['h0_m'] * 100:.1f} cm, the open ground's scatter {p['open_scatter']:.2f} h0.", "",
             "| zone | h/h0 (mean) | least | most | the field |", "|---|---|---|---|---|"]
    for name, z in p["zones"].items():
        lines.append(f"| {name} | {z['mean']:.2f} | {z['min']:.2f} | {z['max']:.2f} | {FIELD.get(name, '-')} |")
    lines += ["", f"Field and setup: {CITATION}."]
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m taichi_snow.bench.snowdrift_cube", description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--n", type=int, default=8, help="cells per H")
    ap.add_argument("--count", type=int, default=400_000)
    ap.add_argument("--json", default="docs/results/snowdrift_cube.json")
    ap.add_argument("--md", default="docs/results/snowdrift_cube.md")
    ap.add_argument("--map", default="screenshots/snowdrift_cube_map.png")
    a = ap.parse_args(argv)
    from .. import runtime
    runtime.ensure("cpu")
    p = run(a.seconds, a.n, a.count, a.map)
    p["machine"] = machine()
    print(write_outputs(p, markdown(p), a.json, a.md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
