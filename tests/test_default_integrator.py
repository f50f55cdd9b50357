"""The default integrator on a plausible scene that the seed's explicit step cannot run (a closed box,
snow spawned near the centre, a strong reaction, nothing else set)."""
import pytest

from taichi_snow import Scene, Simulation
from taichi_snow.watchdog import SimulationDiverged

BOX = {"name": "closed box", "domain": {"sides": "walls"},
       "snow": {"reaction": 0.5, "initial": "spawn", "spawn": {"min": [20, 12, 20], "max": [32, 20, 32]}}}


def test_the_default_runs_a_strong_reaction_in_a_closed_box_that_paper_cannot():
    scene = Scene.from_dict(BOX)
    assert scene.time.integrator == "stable"
    with Simulation(scene) as sim:
        sim.step(96)                                   # 4 s, past where paper has already failed
        st = sim.stats()
    assert st["finite"] and st["sim_time_s"] == pytest.approx(4.0, rel=1e-3)
    assert st["air_max_speed"] < 20.0                  # nothing absurd, though the reaction is strong
    with Simulation(scene.replace(**{"time.integrator": "paper"})) as sim:
        with pytest.raises(SimulationDiverged) as e:
            sim.step(96)
    assert e.value.step <= 24                          # within 1 s of simulated time (step 4 here)
