"""Numerical stability at the extremes (issue: speed/accuracy trade).

`stable` must stay finite, inside the domain, and keep its counts in every case; `paper` must be
finite or raise SimulationDiverged, never return NaN silently.
"""
import copy

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taichi_snow import Scene, Simulation
from taichi_snow.watchdog import SimulationDiverged

BASE = {
    "name": "extreme", "seed": 5,
    "snow": {"count": 300},
    "wind": [{"type": "global", "velocity": [-4, 0, 0], "relax": 1.0, "fraction": 0.3}],
    "buildings": [{"box": {"min": [24, 0, 16], "max": [28, 20, 36]}}],
    "movers": [{"path": [[0, 12, 8], [52, 12, 8]], "speed": 8.0}],
}


def scene(**changes):
    d = copy.deepcopy(BASE)
    for dotted, v in changes.items():
        sec, _, key = dotted.partition(".")
        if key:
            d.setdefault(sec, {})[key] = v
        else:
            d[sec] = v
    return d


CASES = {
    "dt=1e-4": (scene(**{"time.dt": 1e-4}), 20, None),
    "dt=1/24": (scene(**{"time.dt": 1 / 24}), 10, None),
    "dt=0.25": (scene(**{"time.dt": 0.25}), 4, None),
    "dt=2.0": (scene(**{"time.dt": 2.0}), 2, None),
    "alpha=0": (scene(**{"air.repulsion": 0.0}), 10, None),
    "alpha=2000": (scene(**{"air.repulsion": 2000.0}), 3, None),
    "b=0": (scene(snow={"count": 300, "drag": 0.0}), 10, None),
    "b=9368": (scene(snow={"count": 300, "drag": 9368.0}), 10, None),
    "wind x100": (scene(wind=[{"type": "global", "force": [-200, 0, 0], "fraction": 0.3}]), 4, None),
    "two air at one point": (scene(), 4, "coincide"),
    "0 snow": (scene(snow={"count": 0}), 10, None),
    "1 air particle": ({"name": "one", "domain": {"cells": [1, 1, 1], "fixed_layers": []}, "snow": {"count": 20}}, 10, None),
    "no free air": ({"name": "fixed", "domain": {"cells": [13, 2, 13]}, "snow": {"count": 100}}, 10, None),
    "spawn inside a building": (scene(snow={"count": 100, "spawn": {"min": [25, 2, 20], "max": [27, 18, 30]}}), 6, None),
    "building over the whole floor": (scene(buildings=[{"box": {"min": [0, 0, 0], "max": [52, 8, 52]}}]), 10, None),
    "domain one cell thick": (scene(domain={"cells": [13, 8, 1]}, buildings=[],
                                    movers=[{"path": [[0, 12, 2], [52, 12, 2]], "speed": 8.0}]), 10, None),
    "large domain, few particles": ({"name": "big", "domain": {"cells": [6, 4, 6], "spacing": 60.0},
                                     "snow": {"count": 5}}, 10, None),
}


def run_case(spec, steps, special, integrator):
    d = copy.deepcopy(spec)
    d.setdefault("time", {})["integrator"] = integrator
    sc = Scene.from_dict(d)
    sim = Simulation(sc)
    before = sim.snapshot()
    if special == "coincide":
        snap = sim.snapshot()
        free = np.flatnonzero(snap["air_kind"] == 0)
        snap["air_pos"][free[1]] = snap["air_pos"][free[0]]
        sim.restore(snap)
    sim.step(steps)
    return sc, sim, before


def assert_sound(sc, sim, before):
    after = sim.snapshot()
    st_ = sim.stats()
    assert st_["finite"]
    for name in ("air_pos", "air_vel", "snow_pos", "snow_vel"):
        assert after[name].shape == before[name].shape and np.isfinite(after[name]).all()
    assert np.array_equal(after["air_kind"], before["air_kind"])
    size = sc.domain.size
    for p in (after["air_pos"], after["snow_pos"]):
        assert np.all(p >= 0) and np.all(p <= size + 1e-4)
    assert st_["snow_respawned_ground"] >= 0 and st_["snow_respawned_collision"] >= 0


@pytest.mark.parametrize("case", sorted(CASES))
def test_stable_survives(case):
    spec, steps, special = CASES[case]
    sc, sim, before = run_case(spec, steps, special, "stable")
    assert_sound(sc, sim, before)


@pytest.mark.parametrize("case", sorted(CASES))
def test_paper_is_finite_or_raises(case):
    spec, steps, special = CASES[case]
    try:
        sc, sim, before = run_case(spec, steps, special, "paper")
    except SimulationDiverged as e:
        assert e.quantity and e.kind and e.index >= 0
        return
    assert sim.stats()["finite"]


def test_injected_nan_is_caught_despite_fast_math():
    sim = Simulation(Scene.from_dict(scene()))
    snap = sim.snapshot()
    snap["snow_vel"][17, 1] = np.nan
    sim.restore(snap)
    with pytest.raises(SimulationDiverged) as e:
        sim.watchdog.check()
    assert (e.value.kind, e.value.index, e.value.quantity) == ("snow", 17, "velocity")
    snap = sim.snapshot()
    snap["snow_vel"][17, 1] = 0.0
    snap["air_pos"][3, 0] = np.inf
    sim.restore(snap)
    with pytest.raises(SimulationDiverged) as e:
        sim.watchdog.check()
    assert e.value.index == 3 and e.value.quantity == "position"


def test_fast_mover_does_not_tunnel_through_snow():
    """A mover crossing more than r_e per step still collides with the snow on its path."""
    d = scene(**{"time.integrator": "stable"}, buildings=[], wind=[],
              movers=[{"path": [[0, 16, 26], [52, 16, 26]], "speed": 400.0, "loop": False}])
    d["snow"] = {"count": 40, "drag": 0.0}
    sim = Simulation(Scene.from_dict(d))
    r_e = sim.scene.air.reach * sim.scene.domain.spacing
    assert 400.0 * sim.dt > r_e
    snap = sim.snapshot()
    snap["snow_pos"] = np.stack([np.linspace(5, 47, 40), np.full(40, 16.0), np.full(40, 26.0)], axis=1)
    snap["snow_vel"][:] = 0.0
    sim.restore(snap)
    sim.step(4)                                    # 400 m/s x 4/24 s: the whole path
    assert sim.stats()["snow_respawned_collision"] >= 38


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dt=st.floats(1e-3, 1.0), alpha=st.floats(0.0, 200.0), fall=st.floats(0.05, 20.0),
       force=st.floats(-100.0, 100.0), reaction=st.floats(0.0, 2.0), integrator=st.sampled_from(["paper", "stable"]))
def test_fuzzed_parameters(dt, alpha, fall, force, reaction, integrator):
    d = scene(**{"time.dt": dt, "air.repulsion": alpha})
    d["snow"] = {"count": 100, "fall_speed": fall, "reaction": reaction}
    d["wind"] = [{"type": "global", "force": [force, 0, 0], "fraction": 0.5}]
    try:
        sc, sim, before = run_case(d, 3, None, integrator)
    except SimulationDiverged:
        assert integrator == "paper"
        return
    assert_sound(sc, sim, before)
