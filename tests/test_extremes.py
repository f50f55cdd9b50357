"""Numerical stability at the extremes (the speed/accuracy trade's edges).

`stable` must stay finite, inside the domain, and keep its counts in every case; `paper` must be
finite or raise SimulationDiverged, never return NaN silently.
"""
import copy
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import fresh_taichi
from taichi_snow import Scene, SceneError, Simulation
from taichi_snow.physics import GRAVITY, scene_sigma
from taichi_snow.watchdog import SPEED_FLOOR, SimulationDiverged, speed_bound

SCENES = Path(__file__).resolve().parents[1] / "scenes"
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
    # (a spawn box wholly inside a building is a scene error)
    "spawn partly inside a building": (scene(snow={"count": 100, "initial": "spawn",
                                                   "spawn": {"min": [20, 2, 20], "max": [27, 18, 30]}}), 72, None),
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
    fresh_taichi()     # each fuzzed example too: same kernels as the last one unless the scene's shape differs
    sim = Simulation(sc)
    before = sim.snapshot()
    if special == "coincide":
        snap = sim.snapshot()
        free = np.flatnonzero(snap["air_kind"] == 0)
        snap["air_pos"][free[1]] = snap["air_pos"][free[0]]
        sim.restore(snap)
    sim.step(steps)
    return sc, sim, before


# Respawn counts that each case must give exactly (ground, collision), or None where the run
# decides; every case also checks that no flake respawned more often than once a substep.
COUNTS = {
    # the flakes start outside the building (lattice.build moves them); those that respawn
    # inside it (4/7 of the spawn box) after reaching the ground collide at once
    "spawn partly inside a building": lambda sim: (None, None),
    # the building covers the floor: a flake meets it before the ground, always
    "building over the whole floor": lambda sim: (0, None),
    "0 snow": lambda sim: (0, 0),
    # nothing solid in the domain: nothing to collide with
    "1 air particle": lambda sim: (None, 0),
    "large domain, few particles": lambda sim: (None, 0),
}


def assert_sound(sc, sim, before, case=None):
    after = sim.snapshot()
    st_ = sim.stats()
    assert st_["finite"]
    for name in ("air_pos", "air_vel", "snow_pos", "snow_vel"):
        assert after[name].shape == before[name].shape and np.isfinite(after[name]).all()
    assert np.array_equal(after["air_kind"], before["air_kind"])
    size = sc.domain.size
    for p in (after["air_pos"], after["snow_pos"]):
        assert np.all(p >= 0) and np.all(p <= size + 1e-4)
    counts = (st_["snow_respawned_ground"], st_["snow_respawned_collision"])
    assert sum(counts) <= sim.snow.count * sim.substeps_taken
    if case in COUNTS:
        for got, want in zip(counts, COUNTS[case](sim)):
            if want is not None:
                assert got == want, (case, counts)
    if case == "building over the whole floor":
        assert counts[1] > 0
    if case == "spawn partly inside a building":
        assert counts[0] > 0 and counts[1] > 0


@pytest.mark.parametrize("case", sorted(CASES))
def test_stable_survives(case):
    spec, steps, special = CASES[case]
    sc, sim, before = run_case(spec, steps, special, "stable")
    assert_sound(sc, sim, before, case)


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


def test_ground_respawns_are_the_flakes_that_crossed_the_ground():
    """With no air (jitter 0) every flake falls at exactly g / (b sigma); those starting below
    that fall's depth cross y = 0 once (the spawn box is high, so a respawned flake does not reach
    the ground again): the count is known before the run."""
    d = {"name": "count", "seed": 2, "time": {"dt": 0.05, "integrator": "paper"},
         "air": {"model": "none", "jitter": 0.0},
         "snow": {"count": 400, "fall_speed": 2.0, "spawn": {"min": [0, 24, 0], "max": [52, 32, 52]}}}
    sc = Scene.from_dict(d)
    steps = 40
    with Simulation(sc) as sim:
        y0 = sim.snapshot()["snow_pos"][:, 1]
        depth = steps * sc.time.dt * 2.0            # 4 m
        sure, edge = y0 < depth - 1e-3, np.abs(y0 - depth) <= 1e-3
        sim.step(steps)
        st_ = sim.stats()
        assert 30 < sure.sum() <= st_["snow_respawned_ground"] <= sure.sum() + edge.sum()
        assert st_["snow_respawned_collision"] == 0
        assert GRAVITY / (float(sim.snow.b[None]) * scene_sigma(sc)) == pytest.approx(2.0, rel=1e-6)


def test_a_blown_up_paper_run_raises_at_its_first_step():
    """paper at dt = 2 s on the calm scene: finite, but the air races at 1000 m/s and more; the
    watchdog names the first step past the scene's speed bound, not a later one."""
    sc = Scene.load(SCENES / "calm.yaml").replace(**{"time.dt": 2.0, "time.integrator": "paper"})
    bound = speed_bound(sc)
    assert SPEED_FLOOR <= bound < 1000.0
    with pytest.raises(SimulationDiverged) as e:
        with Simulation(sc) as sim:
            sim.step(500)
    first = e.value.step
    assert e.value.quantity in ("speed", "velocity", "position", "position outside the domain")
    assert sim.steps_done - first < 16                  # read at most 15 steps late
    # the same run, read every step: it fails at the same first step, and was fine before it
    with Simulation(sc, watchdog_every=1) as again:
        again.step(first - 1)
        vmax = max(again.air.max_speed(), again.snow.max_speed())
        assert vmax <= bound
        with pytest.raises(SimulationDiverged) as e2:
            again.step(1)
    assert e2.value.step == first


def with_max_speed(d, vmax):
    """The scene with `watchdog.max_speed: vmax` (set on the Scene where the key is not read yet)."""
    try:
        return Scene.from_dict({**d, "watchdog": {"max_speed": vmax}})
    except SceneError:
        sc = Scene.from_dict(d)
        sc.watchdog = SimpleNamespace(max_speed=vmax)
        return sc


def test_max_speed_key_overrides_the_derived_bound():
    d = copy.deepcopy(BASE)
    d["time"] = {"integrator": "stable"}
    d["wind"] = [{"type": "global", "force": [-20, 0, 0], "fraction": 1.0}]   # accelerates without end
    # 10 x the largest scale: the air's wave speed sqrt(alpha x 26) x spacing (28.8 m/s) beats the
    # wind's force x relax (20 m/s) and the mover (8 m/s)
    assert speed_bound(Scene.from_dict(d)) == pytest.approx(10 * np.sqrt(2.0 * 26) * 4.0)
    with Simulation(Scene.from_dict(d)) as sim:
        sim.step(48)                                   # 2 s: 40 m/s at most, under the bound
    sc = with_max_speed(d, 5.0)
    assert speed_bound(sc) == 5.0
    with Simulation(sc) as sim:
        with pytest.raises(SimulationDiverged) as e:
            sim.step(48)
    assert e.value.quantity == "speed" and e.value.kind == "free air" and 5 <= e.value.step <= 8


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
