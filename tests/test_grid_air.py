"""A scene on the grid air (air.model: grid): the wind's meanings on the faces (global at `fraction`,
local in its region, gusts, set_wind), buildings and movers as solid cells, and the snow on the grid
(still-air fall speed, collisions, the reaction's momentum and its bytes on 1 and 2 threads)."""
import hashlib
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT
from taichi_snow import Scene, Simulation
from taichi_snow.grid.grid_air import BUILDING, MOVER, building_cells
from taichi_snow.runtime import fill
from taichi_snow.physics import GRAVITY

DT = 1 / 24


def grid_scene(**over) -> Scene:
    """The default 13 x 8 x 13 domain of 4 m on a grid of 4 m cells, no snow unless asked."""
    d = {"name": "grid test", "seed": 3, "air": {"model": "grid"}, "snow": {"count": 0}}
    for key, value in over.items():
        d[key] = {**d[key], **value} if isinstance(value, dict) and key in d else value
    return Scene.from_dict(d)


def faces(sim):
    return [f.to_numpy().astype(np.float64) for f in sim.air.fluid.u]


def face_positions(sim, a):
    """(n..., 3) positions of the faces of u[a]: ((i, j, k) + 0.5 - 0.5 e_a) h."""
    shape, h = sim.air.fluid.u[a].shape, np.asarray(sim.air.h)
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).astype(float)
    off = np.full(3, 0.5)
    off[a] = 0.0
    return (idx + off) * h


# -- the wind on the faces -----------------------------------------------------------------------
@pytest.mark.parametrize("integrator", ["stable", "paper"])
def test_global_velocity_relaxes_the_mean_face_wind_at_fraction_over_relax(integrator):
    target, relax, fraction = -4.0, 1.5, 0.2
    scene = grid_scene(time={"integrator": integrator},
                       wind=[{"type": "global", "velocity": [target, 0, 0], "relax": relax, "fraction": fraction}])
    with Simulation(scene) as sim:
        assert [p.name for p in sim.phases] == ["grid wind", "advect", "enforce", "project", "watchdog"]
        sim.step(24)
        ux = faces(sim)[0]
        n = sim.substeps_taken
        h = sim.t / n
        if integrator == "stable":         # exactly exponential: u = U (1 - exp(-fraction t / relax))
            expected = target * (1.0 - math.exp(-fraction * sim.t / relax))
        else:                              # explicit: u_n = U (1 - (1 - fraction h / relax)^n)
            expected = target * (1.0 - (1.0 - fraction * h / relax) ** n)
        assert np.allclose(ux, expected, rtol=2e-5, atol=0)          # every face, uniform
        assert np.abs(faces(sim)[1]).max() < 1e-6 and np.abs(faces(sim)[2]).max() < 1e-6


def test_global_force_adds_fraction_times_force_and_set_wind_scales_it():
    force, fraction = 1.2, 0.5
    scene = grid_scene(wind=[{"type": "global", "force": [0, 0, force], "fraction": fraction}])
    with Simulation(scene) as sim:
        sim.step(12)
        assert np.allclose(faces(sim)[2], fraction * force * sim.t, rtol=1e-5)
        t0, uz0 = sim.t, faces(sim)[2].mean()
        sim.set_wind(strength=2.0)          # the Wind fields: no recompile
        sim.step(12)
        assert np.allclose(faces(sim)[2], uz0 + 2.0 * fraction * force * (sim.t - t0), rtol=1e-5)


def test_a_local_box_forces_only_the_faces_inside_then_the_projection_spreads_it():
    lo, hi = np.array([10.0, 6.0, 14.0]), np.array([30.0, 18.0, 34.0])
    scene = grid_scene(wind=[{"type": "local", "box": {"min": lo.tolist(), "max": hi.tolist()}, "force": [3, 0, 0]}])
    with Simulation(scene) as sim:
        sim.run_phase("grid wind", DT)
        ux = faces(sim)[0]
        p = face_positions(sim, 0)
        inside = np.all((p >= lo) & (p <= hi), axis=-1)
        assert inside.sum() > 10 and (~inside).sum() > 10
        assert np.allclose(ux[inside], 3.0 * DT, rtol=1e-6)            # full strength inside
        assert np.all(ux[~inside] == 0.0)                              # nothing outside
        sim.run_phase("project", DT)
        ux = faces(sim)[0]
        assert np.abs(ux[~inside]).max() > 0.1 * 3.0 * DT              # the pressure carries it out
        assert sim.air.divergence()[0] <= scene.air.tolerance


def test_a_gust_scales_the_source_by_one_plus_amplitude_sin():
    period, amp, force = 4.0, 0.5, 2.0
    scene = grid_scene(wind=[{"type": "global", "force": [force, 0, 0], "fraction": 1.0,
                              "gust": {"period": period, "amplitude": amp}}])
    with Simulation(scene) as sim:
        for t in (1.0, 3.0, 0.5):           # sin = 1, -1, sqrt(1/2)
            before = faces(sim)[0]
            sim.t = t
            sim.run_phase("grid wind", DT)
            du = faces(sim)[0] - before
            factor = 1.0 + amp * math.sin(2 * math.pi * t / period)
            assert np.allclose(du, force * factor * DT, rtol=1e-5), t


# -- solids --------------------------------------------------------------------------------------
def test_building_cells_are_those_whose_centre_lies_in_the_box_and_a_thin_box_keeps_one_cell():
    box = ([5.0, 0.0, 9.0], [15.0, 7.0, 11.0])        # not on cell faces: centres 6, 10, 14 / 2, 6 / 10
    thin = ([17.5, 0.0, 41.2], [17.9, 3.0, 41.6])     # holds no cell centre
    scene = grid_scene(buildings=[{"box": {"min": box[0], "max": box[1]}}, {"box": {"min": thin[0], "max": thin[1]}}])
    expected = np.zeros((13, 8, 13), bool)
    expected[1:4, 0:2, 2] = True
    expected[4, 0, 10] = True                         # the cell holding the thin box's centre
    assert np.array_equal(building_cells([box, thin], (13, 8, 13), (4.0, 4.0, 4.0)), expected)
    with Simulation(scene) as sim:
        assert np.array_equal(sim.air.solid_mask(), expected)
        assert np.all(sim.air.fluid.solid.to_numpy()[expected] == BUILDING)
        assert sim.snapshot()["grid_solid"].dtype == bool


def test_a_mover_sphere_moves_its_solid_cells_along_the_path_and_leaves_a_wake():
    speed, y, z = 8.0, 14.0, 26.0
    scene = grid_scene(movers=[{"path": [[2, y, z], [50, y, z]], "speed": speed, "radius": 4.0, "loop": False}])
    with Simulation(scene) as sim:
        h = np.asarray(sim.air.h)
        centres = (np.stack(np.meshgrid(*[np.arange(n) for n in sim.air.shape], indexing="ij"), -1) + 0.5) * h
        for steps in (6, 42):
            sim.step(steps - sim.steps_done)
            solid = sim.air.fluid.solid.to_numpy()
            x = 2.0 + speed * sim.t                   # the path point at the end of the last substep
            inside = np.linalg.norm(centres - [x, y, z], axis=-1) <= 4.0
            assert np.array_equal(solid == MOVER, inside), steps
            assert np.allclose(sim.air.fluid.solid_vel.to_numpy()[inside], [speed, 0, 0])
        vel = sim.air.cell_velocity()
        behind = (centres[..., 0] < x - 8.0) & (np.abs(centres[..., 1] - y) <= 4) & (np.abs(centres[..., 2] - z) <= 4)
        far = np.abs(centres[..., 2] - z) >= 20
        wake = np.linalg.norm(vel[behind], axis=-1).mean()
        assert wake > 0.05 * speed                    # the air behind it follows
        assert wake > 3 * np.linalg.norm(vel[far], axis=-1).mean()
        assert sim.stats()["divergence_max"] <= scene.air.tolerance


# -- the snow on the grid ------------------------------------------------------------------------
@pytest.mark.parametrize("integrator", ["stable", "paper"])
def test_the_still_air_fall_speed_is_fall_speed(integrator):
    fall = 1.5
    scene = grid_scene(time={"integrator": integrator}, snow={"count": 500, "fall_speed": fall, "reaction": 0.0})
    with Simulation(scene) as sim:
        sim.step(24)
        v = sim.snapshot()["snow_vel"]
        assert abs(-v[:, 1].mean() - fall) < 0.01 * fall
        assert np.abs(v[:, [0, 2]]).max() < 1e-6
        assert np.abs(faces(sim)[1]).max() == 0.0     # no reaction, no wind: still air


def test_flakes_never_end_a_step_in_a_solid_cell_or_a_building_box():
    box = ([20.0, 0.0, 14.0], [30.0, 22.0, 38.0])
    scene = grid_scene(snow={"count": 3000, "reaction": 0.05, "collision_distance": 1.0},
                       wind=[{"type": "global", "velocity": [-6, 0, 0], "relax": 0.5, "fraction": 0.5}],
                       buildings=[{"box": {"min": box[0], "max": box[1]}}],
                       movers=[{"path": [[0, 26, 6], [52, 26, 6]], "speed": 8.0, "radius": 3.0}])
    lo, hi = np.array(box[0]), np.array(box[1])
    with Simulation(scene) as sim:
        h = np.asarray(sim.air.h)
        for _ in range(12):
            sim.step(4)
            snap = sim.snapshot()
            p = snap["snow_pos"]
            cell = np.minimum((p / h).astype(int), np.array(sim.air.shape) - 1)
            assert not snap["grid_solid"][tuple(cell.T)].any()
            assert not np.all((p >= lo) & (p <= hi), axis=1).any()
        st = sim.stats()
        assert st["snow_respawned_collision"] > 0 and st["snow_respawned_ground"] > 0 and st["finite"]


def test_air_plus_snow_momentum_is_conserved_through_the_reaction():
    alpha_b, n = 0.2, 2000
    scene = grid_scene(snow={"count": n, "reaction": alpha_b, "spawn": {"min": [2, 9, 2], "max": [50, 23, 50]},
                             "initial": "spawn"})
    rng = np.random.default_rng(5)
    with Simulation(scene) as sim:
        snap = sim.snapshot()
        snap["snow_vel"] = rng.normal(0.0, 2.0, (n, 3))
        sim.restore(snap)
        for f in sim.air.fluid.u:                    # any face field: this tests the exchange only
            fill(f, rng.normal(0.0, 1.0, f.shape))
        hx, hy, hz = sim.air.h
        m = alpha_b * scene.domain.spacing ** 3       # a flake's mass, rho_air = 1

        def momentum():
            air = np.array([u.sum() for u in faces(sim)]) * hx * hy * hz
            return air + m * sim.snapshot()["snow_vel"].sum(axis=0), air

        before, air0 = momentum()
        sim.run_phase("snow", DT)
        sim.run_phase("reaction", DT)
        after, air1 = momentum()
        assert sim.snow.respawned.to_numpy().sum() == 0
        gravity = np.array([0.0, -GRAVITY * DT * m * n, 0.0])
        drag = after - air1 - (before - air0) - gravity     # the snow's momentum change from drag
        assert np.all(np.abs(drag) > 0.001 * m * n)          # the snow really pushed the air, every way
        assert np.abs(after - before - gravity).max() <= 1e-5 * np.abs(drag).max()


THREADS = r"""
import hashlib, json, sys
import numpy as np
from taichi_snow import Scene, Simulation, runtime
from taichi_snow.runtime import fill
runtime.ensure("cpu", "f32", threads=int(sys.argv[1]))
sim = Simulation(Scene.from_dict(json.loads(sys.argv[2])), watchdog_every=0)
rng = np.random.default_rng(1)
for f in sim.air.fluid.u:                     # a seeded wind; only the snow and its reaction run
    fill(f, rng.normal(0.0, 2.0, f.shape))
sim.snow.sort()                                # flakes in grid-cell order
for k in range(12):
    sim.run_phase("snow")
    sim.run_phase("reaction")
    sim.substeps_taken += 1
h = hashlib.sha256()
for f in list(sim.air.fluid.u) + [sim.snow.pos, sim.snow.vel]:
    h.update(np.ascontiguousarray(f.to_numpy()).tobytes())
print(json.dumps({"hash": h.hexdigest(), "chunks": sim.snow.sums.chunks}))
"""


def test_the_reaction_gives_the_same_bytes_on_1_and_2_threads():
    scene = {"name": "threads", "seed": 9, "air": {"model": "grid"},
             "snow": {"count": 6000, "reaction": 0.3},
             "wind": [{"type": "global", "velocity": [-4, 0, 0], "relax": 1.0, "fraction": 0.3}]}
    out = []
    for threads in (1, 2):
        r = subprocess.run([sys.executable, "-c", THREADS, str(threads), json.dumps(scene)], cwd=ROOT,
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr[-2000:]
        out.append(json.loads(r.stdout.strip().splitlines()[-1]))
    assert out[0]["chunks"] == out[1]["chunks"] == 16
    assert out[0]["hash"] == out[1]["hash"]
