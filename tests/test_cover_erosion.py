"""Erosion and drift of the snow cover (cover.erosion, taichi_snow/cover/erosion.py): the analytic
erosion flux from the near-surface wind of either air model, the deposition factor in the wind, and
exact mass conservation while the wind moves the snow."""
import math

import numpy as np
import pytest

from taichi_snow.cover import erosion as ero
from taichi_snow.scene import Scene
from taichi_snow.simulation import Simulation

KEEP_TAICHI = True     # module-scoped fixtures hold Simulations: no fresh runtime per test (conftest)
pytestmark = pytest.mark.xdist_group("cover_erosion")   # ... and one worker builds them, once (--dist loadgroup)

WIND = 8.0          # m/s, above the threshold
THRESHOLD = 5.0


def open_field(model, wind=WIND, count=2000, rate=7e-4, reaction=0.05):
    """A periodic field without buildings in a uniform wind along x, with erosion."""
    air = {"model": model}
    if model == "particles":
        air.update(viscosity=2.0)
    return Scene.from_dict({
        "name": "field", "seed": 5,
        "air": air,
        "snow": {"count": count, "fall_speed": 1.0, "reaction": reaction},
        "wind": [{"type": "global", "velocity": [wind, 0, 0], "relax": 0.5, "fraction": 1.0}],
        "cover": {"cell": 2.0, "accelerate": 600.0, "erosion": {"threshold": THRESHOLD, "rate": rate}},
    })


def uniform_air(sim, v):
    """The air moving at v everywhere: every free particle, or every fluid face of the grid."""
    if sim.scene.air.model == "grid":
        for a in range(3):
            f = sim.air.fluid.u[a]
            f.from_numpy(np.full(f.shape, v[a], dtype=np.float32))
    else:
        vel = sim.air.vel.to_numpy()
        free = np.zeros(len(vel), bool)
        free[: len(sim.layout.air_kind)] = sim.layout.air_kind == 0
        vel[free] = v
        sim.air.vel.from_numpy(vel)
        sim.run_phase("bin r")              # the bins the snow (and the cover's wind) read the air by


@pytest.mark.parametrize("model", ["particles", "grid"])
def test_erosion_flux_is_the_tominaga_law_of_the_near_surface_wind(model):
    """Air at 8 m/s everywhere, a cover of 5 cm: each column reads U = 8 m/s over its snow, and the
    erode phase alone lifts coef (U^2 - Ut^2) quanta per second from every column (the rounding is
    unbiased: 676 columns x 40 substeps), into the lifted store; never more than the cover has, nor
    more than the store holds (four flake loads, with no carrier to take them)."""
    sim = Simulation(open_field(model))
    c, e = sim.cover, sim.erosion
    uniform_air(sim, [WIND, 0.0, 0.0])
    q0 = int(0.05 / c.dq)
    c.top.from_numpy(np.full(c.shape, q0, np.int32))
    dt = 0.01

    def erode(n):
        for _ in range(n):
            sim.run_phase("cover", dt=dt)
            sim.substeps_taken += 1          # the rounding's random stream follows the substeps
    erode(40)
    assert np.allclose(e.wind.to_numpy(), WIND, rtol=1e-5)
    height = 0.5 * sim.air.h[1] if model == "grid" else 4.0
    law = (ero.KAPPA / math.log(height / ero.Z0)) ** 2
    per_s = 7e-4 * ero.RHO_AIR * law * (WIND ** 2 - THRESHOLD ** 2) / 100.0 * 600.0   # m of depth per second
    lifted = e.lifted.to_numpy().astype(np.int64)
    removed = q0 - c.top.to_numpy().astype(np.int64)
    assert np.array_equal(lifted, removed)                    # nothing lost on the way
    assert lifted.max() <= e.store
    assert removed.mean() * c.dq == pytest.approx(per_s * 40 * dt, rel=0.02)
    c.top.from_numpy(np.full(c.shape, 20, np.int32))          # no more can go than there is
    erode(400)
    assert np.all(c.top.to_numpy() == 0) and np.array_equal(e.lifted.to_numpy(), lifted + 20)
    c.top.from_numpy(np.full(c.shape, 1000, np.int32))        # and no more than the store holds
    e.lifted.from_numpy(np.full(c.shape, e.store - 5, np.int32))
    erode(400)
    assert np.all(e.lifted.to_numpy() == e.store) and np.all(c.top.to_numpy() == 995)
    sim.close()


@pytest.mark.parametrize("slip", ["free", "no-slip"])
def test_the_grid_reads_the_wind_in_the_lowest_fluid_cell_over_terrain(tmp_path, slip):
    """Hills along z (a ridge every 26 m, 9 m high: over two 4 m cells) under air moving at 8 m/s in
    every fluid cell, the terrain's solid cells' faces enforced: every column reads U = 8 m/s, the
    lowest fluid cell's, as over flat ground. (With no-slip ghosts the point half a cell over the
    surface used to blend in the solid cell below wherever the terrain lies above the cell's centre
    under it: up to half the wind lost; free-slip ghosts copy the fluid's tangential wind.)"""
    import imageio.v2 as imageio
    size = 52.0
    z = (np.arange(104) + 0.5) * size / 104
    hm = tmp_path / "hills.png"
    row = np.rint((0.5 - 0.5 * np.cos(2 * np.pi * z / 26.0)) * 65535).astype(np.uint16)
    imageio.imwrite(hm, np.repeat(row[::-1, None], 104, axis=1))        # z up the image, the same along x
    d = open_field("grid").to_dict()
    d["terrain"] = {"heightmap": str(hm), "height": 9.0}
    d["air"]["slip"] = slip
    sim = Simulation(Scene.from_dict(d))
    solid = sim.air.fluid.solid.to_numpy()
    assert (solid != 0).any() and (solid[:, 1] != 0).any()     # GROUND cells above the lowest layer
    uniform_air(sim, [WIND, 0.0, 0.0])
    sim.run_phase("enforce")                                   # the solid cells' faces at rest
    sim.run_phase("cover", dt=0.01)                            # (substep 0: the wind is read)
    U = sim.erosion.wind.to_numpy()
    assert U.min() > 0.99 * WIND and U.max() < 1.01 * WIND, (U.min(), U.max())
    sim.close()


def test_calm_air_lifts_nothing():
    sim = Simulation(open_field("grid", wind=0.0))
    c = sim.cover
    c.top.from_numpy(np.full(c.shape, 1000, np.int32))
    for _ in range(20):
        sim.run_phase("cover", dt=0.05)
    assert np.all(c.top.to_numpy() == 1000) and np.all(sim.erosion.lifted.to_numpy() == 0)
    sim.close()


@pytest.fixture(scope="module")
def breezy():
    """The grid's uniform wind (free-stream preserved) at 4 m/s, below the threshold: flakes land
    and settle with the probability 1 - (4/5)^2 = 0.36; no reaction, so the wind stays uniform."""
    sim = Simulation(open_field("grid", wind=4.0, count=6000, reaction=0.0))
    uniform_air(sim, [4.0, 0.0, 0.0])
    sim.step(480)
    yield sim
    sim.close()


def test_deposition_factor_in_the_wind(breezy):
    st = breezy.stats()
    landed = st["snow_deposited"] + st["snow_eroded"] + st["snow_blown"]
    settle = 1.0 - (4.0 / THRESHOLD) ** 2
    assert landed > 3000
    sigma = math.sqrt(settle * (1 - settle) / landed)
    assert st["snow_deposited"] / landed == pytest.approx(settle, abs=4 * sigma)
    assert st["snow_eroded"] > 0 and st["snow_blown"] > 0      # below the threshold nothing is eroded,
    assert st["cover_mass_error"] == 0.0                      # but unsettled flakes are lifted or blown on
    assert np.allclose(breezy.erosion.wind.to_numpy(), 4.0, rtol=1e-4)


@pytest.mark.parametrize("model", ["particles", "grid"])
def test_mass_is_conserved_exactly_while_the_wind_moves_the_snow(model):
    """Above the threshold, with a cover laid: erosion, lifted flakes carrying their shares, flakes
    blown on and flakes settling in the lulls; the balance holds to the quantum."""
    sim = Simulation(open_field(model, count=1000, rate=7e-2))
    c = sim.cover
    laid = np.full(c.shape, int(0.02 / c.dq), np.int32)
    c.top.from_numpy(laid)
    c.freeze()                                          # the landings see the laid cover
    sim.step(120)
    st, b = sim.stats(), sim.cover_balance()
    assert st["snow_eroded"] > 0 and st["snow_blown"] > 0 and st["snow_deposited"] > 0
    assert b["held"] + b["carried"] - b["delivered"] == int(laid.astype(np.int64).sum())
    assert int(sim.erosion.lifted.to_numpy().sum()) > 0 or b["held"] < laid.sum()   # snow left the cover
    assert st["finite"]
    sim.close()


def test_wind_above_the_threshold_lowers_the_cover_upwind_and_carries_it_downwind():
    """An 8 m cube on 2 m cells in a uniform 8 m/s wind over a laid cover of 5 cm: the open ground
    upwind of the cube loses snow (the snowfall cannot settle there), and the saltating flakes carry
    it downwind until the wind drops against the cube's windward face, where it piles deeper than
    the laid cover and 20 minutes of snowfall (1 cm) together. Measured: 1.9 cm upwind, 18-54 cm at
    the face."""
    scene = Scene.from_dict({
        "name": "drift, uniform wind", "seed": 11, "time": {"dt": 0.041667},
        "domain": {"cells": [13, 8, 13], "spacing": 4.0}, "air": {"model": "grid", "cell": 2.0, "advection": "maccormack"},
        "snow": {"count": 20000, "fall_speed": 1.0, "reaction": 0.02},
        "wind": [{"type": "global", "velocity": [8.0, 0, 0], "relax": 1.0, "fraction": 1.0}],
        "buildings": [{"box": {"min": [18, 0, 22], "max": [26, 8, 30]}}],
        "cover": {"cell": 1.0, "rate": 3.0, "accelerate": 60, "erosion": {"threshold": 5.0, "rate": 5e-2}}})
    sim = Simulation(scene)
    c = sim.cover
    d0 = 0.05
    laid = np.where(c.open, int(d0 / c.dq), 0).astype(np.int32)
    c.top.from_numpy(laid)
    c.freeze()                                          # the landings see the laid cover
    sim.step(480)                                       # 20 s: 20 minutes of snowfall
    top = sim.snapshot()["cover_depth"]
    x = (np.arange(c.shape[0]) + 0.5) * c.cell[0]
    z = (np.arange(c.shape[1]) + 0.5) * c.cell[1]
    band = (z > 22) & (z < 30)                          # the cube's width, across the wind
    upwind = top[np.ix_((x > 2) & (x < 12), band)].mean()
    face = top[np.ix_((x > 14) & (x < 18), band)].mean()
    assert upwind < 0.6 * d0
    assert face > 2 * (d0 + 0.01)
    st = sim.stats()
    assert st["snow_eroded"] > 0 and st["finite"]
    b = sim.cover_balance()
    assert b["held"] + b["carried"] - b["delivered"] == int(laid.astype(np.int64).sum())
    sim.close()


def test_a_checkpoint_carries_the_cover_and_the_flakes_loads(tmp_path):
    """20 steps, a save, a load and 20 more give the same cover, loads and flakes as 40 straight, with
    erosion on (the lifted store, the shares due and each flake's load travel in the checkpoint)."""
    straight = Simulation(open_field("particles", count=500, rate=7e-2))
    straight.cover.top.from_numpy(np.full(straight.cover.shape, 3000, np.int32))
    straight.cover.freeze()
    straight.step(20)
    path = tmp_path / "cover.npz"
    straight.save(path)
    straight.step(20)
    resumed = Simulation.load(path)
    resumed.step(20)
    for name in ("cover_depth", "ground_depth", "snow_pos", "snow_vel"):
        assert np.array_equal(straight.snapshot()[name], resumed.snapshot()[name]), name
    for f in ("load", "lifts", "n_lifts", "lifted", "share", "counts"):
        assert np.array_equal(getattr(straight.erosion, f).to_numpy(), getattr(resumed.erosion, f).to_numpy()), f
    assert straight.stats()["snow_eroded"] > 0
    straight.close()
    resumed.close()
