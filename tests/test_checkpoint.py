"""Checkpoints: 100 steps, save, load in a fresh process, 100 more == 200 steps straight, bytes equal.

The run holds sorts (every SORT_EVERY steps) and respawns on both sides of the save, and a wind
strength, a dt and a b changed live before it.
"""
import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT
from taichi_snow import Scene, Simulation

SCENE = {
    "name": "checkpoint", "seed": 5, "time": {"integrator": "stable"},
    "snow": {"count": 1500, "reaction": 0.2},
    "wind": [{"type": "global", "velocity": [-4, 0, 0], "relax": 1.0, "fraction": 0.2},
             {"type": "local", "sphere": {"center": [26, 14, 26], "radius": 8}, "force": [0, 0, 1.0],
              "gust": {"period": 4.0, "amplitude": 0.5}}],
    "buildings": [{"box": {"min": [24, 0, 16], "max": [28, 20, 36]}}],
    "movers": [{"path": [[2, 10, 6], [50, 14, 6], [50, 14, 46]], "speed": 6.0, "loop": True, "radius": 4.0}],
}

COMMON = r"""
import hashlib, json, sys
import numpy as np
from taichi_snow import Scene, Simulation

def digest(sim):
    snap = sim.snapshot()
    h = hashlib.sha256()
    for k in sorted(snap):
        h.update(np.ascontiguousarray(snap[k]).tobytes())
    return {"hash": h.hexdigest(), "respawned": sim.snow.respawned.to_numpy().tolist(), "t": sim.t,
            "steps": sim.steps_done, "substeps": sim.substeps_taken, "stats": sim.stats()}

def live_changes(sim):       # what sliders do, before the save
    sim.step(40)
    sim.set_wind(1.7, 25.0)
    sim.step(30)
    sim.dt = 0.03
    sim.snow.b[None] = 1.3 * float(sim.snow.b[None])
    sim.step(30)
"""

SAVE = COMMON + r"""
import taichi as ti
from taichi_snow import runtime
scene = Scene.from_dict(json.loads(sys.argv[1]))
out = {}
with Simulation(scene) as sim:                   # 200 steps straight
    live_changes(sim)
    sim.step(100)
    out["straight"] = digest(sim)
ti.reset()                 # a fresh runtime: the same ids, so the same kernels, loaded from the offline cache
runtime._current = None
runtime.ensure("cpu", "f32")
with Simulation(scene) as sim:                   # 100 steps, a save, and on in the same process
    live_changes(sim)
    out["at_save"] = digest(sim)
    sim.save(sys.argv[2])
    sim.step(100)
    out["continued"] = digest(sim)
print(json.dumps(out))
"""

LOAD = COMMON + r"""
sim = Simulation.load(sys.argv[1])
out = {"loaded": digest(sim)}
sim.step(100)
out["resumed"] = digest(sim)
print(json.dumps(out))
"""


def run(script, *args):
    r = subprocess.run([sys.executable, "-c", script, *args], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("model", ["particles", "grid"])
def test_save_load_in_a_fresh_process_continues_bit_for_bit(tmp_path, model):
    path = tmp_path / "state.npz"
    a = run(SAVE, json.dumps({**SCENE, "air": {"model": model}}), str(path))
    b = run(LOAD, str(path))
    # the save changed nothing, and the load took back exactly the saved state
    assert a["continued"]["hash"] == a["straight"]["hash"]
    assert b["loaded"]["hash"] == a["at_save"]["hash"]
    for k in ("t", "steps", "substeps", "respawned"):
        assert b["loaded"][k] == a["at_save"][k], k
    # and 100 more steps in the fresh process give the bytes of 200 steps straight
    assert b["resumed"]["hash"] == a["straight"]["hash"]
    assert b["resumed"]["respawned"] == a["straight"]["respawned"]
    assert b["resumed"]["t"] == a["straight"]["t"]
    # respawns (ground and collision) fell on both sides of the save; sorts did (every 16 steps)
    before, after = np.array(a["at_save"]["respawned"][:2]), np.array(b["resumed"]["respawned"][:2])   # (none left: closed)
    assert np.all(before > 0) and np.all(after > before)
    st = b["resumed"]["stats"]
    assert st["steps"] == 200 and st["dt"] == 0.03
    assert st["sim_time_s"] == pytest.approx(70 / 24 + 130 * 0.03, rel=1e-9)


def test_load_rejects_a_file_that_is_not_a_checkpoint(tmp_path):
    path = tmp_path / "snap.npz"
    np.savez(path, air_pos=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="not a taichi-snow checkpoint"):
        Simulation.load(path)


def test_checkpoint_keeps_the_scene_and_the_live_settings(tmp_path):
    scene = Scene.from_dict(SCENE)
    with Simulation(scene) as sim:
        sim.step(3)
        sim.set_wind(0.5, 90.0)
        sim.air.alpha[None] = 3.5
        sim.snow.alpha_b[None] = 0.125
        sim.substeps = 2
        sim.save(tmp_path / "c.npz")
        want = sim.snapshot()
    with Simulation.load(tmp_path / "c.npz") as back:
        assert back.scene == scene
        assert (back.wind_strength, back.wind_turn, back.substeps) == (0.5, 90.0, 2)
        assert float(back.wind.strength[None]) == 0.5
        assert float(back.air.alpha[None]) == 3.5 and float(back.snow.alpha_b[None]) == 0.125
        got = back.snapshot()
        for k in want:
            assert np.array_equal(got[k], want[k]), k


def test_a_checkpoint_between_two_eddy_updates_continues_bit_for_bit(tmp_path):
    """Under a boundary-layer wind nu_t is made every EDDIES_EVERY-th substep and the flakes walk
    every WALK_EVERY-th: a save after an odd substep carries nu_t, so the load continues the bytes."""
    from taichi_snow.grid.turbulence import EDDIES_EVERY, WALK_EVERY
    assert EDDIES_EVERY == WALK_EVERY == 2
    scene = Scene.from_dict({
        "name": "layer checkpoint", "seed": 3, "domain": {"cells": [10, 6, 8], "spacing": 4.0},
        "air": {"model": "grid"}, "snow": {"count": 2000},
        "wind": [{"type": "boundary_layer", "speed": 5.0, "height": 10.0, "roughness": 0.03}],
        "buildings": [{"box": {"min": [12, 0, 12], "max": [20, 8, 20]}}]})
    with Simulation(scene) as sim:
        sim.step(7)
        assert sim.substeps_taken % 2 == 1 and np.abs(sim.air.eddies.nu.to_numpy()).max() > 0
        sim.save(tmp_path / "c.npz")
        sim.step(5)
        want = sim.snapshot()
    with Simulation.load(tmp_path / "c.npz") as back:
        back.step(5)
        got = back.snapshot()
    for k in want:
        assert np.array_equal(got[k], want[k]), k
