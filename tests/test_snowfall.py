"""The flake count samples the snow and does not weigh it (taichi_snow/snowfall.py): each flake's
alpha_b is the snowfall's mass shared by the flakes, so 1k and 64k flakes give the same air, and a
million flakes of real snowfall leave the wind at its speed; `snow.reaction` keeps the seed's meaning."""
import numpy as np
import pytest

from taichi_snow import data, metrics, snowfall
from taichi_snow.bench import speed
from taichi_snow.bench.lee import lee_box
from taichi_snow.cover import budget
from taichi_snow.physics import RHO_AIR
from taichi_snow.scene import Scene
from taichi_snow.simulation import Simulation

BUILDING = Scene.load(data.scene_path("building"))


def physical(scene, **changes):
    """The scene with the snow's mass from its concentration, not the seed's alpha_b per flake."""
    return scene.replace(**{"snow.reaction": None, **changes})


def test_alpha_b_is_the_concentration_times_the_fall_volume_shared_by_the_flakes():
    # flat ground, the default spawn box (the top layer): A = 52 x 52 m, fall = 32 - 2 m to y = 0
    sc = physical(BUILDING.replace(buildings=[]), **{"snow.concentration": 0.3, "snow.count": 2000})
    want = 0.3 * (52 * 52) * (32 - 2) / (2000 * RHO_AIR * 4.0 ** 3)
    assert snowfall.alpha_b(sc) == pytest.approx(want, rel=1e-12)
    # alpha_b x count is the snow's mass: the same at every count
    masses = {n: snowfall.alpha_b(sc.replace(**{"snow.count": n})) * n for n in (1, 1000, 10**6)}
    assert np.allclose(list(masses.values()), masses[1], rtol=1e-12)
    assert snowfall.loading(sc) == 0.3
    # the seed's meaning where snow.reaction is given: per flake, whatever the count
    seed = sc.replace(**{"snow.reaction": 0.05, "snow.concentration": None, "snow.count": 10**6})
    assert snowfall.alpha_b(seed) == 0.05
    assert snowfall.loading(seed) == pytest.approx(0.05 * 10**6 * RHO_AIR * 64 / (52 * 52 * 30))


def test_the_default_snowfall_is_the_covers_and_its_snow_is_the_covers_snow():
    # no cover: the cover's default snowfall, 2 cm/h of 100 kg/m^3 snow falling at 1 m/s
    assert snowfall.concentration(physical(BUILDING)) == pytest.approx(100 * 0.02 / 3600 / 1.0)
    # with a cover, a flake's reaction mass is the settled snow it carries to the cover (its
    # budget, without the `accelerate` that scales only the snow left behind), roofs included
    sc = Scene.from_dict(covered(BUILDING))
    b = budget.plan_for(sc)
    flake_kg = snowfall.alpha_b(sc) * RHO_AIR * sc.domain.spacing ** 3
    assert flake_kg == pytest.approx(150.0 * b.flake_volume / 60.0, rel=1e-9)
    # a faster fall leaves less snow in the air
    slow, fast = (snowfall.concentration(physical(BUILDING, **{"snow.fall_speed": v})) for v in (0.5, 2.0))
    assert slow == pytest.approx(4 * fast)


def covered(scene):
    """The building scene with a cover and no snow.reaction, as a scene file would give it."""
    return {"name": "covered", "domain": {"cells": list(scene.domain.cells), "spacing": scene.domain.spacing},
            "snow": {"count": scene.snow.count, "fall_speed": scene.snow.fall_speed},
            "buildings": [{"box": {"min": b.box.min.tolist(), "max": b.box.max.tolist()}} for b in scene.buildings],
            "cover": {"rate": 3.0, "density": 150.0, "accelerate": 60.0, "cell": 2.0}}


def lee_speed(scene, settle=240, samples=40):
    """The mean air speed just behind the block (bench lee's box), over `samples` snapshots 6 steps apart."""
    lo, hi = lee_box(scene.buildings[0].box)
    out = []
    with Simulation(scene) as sim:
        sim.step(settle)
        for _ in range(samples):
            sim.step(6)
            p, v = metrics.free_air(sim.snapshot())
            out.append(np.linalg.norm(v[metrics.in_box(p, lo, hi)], axis=1).mean())
    return float(np.mean(out))


@pytest.mark.slow      # three building runs, one of 64k flakes: ~15 s on particles, ~45 s on the grid
@pytest.mark.parametrize("model", ["particles", "grid"])
def test_1k_and_64k_flakes_of_the_same_snowfall_give_the_same_lee(model):
    """A dense snowfall (0.2 kg/m^3, a mass loading of 0.16) moves the lee's air by 15-25 %
    (measured: particles 2.19 -> 1.87 m/s, grid 1.86 -> 2.31); the same snowfall on 64x more
    flakes moves it the same (measured within 1.4 % and 3.3 %), where the seed's alpha_b per flake
    would weigh the snow 64x more."""
    sc = physical(BUILDING, **{"air.model": model, "snow.concentration": 0.2})
    none = lee_speed(sc.replace(**{"snow.concentration": 0.0}))
    few = lee_speed(sc.replace(**{"snow.count": 1000}))
    many = lee_speed(sc.replace(**{"snow.count": 64000}))
    assert abs(few - none) > 0.1 * none          # the reaction matters here, so the comparison can fail
    assert abs(many - few) <= 0.05 * few, (none, few, many)


@pytest.mark.slow      # 1M flakes on a 32x16x32 grid, 168 + 48 steps: ~35 s
def test_a_million_flakes_of_real_snowfall_leave_the_wind_at_its_speed():
    """The building's 4 m/s target-velocity wind on a grid with a million flakes. With the physical
    default (the snowfall's 5.6e-4 kg/m^3) after 7 s the fastest air is near the wind (measured 4.0
    m/s at 6 s, 4.9 at 12 s: the wind still spinning up, plus the block's speed-up) and each step
    needs one substep; the seed's alpha_b = 0.05 on each of
    the million flakes (600 kg/m^3 of snow) drives the air to 14 m/s within 2 s."""
    sc = speed.grid_sized((32, 16, 32), 1_000_000)
    assert sc.snow.reaction is None
    with Simulation(sc) as sim:
        start = sim.snapshot()
        sim.step(168)
        _, v = metrics.free_air(sim.snapshot())
        fastest = np.linalg.norm(v, axis=1).max()
        assert 3.5 < fastest < 6.0 and sim.substeps_taken == 168
        # the same Simulation from the start again (alpha_b is a field, not compiled in), the seed's alpha_b
        sim.restore(start)
        for f in sim.air.fluid.u:
            f.fill(0.0)
        sim.snow.alpha_b[None] = 0.05
        sim.step(48)
        _, v = metrics.free_air(sim.snapshot())
        assert np.linalg.norm(v, axis=1).max() > 10.0


def test_check_prints_the_mass_in_the_air_and_count_resamples_it(tmp_path, capsys):
    from taichi_snow import cli
    f = tmp_path / "s.yaml"
    f.write_text("name: s\nsnow: {count: 10}\n")
    lines = {}
    for n in (1000, 4000):
        assert cli.main(["check", str(f), "--count", str(n)]) == 0
        out = capsys.readouterr().out
        assert f"snow particles: {n}" in out
        lines[n] = next(line for line in out.splitlines() if line.startswith("snow's mass in the air"))
    # the same snow in the air, shared by 4x the flakes
    assert "0.000556 kg/m^3, a mass loading of 0.000444" in lines[1000]        # 2 cm/h of 100 kg/m^3 at 1 m/s
    ab = {n: float(lines[n].split("alpha_b ")[1].split()[0]) for n in lines}
    assert ab[1000] == pytest.approx(4 * ab[4000], rel=1e-2)
    # a bad count names the file, the line and the key, and exits 2
    assert cli.main(["check", str(f), "--count", "-3"]) == 2
    assert f"{f}:2: snow.count:" in capsys.readouterr().err
    g = tmp_path / "both.yaml"
    g.write_text("name: b\nsnow:\n  count: 10\n  reaction: 0.1\n  concentration: 0.1\n")
    assert cli.main(["check", str(g)]) == 2
    assert f"{g}:4: snow.reaction: give either 'concentration'" in capsys.readouterr().err
