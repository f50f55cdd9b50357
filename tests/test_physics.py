"""The seed's model asserted: analytic fall speed, drift, conservation, the six scenarios."""
import numpy as np
import pytest

from taichi_snow import Scene, Simulation, data, metrics
from taichi_snow.bins import Bins
from taichi_snow.particles.particle_air import ParticleAir
from taichi_snow.layout import path_point
from taichi_snow.physics import GRAVITY, scene_drag, scene_sigma
from taichi_snow.snow import SORT_EVERY, Snow


from taichi_snow.bench.trade import sample as run_snapshots  # noqa: E402  (warm steps, n snapshots, every)

MODELS = ["particles", "grid"]     # the six scenarios hold on both air models


def on(scene, model):
    """The scene with its air model set (the grid keys at their defaults), as `--air` does."""
    return scene.replace(**{"air.model": model})


def test_still_air_sigma_is_the_mean_weight_sum_over_the_lattice(scene_path):
    """b is set from fall_speed through sigma = n pi re^3 / 3, the mean of sum_j w2 around a point
    of the lattice: measured here over the real lattice at random points, in NumPy."""
    scene = Scene.load(scene_path("calm"))
    with Simulation(scene) as sim:
        air = sim.snapshot()["air_pos"]
    re = scene.snow.reach * scene.domain.spacing
    size = scene.domain.size
    rng = np.random.default_rng(1)
    pts = rng.uniform([0, 8, 0], [size[0], 24, size[2]], (4000, 3))    # away from the fixed layers
    d = air[None, :, :] - pts[:, None, :]
    d[..., [0, 2]] -= size[[0, 2]] * np.round(d[..., [0, 2]] / size[[0, 2]])
    r = np.linalg.norm(d, axis=2)
    sums = np.where(r <= re, (re - r) / re, 0.0).sum(axis=1)
    assert sums.mean() == pytest.approx(scene_sigma(scene), rel=0.03)
    assert scene_drag(scene) == pytest.approx(GRAVITY / (scene.snow.fall_speed * sums.mean()), rel=0.03)


def foil(integrator, drag, dt, count=20):
    """Snow in still air of the lattice's mean density (air: none, no jitter): sum w2 = sigma for
    every flake, so the drag (2.11) has a closed form."""
    return Scene.from_dict({"name": "foil", "time": {"dt": dt, "integrator": integrator},
                            "air": {"model": "none", "jitter": 0.0},
                            "snow": {"count": count, "drag": drag, "initial": "spawn",
                                     "spawn": {"min": [10, 28, 10], "max": [40, 31, 40]}}})


def test_stable_drag_is_the_closed_form():
    """u(t) = u_air + (u0 - u_air) e^{-kt} + g (1 - e^{-kt}) / k, k = b sigma, u_air = 0:
    the stable integrator matches it at every step (f32); paper's first-order error is larger."""
    b, dt, steps = 4.0, 0.1, 12
    errors = {}
    for integrator in ("stable", "paper"):
        scene = foil(integrator, b, dt)
        k = b * scene_sigma(scene)
        with Simulation(scene) as sim:
            snap = sim.snapshot()
            u0 = np.array([1.5, 0.8, -0.6])
            snap["snow_vel"][:] = u0
            sim.restore(snap)
            worst = 0.0
            for n in range(1, steps + 1):
                sim.step(1)
                t = n * dt
                want = u0 * np.exp(-k * t) + np.array([0, -GRAVITY, 0]) * (1 - np.exp(-k * t)) / k
                got = sim.snapshot()["snow_vel"]
                worst = max(worst, np.abs(got - want).max() / np.abs(want).max())
            errors[integrator] = worst
            assert sim.stats()["snow_respawned_ground"] == 0
    assert errors["stable"] < 2e-6
    assert errors["paper"] > 1e-2


@pytest.mark.parametrize("x, grows", [(1.9, False), (2.1, True)])
def test_paper_drag_overshoots_past_b_sigma_dt_2(x, grows):
    """(2.11) explicit: a velocity off the air's, e, becomes (1 - b sum w2 dt) e each step: it
    decays in alternating sign below b sum w2 dt = 2 and grows above it."""
    dt = 1 / 24
    sigma = scene_sigma(foil("paper", 1.0, dt))
    scene = foil("paper", x / (sigma * dt), dt)
    with Simulation(scene) as sim:
        snap = sim.snapshot()
        snap["snow_vel"][:, 0] = 0.1                       # horizontal: no gravity along x
        sim.restore(snap)
        sim.step(20)
        ux = sim.snapshot()["snow_vel"][:, 0]
    assert ux == pytest.approx(0.1 * (1 - x) ** 20, rel=1e-3)
    assert (np.abs(ux) > 0.1).all() == grows and (np.abs(ux) < 0.1).all() != grows


@pytest.mark.parametrize("model", MODELS)
def test_calm_fall_speed_matches_analytic(scene_path, model):
    scene = on(Scene.load(scene_path("calm")), model)
    snaps = run_snapshots(Simulation(scene), 240, 20, 12)
    v = np.mean([metrics.fall_speed(s, 8.0, 24.0) for s in snaps])
    assert v == pytest.approx(scene.snow.fall_speed, rel=0.10)
    horiz = np.mean([s["snow_vel"][:, [0, 2]].mean(axis=0) for s in snaps], axis=0)
    assert np.all(np.abs(horiz) < 0.05 * scene.snow.fall_speed)


def test_uniform_wind_air_reaches_target_and_snow_follows():
    target = np.array([3.0, 0.0, 0.0])
    scene = Scene.from_dict({"name": "uniform", "seed": 4, "air": {"viscosity": 2.0},
                             "snow": {"reaction": 0.0},
                             "wind": [{"type": "global", "velocity": target.tolist(), "relax": 0.5, "fraction": 1.0}]})
    snaps = run_snapshots(Simulation(scene), 240, 20, 12)
    air_vx = np.mean([s["air_vel"][s["air_kind"] == 0, 0].mean() for s in snaps])
    snow_vx = []
    for s in snaps:
        mid = (s["snow_pos"][:, 1] > 8) & (s["snow_pos"][:, 1] < 24)
        snow_vx.append(s["snow_vel"][mid, 0].mean())
    assert air_vx == pytest.approx(target[0], rel=0.10)
    assert np.mean(snow_vx) == pytest.approx(air_vx, rel=0.10)


def test_counts_fixed_particles_and_mover_path_over_1000_steps():
    scene = Scene.from_dict({
        "name": "everything", "seed": 3,
        "wind": [{"type": "global", "velocity": [-3, 0, 0], "relax": 1.0, "fraction": 0.2},
                 {"type": "local", "sphere": {"center": [26, 14, 26], "radius": 8}, "force": [0, 0, 1.0],
                  "gust": {"period": 4.0, "amplitude": 0.5}}],
        "buildings": [{"box": {"min": [24, 0, 16], "max": [28, 20, 36]}}],
        "movers": [{"path": [[2, 10, 6], [50, 14, 6], [50, 14, 46]], "speed": 6.0, "loop": True, "radius": 4.0},
                   {"path": [[6, 18, 44], [30, 18, 44]], "speed": 3.0, "loop": False}]})
    sim = Simulation(scene)
    before = sim.snapshot()
    fixed = before["air_kind"] != 0
    fixed &= before["air_kind"] != 3
    sim.step(1000)
    after = sim.snapshot()
    assert after["air_pos"].shape == before["air_pos"].shape
    assert after["snow_pos"].shape == (scene.snow.count, 3)
    assert np.array_equal(after["air_kind"], before["air_kind"])
    assert np.array_equal(after["air_pos"][fixed], before["air_pos"][fixed])      # exact
    assert np.all(after["air_vel"][fixed] == 0.0)
    size = scene.domain.size
    for p in (after["air_pos"], after["snow_pos"]):
        assert np.all(np.isfinite(p)) and np.all(p >= 0) and np.all(p <= size)
    # every mover particle sits at its path point plus its offset (NumPy twin of the kernel)
    movers = np.flatnonzero(after["air_kind"] == 3)
    lay = sim.layout
    for q in movers:
        m = scene.movers[lay.mover_id[q]]
        want, _ = path_point(np.asarray(m.path, float), m.speed, m.loop, sim.t)
        d = after["air_pos"][q] - (want + lay.mover_offset[q])
        d[[0, 2]] -= size[[0, 2]] * np.round(d[[0, 2]] / size[[0, 2]])
        assert np.linalg.norm(d) < 1e-4
    stats = sim.stats()
    assert stats["finite"] and stats["snow_respawned_ground"] > 0


def test_repulsion_conserves_momentum_in_a_periodic_box():
    scene = Scene.from_dict({"name": "box", "seed": 9, "domain": {"cells": [10, 10, 10], "fixed_layers": []},
                             "snow": {"count": 0}})
    sim = Simulation(scene)
    snap = sim.snapshot()
    rng = np.random.default_rng(0)
    snap["air_vel"] = rng.normal(0.0, 0.3, snap["air_vel"].shape) + [0.2, 0.0, -0.1]
    snap["air_pos"] = snap["air_pos"] + rng.normal(0.0, 0.2, snap["air_pos"].shape)
    snap["air_pos"][:, 1] = 10.0 + 0.5 * snap["air_pos"][:, 1]   # squeezed: strong forces, away from y faces
    sim.restore(snap)
    p0 = sim.snapshot()["air_vel"].sum(axis=0)
    scale = np.abs(sim.snapshot()["air_vel"]).sum()
    for _ in range(3):
        sim.step(3)
        s = sim.snapshot()
        assert np.all(s["air_pos"][:, 1] > 0) and np.all(s["air_pos"][:, 1] < scene.domain.size[1])  # no clamp
        assert np.abs(s["air_vel"].sum(axis=0) - p0).max() / scale < 1e-5
    assert np.abs(s["air_vel"] - snap["air_vel"]).max() > 1e-2   # the particles did interact


@pytest.mark.parametrize("model", MODELS)
def test_building_stops_snow_and_shelters_its_lee(scene_path, model):
    scene = on(Scene.load(scene_path("building")), model)
    box = scene.buildings[0].box
    sim = Simulation(scene)
    sim.step(240)
    snaps = []
    for k in range(720):
        sim.step(1)
        s = sim.snapshot()
        assert not metrics.in_box(s["snow_pos"], box.min, box.max).any()
        if k % 6 == 0:
            snaps.append(s)
    assert sim.stats()["snow_respawned_collision"] > 0
    assert metrics.lee_ratio(snaps, box, "snow") < 0.95
    assert metrics.lee_ratio(snaps, box, "air") < 0.95


@pytest.mark.parametrize("model", MODELS)
def test_sealed_snow_fans_out_like_a_skirt(scene_path, model):
    """Seed 3.2.6: the falling column drags the air down; it spreads along the ground.

    The column first narrows (the air converges into the downdraft), then fans out near the
    ground, wider than where it was spawned. Without the reaction all slabs are alike.
    """
    scene = on(Scene.load(scene_path("sealed")), model)
    centre = (scene.snow.spawn.min[[0, 2]] + scene.snow.spawn.max[[0, 2]]) / 2
    snaps = run_snapshots(Simulation(scene), 240, 60, 12)
    spread = {slab: np.nanmean([metrics.radial_spread(s, centre, *slab) for s in snaps])
              for slab in ((0.0, 4.0), (8.0, 24.0), (24.0, 32.0))}
    ground, column, top = spread[(0.0, 4.0)], spread[(8.0, 24.0)], spread[(24.0, 32.0)]
    assert ground > top
    assert ground > 1.5 * column


@pytest.mark.parametrize("model", MODELS)
def test_mover_stirs_the_air_along_its_path(scene_path, model):
    scene = on(Scene.load(scene_path("mover")), model)
    snaps = run_snapshots(Simulation(scene), 480, 60, 6)
    near, far = [], []
    for s in snaps:
        p, v = metrics.free_air(s)
        v = np.linalg.norm(v, axis=1)
        near.append(v[(np.abs(p[:, 2] - 26) < 6) & (np.abs(p[:, 1] - 12) < 6)].mean())
        far.append(v[np.abs(p[:, 2] - 26) > 14].mean())
    assert np.mean(near) > 2.0 * np.mean(far)


@pytest.mark.parametrize("model", MODELS)
def test_global_wind_moves_all_the_air_its_way(scene_path, model):
    scene = on(Scene.load(scene_path("global_wind")), model)
    sim = Simulation(scene)
    sim.step(480)
    s = sim.snapshot()
    if model == "grid":      # every face is driven at fraction / relax: the whole air follows
        assert metrics.free_air(s)[1][:, 0].mean() < -0.5 * 4.0
        assert s["snow_vel"][:, 0].mean() < -1.0
        return
    free = s["air_kind"] == 0
    driven = sim.layout.wind_mask[free] != 0
    vx = s["air_vel"][free, 0]
    assert driven.mean() == pytest.approx(0.2, abs=0.01)
    assert vx[~driven].mean() < -0.5 * 4.0     # the undriven 80 % follow the wind
    assert s["snow_vel"][:, 0].mean() < -1.0


@pytest.mark.parametrize("model", MODELS)
def test_local_wind_grows_over_time(scene_path, model):
    scene = on(Scene.load(scene_path("local_wind")), model)
    sim = Simulation(scene)
    vz = []
    for _ in range(4):
        sim.step(48)
        vz.append(metrics.free_air(sim.snapshot())[1][:, 2].mean())
    assert vz[0] > 0 and vz[-1] > vz[0] * 1.3


def test_conventional_foil_falls_at_fall_speed_with_jitter():
    scene = Scene.from_dict({"name": "foil", "air": {"model": "none", "jitter": 0.5}, "snow": {"fall_speed": 1.5}})
    sim = Simulation(scene)
    assert sim.features == ["conventional_jitter"]
    snaps = run_snapshots(sim, 48, 10, 12)
    assert np.mean([metrics.fall_speed(s, 2, 30) for s in snaps]) == pytest.approx(1.5, rel=0.05)
    h = np.concatenate([s["snow_vel"][:, [0, 2]] for s in snaps])
    assert 0.02 < h.std() and abs(h.mean()) < 0.02


def test_features_are_only_what_the_scene_uses(scene_path):
    calm = Simulation(Scene.load(scene_path("calm")))
    for f in ("reaction", "buildings", "movers", "local_wind", "gusts", "walls"):
        assert f not in calm.features
    assert calm.air.movers is None and calm.snow.sums is None   # not allocated
    building = Simulation(Scene.load(scene_path("building")))
    assert {"buildings", "collision", "reaction", "global_wind"} <= set(building.features)
    assert building.air.movers is None


def test_reaction_sums_agree_between_cpu_chunks_and_gpu_atomics(scene_path, monkeypatch):
    """The GPU path sums the reaction with float atomics; run here on the CPU, it must give the
    forces of the CPU path (serial chunks added in order) up to f32 summation order."""
    scene = Scene.load(scene_path("building")).replace(**{"snow.count": 3000})
    forces = []
    for atomic in (False, True):
        monkeypatch.setattr(Snow, "force_atomic", atomic)
        with Simulation(scene) as sim:
            assert sim.snow.atomic == atomic and (sim.snow.sums.chunks > 1) != atomic
            sim.step(3)
            forces.append(sim.snapshot()["air_force"])
    scale = np.abs(forces[0]).max()
    assert scale > 0
    np.testing.assert_allclose(forces[1], forces[0], rtol=1e-3, atol=1e-4 * scale)


def test_gpu_code_paths_run_on_the_cpu_give_the_cpu_statistics(scene_path, monkeypatch):
    """The GPU configuration (parallel scan and atomic scatter in the binning, atomic repulsion and
    reaction sums)
    run on the CPU: over 8 s of the building scene the snow's fall speed and drift, and the air's
    mean wind, agree with the CPU path's. Float sums in another order make the runs part ways, so
    the agreement is statistical."""
    scene = Scene.load(scene_path("building")).replace(**{"snow.count": 4000})
    out = []
    for gpu in (False, True):
        monkeypatch.setattr(Bins, "force_parallel", gpu)
        monkeypatch.setattr(Snow, "force_atomic", gpu)
        monkeypatch.setattr(ParticleAir, "force_atomic", gpu)
        with Simulation(scene) as sim:
            assert sim.air.bins.parallel == gpu and sim.snow.atomic == gpu and sim.air.atomic == gpu
            snaps = run_snapshots(sim, 96, 8, 12)
        free = [s["air_kind"] == 0 for s in snaps]
        out.append((np.mean([metrics.fall_speed(s, 4, 28) for s in snaps]),
                    np.mean([s["snow_vel"][:, 0].mean() for s in snaps]),
                    np.mean([s["air_vel"][f, 0].mean() for s, f in zip(snaps, free)])))
    (fall0, drift0, wind0), (fall1, drift1, wind1) = out
    assert drift0 < -0.3 and wind0 < -0.3                 # the wind blows to the left, snow follows
    assert fall1 == pytest.approx(fall0, rel=0.05)
    assert drift1 == pytest.approx(drift0, rel=0.1) and wind1 == pytest.approx(wind0, rel=0.1)


def test_snapshots_name_flakes_by_their_original_index_across_sorts(scene_path):
    """The flakes are reordered in memory every SORT_EVERY steps; snapshots are not, and
    restore() takes a snapshot back whatever the memory order."""
    with Simulation(Scene.load(scene_path("global_wind"))) as sim:
        sim.step(4 * SORT_EVERY)
        a, order_a = sim.snapshot(), sim.snow.order()
        sim.step(1)                                   # begins with a sort
        b, order_b = sim.snapshot(), sim.snow.order()
        assert not np.array_equal(order_a, order_b)   # the memory order did change
        moved = np.linalg.norm(b["snow_pos"] - a["snow_pos"], axis=1)
        assert np.median(moved) < 0.3                 # the same flake, one step later
        sim.restore(a)
        again = sim.snapshot()
        for k in ("air_pos", "air_vel", "snow_pos", "snow_vel"):
            assert np.allclose(again[k], a[k], atol=1e-6), k


@pytest.mark.parametrize("name", data.SEED_SCENES)
def test_each_scene_runs_500_steps_finite(scene_path, name):
    sim = Simulation(Scene.load(scene_path(name)))
    sim.step(500)
    st = sim.stats()
    assert st["finite"] and st["steps"] == 500
    assert st["snow_respawned_ground"] > 0


def test_gust_by_hand_pushes_only_the_air_near_the_point(scene_path):
    sim = Simulation(Scene.load(scene_path("calm")))
    before = sim.snapshot()
    centre, radius = np.array([26.0, 14.0, 26.0]), 8.0
    sim.air.push(centre, np.array([5.0, 0.0, 0.0]), radius)
    after = sim.snapshot()
    free = after["air_kind"] == 0
    r = np.linalg.norm(before["air_pos"] - centre, axis=1)
    dv = after["air_vel"][:, 0] - before["air_vel"][:, 0]
    assert np.all(dv[free & (r < radius)] > 0) and np.allclose(dv[free & (r < radius)], 5 * (1 - r[free & (r < radius)] / radius), atol=1e-5)
    assert np.all(dv[~free | (r >= radius)] == 0)
