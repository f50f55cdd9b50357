"""The snow's dispersion by the eddies smaller than a grid cell (grid/turbulence.py): the eddy
diffusivity is Smagorinsky's, it is 0 in still air, and the flakes' random walk spreads them at the
rate of that diffusivity (variance 2 K t per axis)."""
import numpy as np
import pytest
import taichi as ti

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


def _numpy_k(nu, h, periodic, p):
    """K at points p, trilinear over the cell centres, by NumPy: clamped to the outer centres on
    wall axes (K constant within half a cell of a wall), wrapped on periodic ones."""
    corner, weight = [], []
    for b in range(3):
        n = nu.shape[b]
        x = p[:, b] / h[b] - 0.5
        if not periodic[b]:
            x = np.clip(x, 0.0, n - 1.0)
        f = np.floor(x)
        i0 = f.astype(int)
        i1 = i0 + 1
        if periodic[b]:
            i0, i1 = i0 % n, i1 % n
        else:
            i1 = np.minimum(i1, n - 1)
        corner.append((i0, i1))
        weight.append(x - f)
    out = np.zeros(len(p))
    for d in np.ndindex(2, 2, 2):
        w = np.prod([weight[b] if d[b] else 1.0 - weight[b] for b in range(3)], axis=0)
        out += w * nu[corner[0][d[0]], corner[1][d[1]], corner[2][d[2]]]
    return out


def test_the_random_walk_reads_k_and_its_gradient_as_brute_force():
    """The walk's K and drift grad K, recovered from two displacements (xi = 0 and xi = sqrt 3)
    at random points over a random nu_t, against NumPy's trilinear K and its central differences
    (walls in y within half a cell included; the drift keeps well-mixed snow well mixed only if it
    is the gradient of the K the noise uses)."""
    rng = np.random.default_rng(3)
    with Simulation(scene()) as sim:
        air, e = sim.air, sim.air.eddies
        h, periodic = air.h, air.periodic
        nu = rng.uniform(0.5, 2.0, e.shape)
        fill(e.nu, nu)
        e.dts[None] = [1.0, 2.0]                   # dt / Sc_t = 1
        size = np.asarray(e.shape) * np.asarray(h)
        p = rng.uniform(0.0, 1.0, (2000, 3)) * size
        off = np.abs(((p / h - 0.5) % 1.0) - 0.5) < 0.5 - 1e-3       # off the kinks at the centres
        p = p[off.all(axis=1)]
        pos = ti.Vector.field(3, float, len(p))
        out = ti.Vector.field(3, float, (2, len(p)))
        pos.from_numpy(p.astype(np.float32))

        @ti.kernel
        def walk():
            for i in range(pos.shape[0]):
                idx, frac = air.fluid.stencils(pos[i])
                out[0, i] = e.dispersal(idx, frac, ti.Vector([0.5, 0.5, 0.5]))
                out[1, i] = e.dispersal(idx, frac, ti.Vector([1.0, 1.0, 1.0]))

        walk()
        grad, noise = out.to_numpy()[0], out.to_numpy()[1] - out.to_numpy()[0]
        k = (noise[:, 0] / np.sqrt(3.0)) ** 2 / 2.0
        p64 = pos.to_numpy().astype(np.float64)
        assert k == pytest.approx(_numpy_k(nu, h, periodic, p64), rel=2e-5)
        eps = 1e-4 * min(h)
        for b in range(3):
            step = np.zeros(3)
            step[b] = eps
            fd = (_numpy_k(nu, h, periodic, p64 + step) - _numpy_k(nu, h, periodic, p64 - step)) / (2 * eps)
            assert grad[:, b] == pytest.approx(fd, rel=1e-3, abs=1e-5)
        wall = (p64[:, 1] < 0.5 * h[1]) | (p64[:, 1] > size[1] - 0.5 * h[1])
        assert wall.sum() > 50 and np.all(grad[wall, 1] == 0.0)
