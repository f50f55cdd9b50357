"""The snow's dispersion by the eddies smaller than a grid cell (grid/turbulence.py): the eddy
diffusivity is Smagorinsky's, it is 0 in still air, and the flakes' random walk spreads them at the
rate of that diffusivity (variance 2 K t per axis)."""
import numpy as np
import pytest

from taichi_snow import Scene, Simulation
from taichi_snow.runtime import fill

DT = 1 / 24
SHEAR = 0.5          # 1/s: u_x = SHEAR * y, an exact steady flow between free-slip ground and lid


def scene(**over):
    d = {"name": "eddies", "seed": 5, "time": {"dt": DT},
         "air": {"model": "grid", "smagorinsky": 0.17},
         "snow": {"count": 4000, "reaction": 0.0, "fall_speed": 1.0, "initial": "spawn",
                  "spawn": {"min": [10, 22, 26], "max": [42, 26, 26]}}}
    for key, value in over.items():
        d[key] = {**d[key], **value}
    return Scene.from_dict(d)


def shear(sim):
    """Fill u_x with SHEAR * y at every x-face (y at the face's centre)."""
    u = sim.air.fluid.u[0].to_numpy()
    y = (np.arange(u.shape[1]) + 0.5) * sim.air.h[1]
    fill(sim.air.fluid.u[0], np.broadcast_to(SHEAR * y[None, :, None], u.shape).copy())


def test_the_eddy_diffusivity_is_smagorinskys_and_zero_in_still_air():
    with Simulation(scene()) as sim:
        cs, delta = sim.scene.air.smagorinsky, float(np.prod(sim.air.h)) ** (1 / 3)
        sim.run_phase("grid eddies")
        assert np.abs(sim.air.eddies.nu.to_numpy()).max() == 0.0      # still air: no eddies
        shear(sim)
        sim.run_phase("grid eddies")
        # |S| = sqrt(2 S_ij S_ij) = SHEAR for u_x = SHEAR y, on every cell (one-sided at the walls)
        assert np.allclose(sim.air.eddies.nu.to_numpy(), (cs * delta) ** 2 * SHEAR, rtol=1e-5)


def test_still_air_leaves_the_flakes_falling_straight():
    with Simulation(scene()) as sim:
        before = sim.snapshot()["snow_pos"]
        sim.step(24)
        after = sim.snapshot()["snow_pos"]
        assert sim.stats()["snow_respawned_ground"] == 0
        assert np.array_equal(after[:, [0, 2]], before[:, [0, 2]])


def test_the_random_walk_spreads_the_snow_at_2_K_t():
    """In the uniform shear K is the same everywhere (no drift), and z is across the flow: the
    flakes, all starting at z = 26, spread in z with variance 2 K t."""
    steps = 48
    with Simulation(scene()) as sim:
        shear(sim)
        sim.step(steps)
        z = sim.snapshot()["snow_pos"][:, 2]
        k = float(sim.air.eddies.nu.to_numpy().mean())
        assert sim.stats()["snow_respawned_ground"] == 0
        assert z.var() == pytest.approx(2.0 * k * steps * DT, rel=0.08)
        assert abs(z.mean() - 26.0) < 0.1


def test_smagorinsky_0_compiles_the_dispersion_out():
    with Simulation(scene(air={"smagorinsky": 0.0})) as sim:
        assert sim.air.eddies is None
        assert "grid eddies" not in [p.name for p in sim.phases]
        shear(sim)
        before = sim.snapshot()["snow_pos"]
        sim.step(12)
        assert np.array_equal(sim.snapshot()["snow_pos"][:, 2], before[:, 2])
