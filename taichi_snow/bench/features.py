"""`taichi-snow bench features`: what each optional feature costs, on against off.

The base is the calm lattice (no wind, no reaction, no solids); each row adds one feature.
A feature that is off is compiled out, so the base pays nothing for it.
"""
import json
import tempfile
import time
from pathlib import Path

from ..scene import Scene
from ..simulation import Simulation
from .timing import machine, time_steps

BASE = {"name": "base", "seed": 1, "snow": {"reaction": 0.0}}
VARIANTS = [
    ("base (nothing optional)", {}),
    ("+ reaction", {"snow": {"reaction": 0.05}}),
    ("+ building", {"buildings": [{"box": {"min": [24, 0, 16], "max": [28, 20, 36]}}]}),
    ("+ mover", {"movers": [{"path": [[0, 12, 8], [52, 12, 8]], "speed": 8.0}]}),
    ("+ global wind", {"wind": [{"type": "global", "velocity": [-4, 0, 0], "relax": 1.0, "fraction": 0.2}]}),
    ("+ local wind", {"wind": [{"type": "local", "box": {"min": [16, 4, 16], "max": [36, 20, 36]},
                                "velocity": [0, 0, 6], "relax": 4.0}]}),
    ("+ local wind with gusts", {"wind": [{"type": "local", "box": {"min": [16, 4, 16], "max": [36, 20, 36]},
                                           "velocity": [0, 0, 6], "relax": 4.0,
                                           "gust": {"period": 6.0, "amplitude": 0.3}}]}),
    ("+ viscosity", {"air": {"viscosity": 1.0}}),
    ("+ walls", {"domain": {"sides": "walls"}}),
    ("everything", {"snow": {"reaction": 0.05}, "air": {"viscosity": 1.0},
                    "buildings": [{"box": {"min": [24, 0, 16], "max": [28, 20, 36]}}],
                    "movers": [{"path": [[0, 12, 8], [52, 12, 8]], "speed": 8.0}],
                    "wind": [{"type": "global", "velocity": [-4, 0, 0], "relax": 1.0, "fraction": 0.2},
                             {"type": "local", "box": {"min": [16, 4, 16], "max": [36, 20, 36]},
                              "velocity": [0, 0, 6], "relax": 4.0, "gust": {"period": 6.0, "amplitude": 0.3}}]}),
]
# The same base and everything on the grid air (air.model: grid, one cell per lattice cell)
VARIANTS += [("grid air (base on a grid)", {"air": {"model": "grid"}}),
             ("everything on a grid", {**VARIANTS[-1][1], "air": {"model": "grid", "kinematic_viscosity": 0.01}})]
# The snow cover (cover/): its share of the step, with and without erosion, at the seed's size and at 1M
# flakes on the grid air (the target: at most 10 % of the step)
COVER = {"cell": 1.0, "accelerate": 60.0}
EROSION = {**COVER, "erosion": {"threshold": 5.0}}
WINDY = [{"type": "global", "velocity": [-4, 0, 0], "relax": 1.0, "fraction": 0.2}]
VARIANTS += [("+ cover", {"cover": COVER}),
             ("+ global wind, cover with erosion", {"wind": WINDY, "cover": EROSION}),
             ("1M flakes on a grid, global wind", {"air": {"model": "grid"}, "snow": {"count": 1_000_000},
                                                   "wind": WINDY}),
             ("1M flakes on a grid, global wind, cover with erosion", {"air": {"model": "grid"},
                                                                      "snow": {"count": 1_000_000},
                                                                      "wind": WINDY, "cover": EROSION})]
# A building as a mesh against the same block as a box (the target: within 1.2x), on both
# air models; the mesh is the box's own triangles (trimesh), written when the run starts
BLOCK = {"min": [24, 0, 16], "max": [28, 20, 36]}
BLOCK_OBJ = str(Path(tempfile.gettempdir()) / "taichi_snow_bench_block.obj")
VARIANTS += [("+ building as a mesh (the same block)", {"buildings": [{"mesh": BLOCK_OBJ}]}),
             ("grid air, building", {"air": {"model": "grid"}, "buildings": [{"box": BLOCK}]}),
             ("grid air, building as a mesh", {"air": {"model": "grid"}, "buildings": [{"mesh": BLOCK_OBJ}]})]


def write_block():
    from ..geometry.surfaces import box_mesh
    box_mesh(BLOCK["min"], BLOCK["max"]).export(BLOCK_OBJ)


def village_load_seconds(repeats=3) -> float:
    """Seconds to load the village scene (reading and checking its meshes and hills) and to voxelize
    it into the signed distance the snow meets (the median of `repeats`, caches cleared)."""
    import statistics

    from .. import data
    from ..geometry import mesh
    from ..geometry.solids import Solids
    out = []
    for _ in range(repeats):
        mesh._load.cache_clear()
        t0 = time.perf_counter()
        Solids.build(Scene.load(data.scene_path("village")))
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


BIG = 100_000      # flakes: the variants timed in their own round-robin


def run(json_path=None, md_path=None, say=print, repeats=15, steps=40):
    """All variants are built first and timed round-robin (the seed-sized ones among themselves, the
    1M-flake ones among themselves), so slow drifts of the machine's speed fall on every variant
    alike; each gets the median of `repeats` runs of `steps` steps."""
    import statistics
    import time

    import taichi as ti
    write_block()
    load_s = village_load_seconds()
    say(f"features: the village loaded and voxelized in {load_s:.2f} s")
    sims = []
    for name, extra in VARIANTS:
        d = {**BASE, **{k: ({**BASE.get(k, {}), **v} if isinstance(v, dict) else v) for k, v in extra.items()}}
        sim = Simulation(Scene.from_dict(d))
        time_steps(sim, steps=5, repeats=1)          # compile and warm up
        sims.append((name, sim))
    runs = {name: [] for name, _ in sims}
    # the seed-sized variants and the 1M-flake ones each round-robin among themselves: a second of a
    # 1M-flake run between two millisecond runs left them 10-30 % slower and noisier (measured)
    for group in ([s for s in sims if s[1].snow.count < BIG], [s for s in sims if s[1].snow.count >= BIG]):
        for _ in range(repeats):
            for name, sim in group:
                t0 = time.perf_counter()
                sim.step(steps)
                ti.sync()
                runs[name].append(1000 * (time.perf_counter() - t0) / steps)
    rows = []
    for name, sim in sims:
        ms = statistics.median(runs[name])
        rows.append({"variant": name, "ms_per_step": ms, "runs": runs[name], "features": sim.features})
        say(f"features: {name}: {ms:.3f} ms/step")
        sim.close()
    base = rows[0]["ms_per_step"]
    lines = [f"Machine: {machine()}", "", f"| variant | ms/step (median of {repeats}, round-robin among the "
             "seed-sized variants, and among the 1M ones) | vs base | compiled in |",
             "|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['variant']} | {r['ms_per_step']:.3f} | {r['ms_per_step'] / base:.2f}x | "
                     f"{', '.join(r['features'])} |")
    lines += ["", f"The village (scenes/village.yaml: three mesh houses on a heightmap) loads, is checked and is "
              f"voxelized in {load_s:.2f} s (median of 3)."]
    table = "\n".join(lines) + "\n"
    if json_path:
        Path(json_path).write_text(json.dumps({"machine": machine(), "rows": rows, "village_load_s": load_s}, indent=1))
    if md_path:
        Path(md_path).write_text(table)
    return rows, table
