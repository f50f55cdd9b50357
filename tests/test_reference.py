"""One Taichi `paper` step in f64 equals the NumPy/SciPy reference step to 1e-6 relative.

The step compared is step 33, which begins with a counting sort of the flakes (every 16 steps),
so the sort is checked to change nothing but the order in memory.

It runs in a subprocess, because f64 needs its own ti.init and this session is f32.
"""
import json
import subprocess
import sys

import pytest

from conftest import ROOT

SCRIPT = r"""
import json, sys
import numpy as np
from taichi_snow import Scene, Simulation, reference
scene = Scene.from_dict(json.loads(sys.argv[1]))
sim = Simulation(scene, precision="f64")
sim.step(int(sys.argv[2]))
before = sim.snapshot()
want, respawned = reference.paper_step(scene, sim.layout, before, sim.t)
sim.step(1)
got = sim.snapshot()
keep = ~respawned
err = {}
for k in ("air_pos", "air_vel", "air_force", "snow_pos", "snow_vel"):
    a, b = got[k], want[k]
    if k.startswith("snow"):
        a, b = a[keep], b[keep]
    d = np.abs(a - b)
    if k.endswith("pos"):      # wrapped coordinates: compare through the periodic faces
        size = scene.domain.size
        d = np.minimum(d, np.abs(size - d))
    err[k] = float(d.max() / max(np.abs(b).max(), 1e-12)) if len(b) else 0.0
err["respawned"] = int(respawned.sum())
err["moved"] = float(np.abs(got["snow_pos"] - before["snow_pos"]).max())
print(json.dumps(err))
"""

SCENES = {
    "building with wind and reaction": {
        "name": "ref", "seed": 3, "time": {"integrator": "paper"}, "snow": {"count": 400, "reaction": 0.2},
        "wind": [{"type": "global", "velocity": [-4, 0, 0], "relax": 1.0, "fraction": 0.3},
                 {"type": "local", "box": {"min": [10, 4, 10], "max": [30, 20, 30]}, "force": [0, 0, 2],
                  "gust": {"period": 3.0, "amplitude": 0.5}}],
        "buildings": [{"box": {"min": [24, 0, 16], "max": [28, 20, 36]}}]},
    "mover, viscosity, walls": {
        "name": "ref2", "seed": 4, "time": {"integrator": "paper"}, "domain": {"sides": "walls"}, "air": {"viscosity": 1.5},
        "snow": {"count": 300}, "movers": [{"path": [[6, 12, 8], [46, 12, 40]], "speed": 6.0, "radius": 4.0}]},
}


@pytest.mark.parametrize("name", sorted(SCENES))
def test_taichi_f64_step_matches_numpy_reference(name):
    r = subprocess.run([sys.executable, "-c", SCRIPT, json.dumps(SCENES[name]), "32"], cwd=ROOT,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    err = json.loads(r.stdout.strip().splitlines()[-1])
    assert err["moved"] > 1e-3                      # something happened in the step
    for k in ("air_pos", "air_vel", "air_force", "snow_pos", "snow_vel"):
        assert err[k] < 1e-6, (k, err)
