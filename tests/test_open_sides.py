"""Open sides (domain.sides: open) on the grid under a boundary-layer wind, and the mixing-length
eddies (air.turbulence: mixing_length): the inflow at the profile, the outflow's flux balanced to the
inflow's, an empty fetch that keeps the log law, the wall distance against brute force, and snow
that leaves through a side with its mass counted."""
import numpy as np
import pytest

from taichi_snow import Scene, Simulation
from taichi_snow.grid.turbulence import mixing_length, wall_distance
from taichi_snow.physics import KAPPA, log_law
from taichi_snow.runtime import fill
from taichi_snow.scene import SceneError
from taichi_snow.scene.schema import WALL_SMAGORINSKY

U, Z_REF, Z0 = 5.0, 10.0, 0.03
LAYER = {"type": "boundary_layer", "speed": U, "height": Z_REF, "roughness": Z0}
H = 2.0                       # m, the fetch's cells
FETCH = (96, 12, 3)           # cells: 192 m long, 24 m high


def fetch(turbulence="mixing_length"):
    return Scene.from_dict({"name": "fetch", "domain": {"cells": list(FETCH), "spacing": H, "sides": "open"},
                            "time": {"dt": 0.5 * H / U},
                            "air": {"model": "grid", "advection": "maccormack", "turbulence": turbulence},
                            "snow": {"count": 0}, "wind": [LAYER]})


def side_flux(u, h):
    """(flux in through x = 0 and z = 0, flux out through x = L and z = W), m^3/s."""
    ax, az = h[1] * h[2], h[0] * h[1]
    return (u[0][0].sum() * ax + u[2][:, :, 0].sum() * az, u[0][-1].sum() * ax + u[2][:, :, -1].sum() * az)


@pytest.mark.parametrize("air, domain, wind, key", [
    ({"model": "particles"}, {"sides": "open"}, [LAYER], "domain.sides"),
    ({"model": "grid"}, {"sides": "open"}, [{"type": "global", "velocity": [3, 0, 0]}], "domain.sides"),
    ({"model": "grid", "turbulence": "mixing_length", "mixing_limit": 0}, {}, [LAYER], "air.mixing_limit"),
])
def test_bad_open_sides_name_their_key(air, domain, wind, key):
    with pytest.raises(SceneError) as e:
        Scene.from_dict({"name": "bad", "air": air, "domain": domain, "wind": wind})
    assert e.value.key == key, str(e.value)


def test_the_wall_distance_is_the_brute_force_distance_to_the_nearest_solid_face():
    """Centre to the nearest solid cell's centre (or the ground's mirror cell under y = 0), less half a
    cell, across a periodic seam too: the same as measuring it cell by cell."""
    rng = np.random.default_rng(3)
    shape, h, periodic = (7, 5, 6), (2.0, 1.0, 2.0), (True, False, True)
    solid = rng.random(shape) < 0.06
    got = wall_distance(solid, h, periodic)
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).reshape(-1, 3)
    centres = (idx + 0.5) * np.asarray(h)
    walls = centres[solid.reshape(-1)]
    ground = centres[idx[:, 1] == 0] - [0.0, h[1], 0.0]            # the mirror cells under the ground
    walls = np.concatenate([walls, ground])
    size = np.asarray(shape) * np.asarray(h)
    d = centres[:, None, :] - walls[None, :, :]
    for a in (0, 2):
        d[..., a] -= size[a] * np.round(d[..., a] / size[a])
    brute = np.maximum(np.sqrt((d ** 2).sum(-1)).min(1) - 0.5 * min(h), 0.5 * min(h)).reshape(shape)
    free = ~solid
    assert np.allclose(got[free], brute[free])
    assert got[3, 4, 2] >= 0.5 and got[free].max() <= 4.5 + 1e-9     # at most 5 cells up to the ground, less half


def test_an_empty_open_fetch_keeps_the_log_law_with_the_mixing_length():
    """The issue's empty fetch, small: the inflow faces carry the profile, the outflow's flux equals
    the inflow's, the mixing length's nu_t is l^2 |S| on a linear shear, and 3/4 of the way down the
    fetch the mean profile is within 10 % of the log law up to half the height."""
    sc = fetch()
    with Simulation(sc) as sim:
        air = sim.air
        h = air.h
        shapes = [f.shape for f in air.fluid.u]
        y = (np.arange(FETCH[1]) + 0.5) * h[1]
        # nu_t on a linear shear: l = max(C_s Delta, Blackadar's mixing length at the height)
        S = 0.2
        fill(air.fluid.u[0], np.broadcast_to((S * y)[None, :, None], shapes[0]).copy())
        for a in (1, 2):
            fill(air.fluid.u[a], np.zeros(shapes[a]))
        sim.run_phase("grid eddies", sim.dt)
        delta = (h[0] * h[1] * h[2]) ** (1 / 3)
        length = np.maximum(WALL_SMAGORINSKY * delta, mixing_length(y, sc.air.mixing_limit))
        assert length[-1] == pytest.approx(KAPPA * y[-1] / (1 + KAPPA * y[-1] / sc.air.mixing_limit))
        assert np.allclose(air.eddies.nu.to_numpy(), (length ** 2 * S)[None, :, None], rtol=1e-5)
        for f, u in zip(air.fluid.u, air.layer.initial_faces(U * np.array([1.0, 0.0, 0.0]))):
            fill(f, u)
        T = 80.0
        acc, n = 0.0, 0
        for s in range(int(round(T / sim.dt))):
            sim.step(1)
            if (s + 1) * sim.dt > 0.5 * T:
                acc = acc + air.fluid.u[0].to_numpy()[int(0.75 * FETCH[0])].astype(np.float64).mean(axis=1)
                n += 1
        u = air.fluid.faces_numpy()
        law = U * log_law(y, Z_REF, Z0)
        assert np.allclose(u[0][0], law[None, :, None], rtol=1e-6)        # the inflow: the profile
        assert np.all(u[2][:, :, 0] == 0) and np.all(u[2][:, :, -1] == 0)  # along the wind: symmetry
        q_in, q_out = side_flux(u, h)
        assert q_out == pytest.approx(q_in, rel=1e-5) and q_in > 0
        assert sim.air.fluid.projected_divergence()[0] <= sc.air.tolerance
        err = acc / n / law - 1.0
        assert np.abs(err[1:FETCH[1] // 2]).max() <= 0.10, err      # the band, from the 2nd cell up
        assert abs(err[0]) <= 0.10, err     # the first cell too (Smagorinsky's eddies alone: -39 %, measured)


def test_a_diagonal_wind_enters_two_sides_and_snow_leaves_with_its_mass_counted():
    """A wind from the south-west (+x, +z): x = 0 and z = 0 are inflows at the profile's components,
    the far sides balanced outflows, also round a building touching a side; flakes blown out are
    gone with their snow, and held + carried + left is exactly what was delivered."""
    sc = Scene.from_dict({
        "name": "open", "seed": 5, "domain": {"cells": [8, 4, 8], "sides": "open"}, "time": {"dt": 0.4},
        "air": {"model": "grid", "turbulence": "mixing_length"},
        "snow": {"count": 2000, "fall_speed": 1.0, "reaction": 0.01},
        "buildings": [{"box": {"min": [0, 0, 12], "max": [8, 6, 20]}}],
        "wind": [dict(LAYER, speed=8.0, direction=[3, 0, 4])],
        "cover": {"cell": 2.0, "accelerate": 600.0, "initial_depth": 0.2, "erosion": {"friction_threshold": 0.2}}})
    with Simulation(sc) as sim:
        # the flakes start with the layer's wind at their height (and their still-air fall speed)
        p0, v0 = sim.snow.pos.to_numpy(), sim.snow.vel.to_numpy()
        along = 8.0 * log_law(p0[:, 1], Z_REF, Z0)
        assert np.allclose(v0[:, 0], 0.6 * along, rtol=1e-5) and np.allclose(v0[:, 2], 0.8 * along, rtol=1e-5)
        assert np.allclose(v0[:, 1], sim.snow.respawn_velocity()[1])
        sim.step(60)
        sim.run_phase("open sides")     # the side faces as the phase leaves them (the snow's reaction comes after)
        u = sim.air.fluid.faces_numpy()
        solid = sim.air.fluid.solid.to_numpy() != 0
        y = (np.arange(4) + 0.5) * sim.air.h[1]
        prof = 8.0 * log_law(y, Z_REF, Z0)
        inflow_x = np.where(solid[0], 0.0, 0.6 * prof[:, None])           # the building's cells: closed
        assert np.allclose(u[0][0], inflow_x, rtol=1e-6) and np.all(u[0][0][solid[0]] == 0)
        assert np.allclose(u[2][:, :, 0], np.where(solid[:, :, 0], 0.0, 0.8 * prof[None, :]), rtol=1e-6)
        q_in, q_out = side_flux(u, sim.air.h)
        assert q_out == pytest.approx(q_in, rel=1e-5)
        assert np.all(u[0][-1] >= -1e-6) and np.all(u[2][:, :, -1] >= -1e-6)   # the outflow never flows in
        b = sim.cover_balance()
        st = sim.stats()
        assert st["snow_left"] > 0 and b["left"] > 0 and st["snow_eroded"] > 0
        assert b["held"] + b["carried"] + b["left"] == b["delivered"]
        assert st["cover_mass_error"] == 0.0
        pos = sim.snow.pos.to_numpy()[:sim.snow.count]
        assert np.all((pos >= 0) & (pos <= np.asarray(sc.domain.size)))
