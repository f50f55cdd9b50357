"""The snow cover (scene section cover:, taichi_snow/cover/): the calm snowfall rate, roofs and the
sheltered ground under a canopy, exact mass conservation, flakes never inside a box, sliding."""
import math
import pathlib

import numpy as np
import pytest

from taichi_snow.cover import budget
from taichi_snow.scene import Scene, SceneError
from taichi_snow.simulation import Simulation

KEEP_TAICHI = True     # module-scoped fixtures hold Simulations: no fresh runtime per test (conftest)
pytestmark = pytest.mark.xdist_group("cover")   # ... and one worker builds them, once (--dist loadgroup)

SCENES = pathlib.Path(__file__).resolve().parents[1] / "scenes"
SIZE = 52.0
ROOF = {"min": [8, 0, 8], "max": [20, 12, 20]}          # a block standing on the ground
CANOPY = {"min": [30, 6, 28], "max": [46, 8, 44]}       # raised: the ground under it is sheltered


def calm_scene(**cover):
    """No air (straight fall at fall_speed), a block and a canopy; 10 minutes of snowfall a second."""
    return Scene.from_dict({
        "name": "calm-cover", "seed": 3,
        "time": {"dt": 0.1},
        "air": {"model": "none", "jitter": 0.0},
        "snow": {"count": 6000, "fall_speed": 2.0, "initial": "spawn"},
        "buildings": [{"box": ROOF}, {"box": CANOPY}],
        "cover": {"cell": 2.0, "rate": 3.0, "accelerate": 600.0, **cover},
    })


def steady(sim, seed=1):
    """Calm air's steady state, put in the flakes: each at a time-uniform point of its fall from a
    spawn height to the surface under it, with the falls length-biased (a longer fall holds its
    flake longer) and no flake under a roof."""
    rng = np.random.default_rng(seed)
    lo, hi = sim.scene.snow.spawn.min, sim.scene.snow.spawn.max
    base, cell, n = sim.snapshot()["cover_base"], sim.cover.cell, sim.snow.count
    pos = np.zeros((0, 3))
    while len(pos) < n:
        p = lo + rng.random((4 * n, 3)) * (hi - lo)
        s = base[np.minimum((p[:, 0] // cell[0]).astype(int), base.shape[0] - 1),
                 np.minimum((p[:, 2] // cell[1]).astype(int), base.shape[1] - 1)]
        keep = rng.random(len(p)) < (p[:, 1] - s) / hi[1]
        p, s = p[keep], s[keep]
        p[:, 1] = s + (p[:, 1] - s) * rng.random(len(p))
        pos = np.vstack([pos, p])
    vel = np.tile([0.0, -sim.scene.snow.fall_speed, 0.0], (n, 1))
    sim.restore({"snow_pos": pos[:n], "snow_vel": vel})


@pytest.fixture(scope="module")
def calm():
    """The calm scene from its steady state: 2 s, then 20 s more."""
    sim = Simulation(calm_scene())
    steady(sim)
    sim.step(20)
    before = sim.snapshot()
    sim.step(200)
    yield sim, before, sim.snapshot()
    sim.close()



def test_calm_particle_air_gains_the_rate_too():
    """On the particle air at rest (viscosity 2 keeps the lattice still), from a full sky: after the
    column has filled (32 m at 2 m/s), 20 s of calm snowfall raise open flat ground by `rate`
    within 10 % (measured: 2 % over), and the depth's coefficient of variation shrinks as flakes
    land (measured 0.19 -> 0.13)."""
    s = Scene.from_dict({"name": "calm-particles", "seed": 3, "air": {"model": "particles", "viscosity": 2.0},
                         "snow": {"count": 6000, "fall_speed": 2.0, "initial": "column"},
                         "cover": {"cell": 2.0, "rate": 3.0, "accelerate": 600.0}})
    with Simulation(s) as sim:
        sim.step(24 * 20)
        a, t0 = sim.snapshot()["cover_depth"], sim.t
        sim.step(24 * 20)
        b, t1 = sim.snapshot()["cover_depth"], sim.t
        assert sim.stats()["cover_mass_error"] == 0.0
    rate = (b - a).mean() / (t1 - t0)
    assert rate == pytest.approx(3.0 / 100 / 3600 * 600, rel=0.10)
    assert b.std() / b.mean() < 0.85 * a.std() / a.mean()

def test_budget_is_the_calm_flux():
    """Each flake carries rate * A * fall / (count * v), fall from the spawn box's middle (30 m)
    to the mean surface under it (the block's 6 x 6 columns at 12 m, the canopy's 8 x 8 at 8 m);
    the quanta split it finely enough."""
    s = calm_scene()
    b = budget.plan_for(s)
    rate = 3.0 / 100 / 3600 * 600.0                      # m per simulated second
    fall = 30.0 - (36 * 12.0 + 64 * 8.0) / 26 ** 2
    assert b.rate == pytest.approx(rate)
    assert b.flake_volume == pytest.approx(rate * SIZE * SIZE * fall / (6000 * 2.0))
    assert b.shape == (26, 26) and b.cell == (2.0, 2.0)
    assert b.quanta == budget.QUANTA_PER_FLAKE and b.capacity >= 32.0


def test_calm_rate_on_open_ground(calm):
    """Open flat ground gains `rate` cm per hour of snowfall, in steady state (4 %: the landings
    in 20 s are ~3000, so their count varies by ~2 %)."""
    sim, before, after = calm
    c = sim.cover
    gain = (after["cover_depth"] - before["cover_depth"])[c.open].mean()          # m in 20 s
    cm_per_hour = gain * 100 / (20.0 * 600.0 / 3600.0)
    assert cm_per_hour == pytest.approx(3.0, rel=0.04)
    # the depth's coefficient of variation over open ground shrinks as flakes land (~1/sqrt(landings))
    cv = [d[c.open].std() / d[c.open].mean() for d in (before["cover_depth"], after["cover_depth"])]
    assert cv[1] < 0.5 * cv[0]


def test_roof_whitens_and_the_canopy_shelters(calm):
    """A roof in calm air gains what open ground does; the ground under a canopy gains nothing
    (its columns away from the canopy's edge), while the canopy's top whitens."""
    sim, _, snap = calm
    top, ground, base = snap["cover_depth"], snap["ground_depth"], snap["cover_base"]
    cols = (np.arange(26) + 0.5) * 2.0
    x, z = np.meshgrid(cols, cols, indexing="ij")
    roof = (x > 8) & (x < 20) & (z > 8) & (z < 20)                 # its 6 x 6 columns
    canopy = (x > 30) & (x < 46) & (z > 28) & (z < 44)             # 8 x 8
    under = (x > 32) & (x < 44) & (z > 30) & (z < 42)              # less the ring at its edge
    open_mean = top[sim.cover.open].mean()
    assert np.allclose(base[roof], 12.0) and np.allclose(base[canopy], 8.0)
    assert roof.sum() == 36 and canopy.sum() == 64
    # ~500 and ~900 landings: 3 sigma of their counts is 14 % and 10 %
    assert top[roof].mean() == pytest.approx(open_mean, rel=0.15)
    assert top[canopy].mean() == pytest.approx(open_mean, rel=0.15)
    assert ground[under].max() == 0.0
    assert ground[sim.cover.open].mean() == pytest.approx(open_mean)


def test_mass_is_conserved_exactly(calm):
    """Snow on the cover + snow the flakes carry = snowfall delivered, in whole quanta: exactly."""
    sim, _, _ = calm
    st = sim.stats()
    assert st["cover_mass_error"] == 0.0
    assert st["snow_deposited"] > 5000
    assert sim.cover.quanta_held() == st["snow_deposited"] * sim.cover.quanta
    assert st["cover_volume_m3"] == pytest.approx(
        st["snow_deposited"] * budget.plan_for(sim.scene).flake_volume, rel=1e-9)
    assert st["cover_mass_kg"] == pytest.approx(st["cover_volume_m3"] * 100.0)
    assert np.isfinite(st["cover_mean_depth_m"]) and st["cover_max_depth_m"] > st["cover_mean_depth_m"] > 0


def test_the_ceilings_skip_only_flakes_that_touch_nothing(calm):
    """A flake above its tile's ceiling skips the touch. Each tile's ceiling is the highest surface
    level of its columns, or a box's top where the box reaches into the tile; and a run with the skip
    disabled (every ceiling at infinity) lands the same flakes in the same places, bit for bit."""
    from taichi_snow.cover.ceiling import TILE
    sim, _, _ = calm
    c = sim.cover
    top = c.ceiling.top.to_numpy()
    level = c.level.to_numpy()[..., 0]
    span = TILE * c.cell[0]
    for (i, k), t in np.ndenumerate(top):
        h = level[i * TILE:(i + 1) * TILE, k * TILE:(k + 1) * TILE].max()
        x0, z0 = i * span, k * span
        reach = [b["max"][1] for b in (ROOF, CANOPY) if b["min"][0] <= x0 + span and b["max"][0] >= x0
                 and b["min"][2] <= z0 + span and b["max"][2] >= z0]
        assert t == pytest.approx(max([h] + reach)), (i, k)
    assert top.min() < ROOF["max"][1] - 5.0             # the open ground's tiles: far under the roof
    runs = []
    for skip in (True, False):
        s = Simulation(calm_scene())
        steady(s, seed=2)
        if not skip:
            s.cover.ceiling.fixed.from_numpy(np.full(s.cover.ceiling.shape, 1e30, np.float32))
            s.cover.freeze()
        s.step(40)
        runs.append(s.snapshot())
        s.close()
    for name in ("cover_depth", "ground_depth", "snow_pos", "snow_vel"):
        assert np.array_equal(runs[0][name], runs[1][name]), name
    assert runs[0]["cover_depth"].max() > 0


@pytest.fixture(scope="module", params=["particles", "grid"])
def windy(request):
    """The building scene in its wind, with a cover, on either air model."""
    scene = Scene.load(SCENES / "building.yaml", overrides={"air.model": request.param})
    scene = Scene.from_dict(dict(scene.to_dict(), cover={"cell": 1.0, "accelerate": 600.0}))
    sim = Simulation(scene)
    sim.step(240)
    yield sim
    sim.close()


def test_no_flake_inside_a_box_and_none_respawned_by_a_face(windy):
    """Flakes that reach a face do not stick and are not respawned: put back on the face, they go on
    in the wind. None is ever inside the box; the cover still balances exactly."""
    snap, st = windy.snapshot(), windy.stats()
    b = windy.scene.buildings[0].box
    assert not np.any(b.contains(snap["snow_pos"]))
    assert st["snow_respawned_collision"] == 0
    assert st["cover_mass_error"] == 0.0
    assert st["finite"]
    roof = snap["cover_base"] > 0
    assert roof.any() and snap["cover_depth"][roof].max() > 0      # some snow reached the roof


def settle_sim(repose=40.0):
    """A tiny calm scene whose flakes never land during the test (spawned high, slow), for the slide."""
    return Simulation(Scene.from_dict({
        "name": "slide", "time": {"dt": 0.01},
        "domain": {"cells": [8, 8, 8], "spacing": 1.0},
        "air": {"model": "none", "jitter": 0.0},
        "snow": {"count": 1, "fall_speed": 0.01, "initial": "spawn"},
        "buildings": [{"box": {"min": [0, 0, 0], "max": [3, 4, 8]}}],
        "cover": {"cell": 0.5, "repose": repose, "rate": 0.1, "accelerate": 1.0},
    }))


def test_sliding_reaches_the_angle_of_repose_and_spills_off_the_roof():
    """A tall pile of snow on open ground and one on the roof's edge: after sliding, no surface is
    steeper than repose between open columns (within one settle share), no roof column holds more
    at the edge than repose allows, the spilled snow lies below the edge, and not a quantum is lost."""
    sim = settle_sim()
    c = sim.cover
    top = c.top.to_numpy()
    pile = int(2.0 / c.dq)                      # 2 m of snow in one column
    top[12, 8] = pile                           # open ground (x = 6.25 m)
    top[5, 8] = pile                            # the roof's edge column (x = 2.75 m; the roof ends at 3)
    c.top.from_numpy(top)
    total = c.quanta_held()
    for _ in range(1500):
        sim.run_phase("cover")
    top = c.top.to_numpy().astype(float) * c.dq
    h = top + sim.snapshot()["cover_base"]
    tan = math.tan(math.radians(40.0))
    assert c.quanta_held() == total
    open_cols = np.arange(6, 16)
    slope = max(np.abs(np.diff(h[open_cols, :], axis=0)).max(), np.abs(np.diff(h[open_cols, :], axis=1)).max()) / 0.5
    assert slope <= tan * 1.05
    assert top[5, :].max() <= tan * 0.5 * 1.05          # the edge column sheds what stands over repose
    assert top[6, 8] > 0.05                              # onto the ground below the edge
    assert top[:6].sum() < pile * c.dq                   # the roof kept less than it was given


def test_no_sliding_at_90_degrees():
    sim = settle_sim(repose=90.0)
    assert sim.cover.flow is None and not sim.cover.slides
    sim.close()


@pytest.mark.parametrize("cover, key", [
    ({"cell": 0.0}, "cover.cell"),
    ({"cell": 0.001}, "cover.cell"),
    ({"repose": 95}, "cover.repose"),
    ({"density": 5}, "cover.density"),
    ({"rate": -1}, "cover.rate"),
    ({"colour": "white"}, "cover.colour"),
])
def test_bad_cover_keys_name_the_key(cover, key):
    with pytest.raises(SceneError) as e:
        Scene.from_dict({"name": "bad", "cover": cover})
    assert key in str(e.value)


def test_a_cover_needs_snow():
    with pytest.raises(SceneError) as e:
        Scene.from_dict({"name": "bad", "snow": {"count": 0}, "cover": {}})
    assert "snow.count is 0" in str(e.value)


def test_no_cover_builds_nothing(scene_path):
    scene = Scene.load(scene_path("building"))
    assert scene.cover is None
    assert "cover" not in Scene.from_dict(scene.to_dict()).to_dict()


def test_cli_writes_the_height_map_and_the_plot(tmp_path, capsys):
    """simulate --cover-out F.png (16-bit millimetres, rows along z) and F.npy (metres) hold the same
    map as the snapshot; --cover-plot draws it; a scene without a cover is a flag error (exit 2)."""
    import imageio.v3 as iio
    from taichi_snow import cli
    scene = tmp_path / "c.yaml"
    scene.write_text("name: c\ntime: {dt: 0.1}\nair: {model: none, jitter: 0}\nsnow: {count: 3000, fall_speed: 4}\n"
                     "buildings:\n  - {box: {min: [20, 0, 20], max: [30, 10, 30]}}\n"
                     "cover: {cell: 4.0, accelerate: 36000}\n")
    png, npy, plot = tmp_path / "h.png", tmp_path / "h.npy", tmp_path / "p.png"
    assert cli.main(["simulate", str(scene), "--steps", "40", "--cover-out", str(png), "--json"]) == 0
    assert cli.main(["simulate", str(scene), "--steps", "40", "--cover-out", str(npy), "--cover-plot", str(plot),
                     "--json"]) == 0
    st = __import__("json").loads(capsys.readouterr().out.strip().splitlines()[-1])
    depth = np.load(npy)
    assert depth.shape == (13, 13) and depth.max() == pytest.approx(st["cover_max_depth_m"])
    img = iio.imread(png)
    assert img.dtype == np.uint16 and img.shape == (13, 13)
    assert np.array_equal(img, np.rint(depth * 1000).astype(np.uint16).T[::-1])   # the same run, replayed
    assert depth[1:3].mean() > 0.05
    pic = iio.imread(plot)
    assert pic.ndim == 3 and pic.std() > 10                 # a picture, not a blank
    assert cli.main(["simulate", "calm", "--steps", "1", "--cover-out", str(png)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--cover-out" in err[0] and "no snow cover" in err[0]
    assert cli.main(["simulate", str(scene), "--steps", "1", "--cover-plot", str(tmp_path / "p.jpg")]) == 2
