"""Steps/s of the seed scene (building.yaml) at an earlier commit and at the working tree, in ONE
process, repeats alternated, so drifts of a shared machine fall on both alike.

    python docs/results/watchdog_ab.py [BEFORE_REV] [THREADS]      (default before: 022fcbe, the commit
                                                             before the watchdog became a device flag)

The earlier package is exported with `git archive` into a temporary folder as `taichi_snow_old`
(it imports itself relatively, so the rename is enough) and shares this process's Taichi runtime.
"""
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]      # the repository (this file is docs/results/)
BEFORE = sys.argv[1] if len(sys.argv) > 1 else "022fcbe"
THREADS = int(sys.argv[2]) if len(sys.argv) > 2 else None
STEPS, REPEATS, WARM = 400, 7, 48

tmp = Path(tempfile.mkdtemp(prefix="taichi-snow-ab-"))
archive = subprocess.run(["git", "-C", str(ROOT), "archive", BEFORE, "taichi_snow"], check=True, capture_output=True)
subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive.stdout, check=True)
(tmp / "taichi_snow").rename(tmp / "taichi_snow_old")
sys.path.insert(0, str(tmp))
sys.path.insert(0, str(ROOT))

import taichi as ti  # noqa: E402
from taichi_snow import Scene, Simulation, data, runtime  # noqa: E402
from taichi_snow_old import runtime as old_runtime  # noqa: E402
from taichi_snow_old.simulation import Simulation as OldSimulation  # noqa: E402

runtime.ensure("cpu", "f32", threads=THREADS)
old_runtime._current = ("cpu", "f32")          # one Taichi runtime for both packages
print(f"before = {BEFORE}, after = working tree, threads {runtime.threads()}")
for integrator in ("paper", "stable"):
    scene = Scene.load(data.scene_path("building")).replace(
        **{"time.integrator": integrator})
    sims = {"before (host read every step)": OldSimulation(scene),
            "before, no watchdog": OldSimulation(scene, watchdog_every=0),
            "after (device flag, read every 16)": Simulation(scene),
            "after, no watchdog": Simulation(scene, watchdog_every=0)}
    for s in sims.values():
        s.step(WARM)
    wall = {k: [] for k in sims}
    cpu = {k: [] for k in sims}
    for _ in range(REPEATS):
        for k, s in sims.items():
            ti.sync()
            t0, c0 = time.perf_counter(), time.process_time()
            s.step(STEPS)
            ti.sync()
            wall[k].append(STEPS / (time.perf_counter() - t0))
            cpu[k].append(1e3 * (time.process_time() - c0) / STEPS)
    for k in sims:
        print(f"{integrator:6s} {k:36s} {statistics.median(wall[k]):6.0f} steps/s, "
              f"cpu {statistics.median(cpu[k]):.3f} ms/step (median of {REPEATS} x {STEPS})", flush=True)
