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


def test_the_grid_default_runs_it_too_the_exchange_exact_for_the_heavy_snow():
    """On the grid the exchange between a flake and its air is integrated exactly for the snow's local
    mass (Snow.exchange): with the air's explicit response to each flake's exact drag, this box drove
    the air to 40-65 m/s (measured); exact, it stays under 20, as on the particle air."""
    scene = Scene.from_dict({**BOX, "air": {"model": "grid"}})
    with Simulation(scene) as sim:
        sim.step(1)
        assert sim.air.exchanges and sim.air.loading.to_numpy().max() > 10.0    # snow 10x the air's mass
        assert sim.air.needs_sort()                    # heavy: the loading follows the snow every step
        sim.step(95)
        st = sim.stats()
    assert st["finite"] and st["sim_time_s"] == pytest.approx(4.0, rel=1e-3)
    assert st["air_max_speed"] < 20.0
