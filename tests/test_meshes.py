"""Mesh buildings and terrain in the simulation: no flake is ever inside a mesh (checked with trimesh's
containment) or under the terrain, the air meets the mesh (fixed particles inside it, solid cells), a
pitched roof takes snow where it faces up and sheds it by the angle of repose."""
import imageio.v3 as iio
import numpy as np
import pytest
import trimesh

from taichi_snow.geometry.solids import Solids
from taichi_snow.grid.grid_air import building_cells
from taichi_snow.scene import Scene
from taichi_snow.simulation import Simulation


def gable(width, depth, wall, pitch):
    """A closed house, ridge along x, floor at y = 0, centred on the origin in x and z."""
    rise = 0.5 * depth * np.tan(np.radians(pitch))
    x, z = 0.5 * width, 0.5 * depth
    pts = [(sx * x, h, sz * z) for h in (0.0, wall) for sx in (-1, 1) for sz in (-1, 1)]
    pts += [(sx * x, wall + rise, 0.0) for sx in (-1, 1)]
    return trimesh.convex.convex_hull(np.array(pts))


def bump(n=24, top=1.0):
    """A 16-bit heightmap with one round hill in the middle (white = top)."""
    u = (np.arange(n) + 0.5) / n
    X, Z = np.meshgrid(u, u)
    return np.rint(65535 * top * np.exp(-((X - 0.3) ** 2 + (Z - 0.5) ** 2) / 0.02)).astype(np.uint16)


def scene(tmp_path, body, name="m"):
    path = tmp_path / f"{name}.yaml"
    path.write_text(f"name: {name}\nseed: 3\ndomain: {{cells: [12, 6, 12], spacing: 2.0}}\n" + body)
    return Scene.load(path)


@pytest.fixture
def village(tmp_path):
    gable(8.0, 6.0, 3.0, 45.0).export(tmp_path / "house.obj")
    iio.imwrite(tmp_path / "bump.png", bump())
    return ("terrain: {heightmap: bump.png, height: 2.0}\n"
            "buildings:\n  - {mesh: house.obj, position: [14, -0.2, 12], rotate: 20}\n"
            "snow: {count: 4000, fall_speed: 1.5}\n"
            "wind:\n  - {type: global, velocity: [3.0, 0, 0.5], relax: 2.0, fraction: 1.0}\n")


def placed(sim):
    return [m for _, m in sim.solids.placed]


def assert_outside(sim, snap):
    p = snap["snow_pos"]
    for m in placed(sim):
        inside = m.contains(p)
        assert not inside.any(), f"{inside.sum()} flakes inside the mesh, e.g. {p[inside][:3]}"
    g = sim.solids.ground(p[:, 0], p[:, 2])
    assert np.all(p[:, 1] >= g - 1e-4), f"a flake {float((g - p[:, 1]).max()):.3g} m under the terrain"


@pytest.mark.parametrize("cover", [False, True], ids=["respawn", "cover"])
def test_no_flake_is_ever_inside_the_mesh_or_under_the_terrain(tmp_path, village, cover):
    body = village + ("cover: {cell: 0.5, rate: 30, accelerate: 200}\n" if cover else "")
    with Simulation(scene(tmp_path, body)) as sim:
        m = placed(sim)[0]
        snap = sim.snapshot()
        kind, air = snap["air_kind"], snap["air_pos"]
        solid_air = kind == 2
        assert solid_air.sum() > 10 and m.contains(air[solid_air]).all()     # the mesh's fixed particles
        assert not m.contains(air[kind == 0]).any()                           # no free air inside it
        g = sim.solids.ground(air[:, 0], air[:, 2])
        assert np.all(kind[air[:, 1] < g] != 0)                                # air under the hill is fixed
        assert_outside(sim, snap)
        for _ in range(12):
            sim.step(6)
            assert_outside(sim, sim.snapshot())
        st = sim.stats()
        assert st["finite"]
        if cover:        # the flakes met the house and landed on it and on the hill
            assert st["cover_mass_error"] == 0.0 and st["snow_respawned_collision"] == 0
            top, base = sim.snapshot()["cover_depth"], sim.cover.base.to_numpy()
            roof = base > 2.5
            assert roof.sum() > 50 and top[roof].sum() > 0
        else:            # the house and the hill stopped flakes
            assert st["snow_respawned_collision"] > 20 and st["snow_respawned_ground"] > 100


def test_a_box_shaped_mesh_makes_the_boxs_solid_cells(tmp_path):
    box = trimesh.creation.box(extents=(6.0, 4.0, 8.0))
    box.apply_translation([11.0, 2.0, 12.0])
    box.export(tmp_path / "block.obj")
    s = scene(tmp_path, "air: {model: grid}\nbuildings:\n  - {mesh: block.obj}\n")
    solids = Solids.build(s)
    shape, h = (12, 6, 12), (2.0, 2.0, 2.0)
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).reshape(-1, 3)
    from_mesh = solids.solid((idx + 0.5) * 2.0).reshape(shape)
    from_box = building_cells([((8.0, 0.0, 8.0), (14.0, 4.0, 16.0))], shape, h)
    assert from_box.sum() == 3 * 2 * 4 and np.array_equal(from_mesh, from_box)
    # the collision surface: within one pitch outside the true faces, never inside them
    pts, face = box.sample(2000, return_index=True)
    out = pts + box.face_normals[face] * solids.pitch * 1.01
    assert np.all(solids.distance(pts) <= 0.0) and np.all(solids.distance(out) > 0.0)


def test_a_pitched_roof_takes_snow_where_it_faces_up_and_sheds_it_past_repose(tmp_path):
    """Calm air: a 15-degree roof gains about what open ground gains; a 60-degree roof (past the
    40-degree repose) stays nearly bare over its slopes and its snow piles at the eaves and below."""
    gable(8.0, 6.0, 3.0, 15.0).export(tmp_path / "low.obj")
    gable(8.0, 6.0, 3.0, 60.0).export(tmp_path / "steep.obj")
    body = ("air: {model: none, jitter: 0.0}\n"
            "snow: {count: 20000, fall_speed: 3.0, initial: column}\n"
            "buildings:\n  - {mesh: low.obj, position: [6, 0, 6]}\n  - {mesh: steep.obj, position: [16, 0, 16]}\n"
            "cover: {cell: 0.5, rate: 20, accelerate: 600, repose: 40}\n")
    with Simulation(scene(tmp_path, body)) as sim:
        sim.step(240)
        top = sim.snapshot()["cover_depth"]
        c = (np.arange(48) + 0.5) * 0.5
        X, Z = np.meshgrid(c, c, indexing="ij")
        h0 = top[sim.cover.open & ((X - 11) ** 2 + (Z - 11) ** 2 > 40)].mean()     # open ground away from both
        assert h0 > 0.05
        low_roof = (np.abs(X - 6) < 3.0) & (np.abs(Z - 6) < 2.0)                  # the slopes, not the eaves
        steep_roof = (np.abs(X - 16) < 3.0) & (np.abs(Z - 16) < 2.0)
        assert top[low_roof].mean() == pytest.approx(h0, rel=0.3)
        assert top[steep_roof].mean() < 0.2 * h0
        assert sim.stats()["cover_mass_error"] == 0.0


def test_the_lee_of_a_hill_is_sheltered(tmp_path):
    """Wind over a 6 m ridge across the domain (grid air, the accuracy reference): the lowest fluid
    cells over the lee slope are far calmer than the open ground upwind and than the windward slope,
    and the crest is faster than the open ground (the flow speeds up over it)."""
    u = (np.arange(48) + 0.5) / 48
    ridge = np.exp(-((np.meshgrid(u, np.arange(16))[0] - 0.33) / 0.07) ** 2)   # crest at x = 16 m
    iio.imwrite(tmp_path / "ridge.png", np.rint(65535 * ridge).astype(np.uint16))
    (tmp_path / "ridge.yaml").write_text(
        "name: ridge\ndomain: {cells: [24, 8, 8], spacing: 2.0}\nair: {model: grid, advection: maccormack}\n"
        "snow: {count: 0}\nterrain: {heightmap: ridge.png, height: 6.0}\n"
        "wind:\n  - {type: global, velocity: [5.0, 0, 0], relax: 2.0, fraction: 1.0}\n")
    with Simulation(Scene.load(tmp_path / "ridge.yaml")) as sim:
        sim.step(160)
        snap = sim.snapshot()
    v, solid = snap["grid_vel"], snap["grid_solid"]
    low = np.argmax(~solid[:, :, 0], axis=1)                 # the lowest fluid cell of each x column
    assert low.max() >= 2 and low[0] == 0                    # the ridge stands 3 cells high, the open ground is flat
    speed = np.array([v[i, low[i], :, 0].mean() for i in range(v.shape[0])])     # along the wind, cell i at x = 2i + 1
    open_ground, windward, crest, lee = speed[0:3].mean(), speed[5:7].mean(), speed[7:9].max(), speed[9:12].mean()
    assert lee < 0.3 * open_ground and lee < 0.5 * windward, np.round(speed, 2)
    assert crest > open_ground, np.round(speed, 2)
