"""Snow laid at the start (cover.initial_depth) and a ground blizzard (cover.snowfall: false): the laid
depth in whole quanta, untouched in calm air, and moved by the wind alone with its mass exact."""
import numpy as np
import pytest

from taichi_snow.scene import Scene
from taichi_snow.simulation import Simulation

DEPTH = 0.3     # m


def field(wind, snowfall=False, erosion=True):
    cover = {"cell": 2.0, "accelerate": 600.0, "initial_depth": DEPTH, "snowfall": snowfall}
    if erosion:
        cover["erosion"] = {"threshold": 5.0}
    return Scene.from_dict({
        "name": "blizzard", "seed": 7, "domain": {"cells": [8, 4, 8]}, "air": {"model": "grid"},
        "snow": {"count": 3000, "fall_speed": 1.0, "reaction": 0.01},
        "buildings": [{"box": {"min": [12, 0, 12], "max": [20, 6, 20]}}],
        "wind": [{"type": "global", "velocity": [wind, 0, 0], "relax": 0.5, "fraction": 1.0}] if wind else [],
        "cover": cover})


def test_the_laid_snow_stays_in_calm_air_and_a_blizzard_moves_it_with_its_mass():
    """No snowfall: in calm air (the wind's strength 0) the laid snow stays as it was, though flakes land;
    then in the wind it is lifted and moved, and the cover and the flakes hold exactly the laid snow."""
    with Simulation(field(12.0)) as sim:
        c = sim.cover
        laid = int(round(DEPTH / c.dq))
        top0 = c.top.to_numpy()
        assert np.all(top0 == laid) and c.laid == laid and c.fresh == 0     # the roof too: every top surface
        assert sim.stats()["cover_mean_depth_m"] == pytest.approx(laid * c.dq) == pytest.approx(DEPTH, abs=c.dq)
        sim.set_wind(strength=0.0)
        sim.step(96)
        b = sim.cover_balance()
        assert b["landed"] > 0                          # flakes fell and settled, bringing nothing
        assert np.array_equal(c.top.to_numpy(), top0)
        assert b["held"] == b["delivered"] == laid * c.shape[0] * c.shape[1] and b["carried"] == 0
        sim.set_wind(strength=1.0)
        sim.step(240)
        b = sim.cover_balance()
        st = sim.stats()
        assert st["snow_eroded"] > 0                     # the wind lifted snow ...
        assert (c.top.to_numpy() != top0).sum() > 10     # ... from columns and onto others
        assert b["held"] + b["carried"] == b["delivered"] == b["laid"]     # exactly: no snowfall
        assert st["cover_mass_error"] == 0.0


def test_with_snowfall_the_laid_snow_is_counted_in_the_balance():
    with Simulation(field(0.0, snowfall=True, erosion=False)) as sim:
        sim.step(60)
        b = sim.cover_balance()
        assert b["laid"] > 0 and b["held"] > b["laid"]
        assert b["held"] + b["carried"] == b["delivered"]
