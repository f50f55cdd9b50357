"""The trade points' knobs (presets.configure) on the grid air, and the budget pick by air model; pure
Python, no Simulation."""
import numpy as np
import pytest

from conftest import SCENES
from taichi_snow import Scene
from taichi_snow.presets import BY_ID, POINTS, REFERENCE, air_model, budget_candidates, configure, pick_for_budget


@pytest.mark.parametrize("pid,cells", [("grid_4m_sl", (13, 8, 13)), ("grid_2m_mc", (26, 16, 26)),
                                       ("reference", (52, 32, 52))])
def test_grid_points_put_the_same_domain_on_cells_of_their_size(pid, cells):
    from taichi_snow.grid.fluid import grid_shape
    base = Scene.load(SCENES / "building.yaml")
    sc = configure(base, BY_ID[pid].knobs)
    assert sc.air.model == "grid" and sc.air.advection == BY_ID[pid].knobs["advection"]
    assert sc.time.integrator == "stable" and sc.domain.spacing == base.domain.spacing   # the snow's lattice stays
    assert np.allclose(sc.domain.size, base.domain.size)
    assert tuple(grid_shape(sc)) == cells


def _table():
    """A made-up trade table: a grid point cheaper and more accurate than every particle point."""
    rows = [("seed", {"integrator": "paper"}, 1.0, 0.4), ("stable_2m", {"integrator": "stable", "spacing": 2.0}, 4.0, 0.3),
            ("conventional", {"integrator": "paper", "air": "none"}, 0.1, 0.9),
            ("grid_4m_sl", BY_ID["grid_4m_sl"].knobs, 0.5, 0.1), ("reference", REFERENCE.knobs, 50.0, 0.0)]
    return {"reference": "reference",
            "points": [{"id": i, "knobs": k, "ms_per_step": ms, "lee_error": e} for i, k, ms, e in rows]}


def test_a_budget_keeps_the_scenes_air_model():
    """The budget picks among points of one air model (particles by default), never the reference or the foil."""
    t = _table()
    assert [p["id"] for p in budget_candidates(t)] == ["seed", "stable_2m"]
    assert [p["id"] for p in budget_candidates(t, "grid")] == ["grid_4m_sl"]
    assert pick_for_budget(t, 100.0, 1.0).point["id"] == "stable_2m"
    assert pick_for_budget(t, 2.0, 1.0).point["id"] == "seed"
    grid = pick_for_budget(t, 100.0, 2.0, air="grid")          # rescaled by the seed point's time here
    assert grid.point["id"] == "grid_4m_sl" and grid.scale == 2.0 and grid.ms_here == 1.0
    assert not pick_for_budget(t, 0.01, 1.0, air="grid").fits
