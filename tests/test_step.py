"""The step written once: the fused and the profiled path agree bit for bit, a run is reproducible,
the same bytes come out on 1, 2 and 8 threads (and any core count), and stats follow live changes."""
import hashlib
import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, fresh_taichi
from taichi_snow import Scene, Simulation, limits
from taichi_snow.physics import scene_sigma
from taichi_snow.snow import SORT_EVERY

EVERYTHING = {   # every phase of the table: wind, gusts, movers, walls, viscosity, buildings, reaction
    "name": "every phase", "seed": 11, "time": {"integrator": "paper"},
    "domain": {"sides": "walls"}, "air": {"viscosity": 1.0},
    "snow": {"count": 2000, "reaction": 0.2},
    "wind": [{"type": "global", "velocity": [-3, 0, 0], "relax": 1.0, "fraction": 0.3},
             {"type": "local", "box": {"min": [10, 4, 10], "max": [30, 20, 30]}, "force": [0, 0, 2],
              "gust": {"period": 3.0, "amplitude": 0.5}}],
    "buildings": [{"box": {"min": [24, 0, 16], "max": [28, 20, 36]}}],
    "movers": [{"path": [[6, 12, 8], [46, 12, 40]], "speed": 6.0, "radius": 4.0}],
}


def digest(snap) -> str:
    h = hashlib.sha256()
    for k in sorted(snap):
        h.update(k.encode())
        h.update(np.ascontiguousarray(snap[k]).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("integrator", ["paper", "stable"])
def test_profiled_run_equals_fused_run_bit_for_bit(integrator):
    scene = Scene.from_dict(EVERYTHING).replace(**{"time.integrator": integrator})
    out = []
    for profiled in (False, True):
        fresh_taichi()       # the kernels both paths share (sort, watchdog, readouts) compile once
        with Simulation(scene) as sim:
            names = [p.name for p in sim.phases]
            assert names == ["forcing", "movers", "bin r*", "repulsion", "correct", "bin r", "snow", "reaction",
                             "watchdog"]
            assert all(p.equations for p in sim.phases)
            sim.profile = {} if profiled else None
            sim.step(SORT_EVERY + 4)                    # a sort inside
            if profiled:
                assert {"air", "binning", "snow", "reaction", "watchdog", "sort"} <= set(sim.profile)
                assert all(v > 0 for v in sim.profile.values())
            out.append((digest(sim.snapshot()), sim.t, sim.substeps_taken))
    assert out[0] == out[1]


def test_same_scene_twice_gives_the_same_bytes_and_another_seed_does_not():
    scene = Scene.from_dict(EVERYTHING).replace(**{"time.integrator": "stable"})
    runs = []
    for seed in (11, 11, 12):
        fresh_taichi()       # the same ids each time: the second and third runs load the first's kernels
        with Simulation(scene, seed=seed) as sim:
            sim.step(24)
            runs.append(digest(sim.snapshot()))
    assert runs[0] == runs[1] and runs[0] != runs[2]


THREADS = r"""
import hashlib, json, os, sys
threads, cores = int(sys.argv[1]), int(sys.argv[2])
os.cpu_count = lambda: cores                     # the run must not depend on the machine either
import numpy as np
from taichi_snow import Scene, Simulation, runtime
runtime.ensure("cpu", "f32", threads=threads)
assert runtime.threads() == threads
scene = Scene.from_dict(json.loads(sys.argv[3]))
sim = Simulation(scene)
sim.step(50)                                     # sorts at steps 0, 16, 32 and 48
snap = sim.snapshot()
h = hashlib.sha256()
for k in sorted(snap):
    h.update(np.ascontiguousarray(snap[k]).tobytes())
print(json.dumps({"hash": h.hexdigest(), "chunks": [sim.air.shares.chunks, sim.snow.sums.chunks],
                  "respawned": sim.snow.respawned.to_numpy().tolist()}))
"""


def test_one_two_and_eight_threads_give_the_same_bytes():
    """The per-chunk sums (repulsion partner shares, reaction) are cut into limits.CHUNKS runs
    whatever the machine, so the float sums are added in the same order on any thread count."""
    scene = json.loads(json.dumps(EVERYTHING))
    scene["time"]["integrator"] = "stable"
    scene["snow"]["count"] = 4000
    outs = []
    for threads, cores in ((1, 1), (2, 2), (8, 32)):
        r = subprocess.run([sys.executable, "-c", THREADS, str(threads), str(cores), json.dumps(scene)],
                           cwd=ROOT, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr[-3000:]
        outs.append(json.loads(r.stdout.strip().splitlines()[-1]))
    assert all(o["chunks"] == [limits.CHUNKS, limits.CHUNKS] for o in outs)   # the chunked path ran
    assert outs[0]["respawned"][0] > 0 and outs[0]["respawned"][1] > 0
    assert outs[0]["hash"] == outs[1]["hash"] == outs[2]["hash"]


def test_stats_follow_live_dt_and_b():
    """sim_time_s is the time actually simulated and drag_b the live b, after sliders move."""
    scene = Scene.from_dict({"name": "live", "time": {"dt": 0.04, "integrator": "paper"},
                             "air": {"model": "none", "jitter": 0.0}, "snow": {"count": 50, "fall_speed": 1.0}})
    with Simulation(scene) as sim:
        sim.step(10)
        sim.dt = 0.01
        sim.snow.b[None] = 2.0 * float(sim.snow.b[None])
        sim.step(30)
        st = sim.stats()
        assert st["sim_time_s"] == pytest.approx(10 * 0.04 + 30 * 0.01, rel=1e-12)
        assert st["steps"] == 40 and st["dt"] == 0.01
        b0 = 9.81 / (1.0 * scene_sigma(scene))
        assert st["drag_b"] == pytest.approx(2.0 * b0, rel=1e-6)
        # the snow did feel the new b: with jitter 0 it falls at the new still-air speed
        assert -st["snow_mean_velocity"][1] == pytest.approx(9.81 / (st["drag_b"] * scene_sigma(scene)), rel=5e-3)


GRID_EVERYTHING = {**EVERYTHING, "name": "every grid phase",
                   "air": {"model": "grid", "cell": 4.0, "advection": "maccormack", "kinematic_viscosity": 0.5}}

GRID_THREADS = r"""
import hashlib, json, os, sys
threads, cores = int(sys.argv[1]), int(sys.argv[2])
os.cpu_count = lambda: cores
import numpy as np
from taichi_snow import Scene, Simulation, runtime
runtime.ensure("cpu", "f32", threads=threads)
sim = Simulation(Scene.from_dict(json.loads(sys.argv[3])))
sim.step(40)
snap = sim.snapshot()
h = hashlib.sha256()
for k in sorted(snap):
    h.update(np.ascontiguousarray(snap[k]).tobytes())
print(json.dumps({"hash": h.hexdigest(), "respawned": sim.snow.respawned.to_numpy().tolist(),
                  "iterations": sim.stats()["pressure_iterations"]}))
"""


@pytest.mark.slow   # two grid Simulations with every option compiled in: ~2 min
@pytest.mark.parametrize("integrator", ["stable"])
def test_grid_profiled_run_equals_fused_run_bit_for_bit(integrator):
    """The grid's table holds a host phase (the pressure solve) between fused device runs; the
    profiled path launches every phase alone and must give the same bytes."""
    scene = Scene.from_dict(GRID_EVERYTHING).replace(**{"time.integrator": integrator})
    out = []
    for profiled in (False, True):
        fresh_taichi()       # the pressure solve's kernels (a host phase on both paths) compile once
        with Simulation(scene) as sim:
            assert any(p.host for p in sim.phases) and not any(p.name.startswith("bin") for p in sim.phases)
            assert all(p.equations for p in sim.phases)
            sim.profile = {} if profiled else None
            sim.step(SORT_EVERY + 4)
            if profiled:
                assert {"air", "snow", "reaction", "watchdog"} <= set(sim.profile)
            out.append((digest(sim.snapshot()), sim.t, sim.substeps_taken))
            st = sim.stats()
            assert st["air_model"] == "grid" and st["grid_cells"] == [13, 8, 13]
            assert st["divergence_max"] <= scene.air.tolerance and st["pressure_iterations"] >= 1
    assert out[0] == out[1]


@pytest.mark.slow   # two child processes compiling a grid Simulation: ~2 min
def test_grid_one_and_eight_threads_give_the_same_bytes():
    scene = json.loads(json.dumps(GRID_EVERYTHING))
    scene["time"]["integrator"] = "stable"
    scene["snow"]["count"] = 4000
    outs = []
    for threads, cores in ((1, 1), (8, 32)):
        r = subprocess.run([sys.executable, "-c", GRID_THREADS, str(threads), str(cores), json.dumps(scene)],
                           cwd=ROOT, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr[-3000:]
        outs.append(json.loads(r.stdout.strip().splitlines()[-1]))
    assert outs[0]["respawned"][0] > 0 and outs[0]["respawned"][1] > 0
    assert outs[0]["hash"] == outs[1]["hash"]
