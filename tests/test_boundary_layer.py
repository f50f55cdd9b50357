"""The boundary-layer wind (wind.py, grid/boundary_layer.py) and the eddy viscosity (grid/turbulence.py):
the log law's numbers, its scene errors, the grid's start at the profile and its flow rate held, the
wall function's stress against its formula, the eddy viscosity's flux against a linear shear's, and
the particle air's target at each particle's height."""
import math

import numpy as np
import pytest
import taichi as ti

from taichi_snow import Scene, Simulation
from taichi_snow.runtime import fill
from taichi_snow.scene import SceneError
from taichi_snow.physics import KAPPA, friction_velocity, log_law, wall_drag
from taichi_snow.scene.schema import WALL_SMAGORINSKY
from taichi_snow.grid.turbulence import NU_SAFETY

LAYER = {"type": "boundary_layer", "speed": 5.0, "height": 10.0, "roughness": 0.03}


def grid_layer(wind=None, **air):
    return Scene.from_dict({"name": "layer", "domain": {"cells": [8, 8, 6], "spacing": 4.0},
                            "air": {"model": "grid", **air}, "snow": {"count": 0},
                            "wind": [dict(LAYER, **(wind or {}))]})


def test_the_log_law():
    assert log_law(10.0, 10.0, 0.03) == pytest.approx(1.0)
    assert log_law(0.0, 10.0, 0.03) == 0.0 and log_law(-1.0, 10.0, 0.03) == 0.0
    u_star = friction_velocity(5.0, 10.0, 0.03)
    assert u_star == pytest.approx(0.41 * 5.0 / math.log(10.03 / 0.03))
    y = np.array([1.0, 2.0, 20.0])     # U = (u*/kappa) ln((y + z0)/z0)
    assert np.allclose(5.0 * log_law(y, 10.0, 0.03), u_star / KAPPA * np.log((y + 0.03) / 0.03))
    # C_d = (kappa / ln((d + z0)/z0))^2: the stress u*^2 = C_d U(d)^2 at d
    assert wall_drag(2.0, 0.03) * (5.0 * log_law(2.0, 10.0, 0.03)) ** 2 == pytest.approx(u_star ** 2)


@pytest.mark.parametrize("wind, air, domain, key", [
    ({"type": "boundary_layer"}, {}, {}, "wind[0].speed"),
    (dict(LAYER, direction=[1, 1, 0]), {}, {}, "wind[0].direction"),
    (dict(LAYER, direction=[0, 0, 0]), {}, {}, "wind[0].direction"),
    (dict(LAYER, force=[1, 0, 0]), {}, {}, "wind[0].force"),
    (dict(LAYER, box={"min": [0, 0, 0], "max": [4, 4, 4]}), {}, {}, "wind[0].box"),
    ({"type": "global", "velocity": [1, 0, 0], "roughness": 0.1}, {}, {}, "wind[0].roughness"),
    (LAYER, {"model": "grid"}, {"sides": "walls"}, "domain.sides"),
    (LAYER, {"model": "grid", "slip": "no-slip"}, {}, "air.slip"),
    (LAYER, {"model": "grid", "turbulence": "smagorinsky", "smagorinsky": 0}, {}, "air.smagorinsky"),
    ({"type": "global", "velocity": [1, 0, 0]}, {"model": "grid", "turbulence": "smagorinsky", "smagorinsky": 0},
     {}, "air.smagorinsky"),
])
def test_bad_boundary_layers_name_their_key(wind, air, domain, key):
    with pytest.raises(SceneError) as e:
        Scene.from_dict({"name": "bad", "air": air, "domain": domain, "wind": [wind]})
    assert e.value.key == key, str(e.value)


def test_two_boundary_layers_are_refused():
    with pytest.raises(SceneError) as e:
        Scene.from_dict({"name": "bad", "wind": [LAYER, LAYER]})
    assert e.value.key == "wind[1]"


def test_the_eddies_default_on_under_a_boundary_layer_on_the_grid_only():
    sc = grid_layer()
    assert sc.air.turbulence == "mixing_length" and sc.air.smagorinsky == WALL_SMAGORINSKY
    assert "turbulence" not in sc.to_dict()["air"]                 # derived, so not written
    particles = sc.replace(**{"air.model": "particles"})
    assert particles.air.turbulence == "none" and particles.air.smagorinsky == 0.0
    back = particles.replace(**{"air.model": "grid"})
    assert back.air.turbulence == "mixing_length"
    assert Scene.from_dict(sc.to_dict()).air == sc.air
    calm = Scene.from_dict({"name": "calm", "air": {"model": "grid"}})
    assert calm.air.turbulence == "none" and calm.air.smagorinsky == 0.0


def test_the_grid_starts_at_the_profile_and_holds_its_flow_rate():
    sc = grid_layer({"direction": [3, 0, 4]})
    d = np.array([0.6, 0.0, 0.8])
    with Simulation(sc) as sim:
        h = sim.air.h
        y = (np.arange(8) + 0.5) * h[1]
        start = [f.to_numpy() for f in sim.air.fluid.u]
        for a in (0, 2):
            assert np.allclose(start[a], 5.0 * d[a] * log_law(y, 10.0, 0.03)[None, :, None], rtol=1e-6)
        assert np.abs(start[1]).max() == 0.0
        target = [5.0 * d[a] * sim.air.layer.shape_mean[a] for a in range(3)]
        sim.step(48)
        u = [f.to_numpy().astype(np.float64) for f in sim.air.fluid.u]
        first = u[0][:, 0, :].mean()
        # the mixing length's eddies carry the wall's stress down: the lowest cells keep the log law
        # (Smagorinsky's alone let them slow by 6 % in 10 s, measured)
        assert first == pytest.approx(start[0][:, 0, :].mean(), rel=0.02)
        for a in (0, 2):                                          # ... and the flow rate is the profile's
            assert u[a].mean() == pytest.approx(target[a], rel=1e-5)


def test_the_wall_function_is_the_log_laws_stress_at_the_first_cell():
    sc = grid_layer(turbulence="none")
    sc = Scene.from_dict({**sc.to_dict(), "buildings": [{"box": {"min": [12, 0, 8], "max": [20, 8, 16]}}]})
    with Simulation(sc) as sim:
        air = sim.air
        shapes = [f.shape for f in air.fluid.u]
        U = 3.0
        fill(air.fluid.u[0], np.full(shapes[0], U))
        for a in (1, 2):
            fill(air.fluid.u[a], np.zeros(shapes[a]))
        air.fluid._enforce()
        before = air.fluid.u[0].to_numpy()
        dt = 0.05
        sim.run_phase("rough walls", dt)
        after = air.fluid.u[0].to_numpy()
        hy = air.h[1]
        expect = U / (1.0 + dt * wall_drag(0.5 * hy, 0.03) * U / hy)
        bits = air.layer.walls[0].to_numpy()
        ground = bits == 1 << 2                 # the wall below (y's low side) and no other
        assert ground[:, 0, :].sum() >= 30 and ground[:, 2, :].sum() >= 1          # the ground, and the roof
        assert np.allclose(after[ground], expect, rtol=1e-6)
        # the face on the roof (the box's cells are y < 2) feels it too, one beside a wall twice
        assert bits[4, 2, 3] == 1 << 2 and after[4, 2, 3] == pytest.approx(expect, rel=1e-6)
        side = bits[4, 0, 1]                    # by the box's low z face, on the ground: 2 walls
        assert side == (1 << 2) | (1 << 5)
        both = U / (1.0 + 2 * dt * wall_drag(0.5 * hy, 0.03) * U / hy)
        assert after[4, 0, 1] == pytest.approx(both, rel=1e-6)
        assert bits[0, 4, 0] == 0 and after[0, 4, 0] == before[0, 4, 0] == U


def _stress_by_hand(u, nu, fluid, periodic, h, dt):
    """dt sum_b d_b(nu_t d_b u_a) at each free face of each u_a, face pair by face pair: flux only
    between two free faces (neither on a wall nor beside a solid cell), nu_t the cell's between
    faces along a, the mean of the edge's 4 cells across, capped at the explicit limit."""
    n = fluid.shape
    cap = NU_SAFETY / (dt * sum(2.0 / x ** 2 for x in h))

    def wrapped(J, shape):                # J wrapped into shape, or None beyond a wall
        J = list(J)
        for c in range(3):
            if periodic[c]:
                J[c] %= shape[c]
            elif not 0 <= J[c] < shape[c]:
                return None
        return tuple(J)

    def cell(J):
        return wrapped(J, n)

    def free(a, J):
        J = wrapped(J, u[a].shape)
        if J is None or (not periodic[a] and J[a] in (0, n[a])):
            return None
        lo = list(J)
        lo[a] -= 1
        hi, lo = cell(J), cell(lo)
        return tuple(J) if hi is not None and lo is not None and fluid[hi] and fluid[lo] else None

    out = [np.zeros_like(x) for x in u]
    for a in range(3):
        ea = np.eye(3, dtype=int)[a]
        for I in np.ndindex(u[a].shape):
            if free(a, I) is None:
                continue
            du = 0.0
            for b in range(3):
                eb = np.eye(3, dtype=int)[b]
                for step in (-1, 1):
                    J = free(a, np.add(I, step * eb))
                    if J is None:
                        continue
                    if a == b:
                        cells = [np.add(I, -ea) if step < 0 else np.asarray(I)]
                    else:
                        C = np.add(I, -eb) if step < 0 else np.asarray(I)
                        cells = [C, C - ea, C + eb, C + eb - ea]
                    v = np.mean([nu[cell(c)] for c in cells])
                    du += min(v, cap) * (u[a][J] - u[a][I]) / h[b] ** 2
            out[a][I] = dt * du
    return out


@pytest.mark.parametrize("sides", ["periodic", "open"])
def test_the_eddies_stress_is_the_flux_between_free_faces_by_hand(sides):
    """Over a random velocity and eddy viscosity, round a building, at the ground and the lid, and at
    periodic seams or open sides: the stress the advection adds is the sum of the fluxes between free
    faces, by hand (f64)."""
    rng = np.random.default_rng(5)
    sc = Scene.from_dict({"name": "layer", "domain": {"cells": [8, 6, 6], "spacing": 4.0, "sides": sides},
                          "air": {"model": "grid", "turbulence": "smagorinsky"}, "snow": {"count": 0},
                          "wind": [LAYER], "buildings": [{"box": {"min": [8, 0, 8], "max": [16, 8, 12]}}]})
    dt = 1.0                               # the cap, 1.33 m^2/s, binds on part of nu in [0, 3)
    with Simulation(sc) as sim:
        f, e = sim.air.fluid, sim.air.eddies
        u = [rng.uniform(-2, 2, x.shape) for x in f.u]
        nu = rng.uniform(0.0, 3.0, e.shape)
        for field, x in zip(f.u, u):
            fill(field, x)
        fill(e.nu, nu)
        got = tuple(ti.field(float, x.shape) for x in f.u)

        @ti.kernel
        def stress(dt: float):
            e.coefficients(True)             # now, whatever the substep
            for a in ti.static(range(3)):
                for I in ti.grouped(got[a]):
                    if f.face_free(a, I):
                        got[a][I] = e.stress(a, I, dt)

        stress(dt)
        fluid = f.solid.to_numpy() == 0
        assert (~fluid).sum() == 2 * 2 * 1            # the building's cells
        u32 = [x.astype(np.float32).astype(np.float64) for x in u]
        want = _stress_by_hand(u32, nu.astype(np.float32).astype(np.float64), fluid, sim.air.periodic, sim.air.h, dt)
        for a in range(3):
            assert np.abs(want[a]).max() > 0.1
            assert np.allclose(got[a].to_numpy(), want[a], rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("advection", ["semi-lagrangian", "maccormack"])
def test_the_eddy_viscosity_of_a_linear_shear(advection):
    """u_x = S y: nu_t = (C_s Delta)^2 S everywhere, the interior's flux balances (u'' = 0), and the top
    and bottom layers, with no flux through the walls, change by -/+ dt nu_t S / h_y; the advection
    (which adds the stress in its last pass) carries the shear along x unchanged."""
    sc = grid_layer({"speed": 1e-6}, turbulence="smagorinsky", advection=advection)
    S, dt = 0.2, 0.05
    with Simulation(sc) as sim:
        air = sim.air
        shapes = [f.shape for f in air.fluid.u]
        hy = air.h[1]
        y = (np.arange(shapes[0][1]) + 0.5) * hy
        fill(air.fluid.u[0], np.broadcast_to((S * y)[None, :, None], shapes[0]).copy())
        for a in (1, 2):
            fill(air.fluid.u[a], np.zeros(shapes[a]))
        sim.run_phase("grid eddies", dt)
        delta = (air.h[0] * air.h[1] * air.h[2]) ** (1 / 3)
        nu = (WALL_SMAGORINSKY * delta) ** 2 * S
        assert np.allclose(air.eddies.nu.to_numpy(), nu, rtol=1e-5)
        before = air.fluid.u[0].to_numpy().astype(np.float64)
        sim.run_phase("advect", dt)
        du = air.fluid.u[0].to_numpy().astype(np.float64) - before
        assert np.abs(du[:, 1:-1, :]).max() <= 1e-6
        assert np.allclose(du[:, 0, :], dt * nu * S / hy, rtol=1e-4)
        assert np.allclose(du[:, -1, :], -dt * nu * S / hy, rtol=1e-2)    # (f32 u = 6 m/s there: du to 5e-7)
        assert abs(du.sum()) <= 0.01 * np.abs(du).sum()           # momentum kept: fluxes only (to f32's du)


def test_the_particle_air_feels_the_profile_as_a_velocity_target():
    sc = Scene.from_dict({"name": "layer", "domain": {"cells": [8, 8, 8], "spacing": 4.0}, "snow": {"count": 0},
                          "time": {"integrator": "stable"},
                          "wind": [dict(LAYER, relax=2.0, fraction=0.5, direction=[0, 0, -1])]})
    with Simulation(sc) as sim:
        sim.step(1)
        snap = sim.snapshot()
        free = snap["air_kind"] == 0
        chosen = (sim.layout.wind_mask[: len(free)] & 1).astype(bool)
        assert 0.45 < chosen[free].mean() < 0.55                    # the fraction chosen
        p, v = snap["air_pos"][free & chosen], snap["air_vel"][free & chosen]
        gain = -v[:, 2] / (5.0 * log_law(p[:, 1], 10.0, 0.03))
        assert np.median(gain) == pytest.approx(1.0 - math.exp(-sim.dt / 2.0), rel=0.1)
        low, high = np.median(gain[p[:, 1] < 8.0]), np.median(gain[p[:, 1] > 20.0])
        assert low == pytest.approx(high, rel=0.1)    # the target grows with height as the log law
        assert np.abs(v[:, 0]).max() < 0.1 * np.abs(v[:, 2]).max()  # along the direction, -z


def test_the_friction_threshold_is_the_wall_functions_u_star():
    """cover.erosion.friction_threshold (u*t) stands for the speed whose u* it is: under a boundary
    layer the wall function's (its roughness, at the sampling height), else the law over snow."""
    from taichi_snow.cover.erosion import near_law
    from taichi_snow.physics import Z0_SNOW
    cover = {"cell": 4.0, "erosion": {"friction_threshold": 0.2}}
    sc = Scene.from_dict({**grid_layer({"roughness": 2e-4}).to_dict(), "cover": cover, "snow": {"count": 500}})
    assert sc.cover.erosion.threshold is None and sc.cover.erosion.friction_threshold == 0.2
    with Simulation(sc) as sim:
        height = sim.air.near_height                  # half a cell over the ground
        U_t = sim.erosion.threshold
        assert KAPPA * U_t / math.log((height + 2e-4) / 2e-4) == pytest.approx(0.2, rel=1e-9)
        assert sim.air.layer.cd[1] == pytest.approx(wall_drag(height, 2e-4))    # the wall function's own
    calm = Scene.from_dict({"name": "c", "cover": cover})
    assert near_law(calm, 2.0) == pytest.approx((KAPPA / math.log(2.0 / Z0_SNOW)) ** 2)
    with pytest.raises(SceneError) as e:
        Scene.from_dict({"name": "c", "cover": {"erosion": {"friction_threshold": 0.2, "threshold": 5}}})
    assert e.value.key == "cover.erosion.friction_threshold"


def test_the_cube_bench_reads_its_lengths_where_the_floor_flow_turns():
    """validation.crossing (the cubes' X_R and x_F): the distance at which a floor flow, backward first, turns forward, by linear
    interpolation; 0 when it never runs backward, inf when it never turns back."""
    from taichi_snow.bench.validation import crossing
    h = 0.25
    assert crossing(np.array([0.0, -0.2, -0.4, -0.1, 0.3, 0.5]), h) == pytest.approx((3 + 0.1 / 0.4) * h)   # between 3 and 4
    assert crossing(np.array([0.1, 0.2, 0.3]), h) == 0.0
    assert crossing(np.array([-0.1, -0.2]), h) == float("inf")
