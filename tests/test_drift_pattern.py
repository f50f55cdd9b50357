"""The drift pattern's zones round a box (bench/drift_pattern.py): where each lies, that they do not
overlap, and that a map with a known depth in each zone reads back those depths over the open ground's."""
import numpy as np
import pytest

from taichi_snow.bench.drift_pattern import pattern, zones
from taichi_snow.scene import Scene

BOX = ((24.0, 0.0, 24.0), (32.0, 8.0, 32.0))


def scene():
    return Scene.from_dict({"name": "cube", "domain": {"cells": [20, 8, 14], "spacing": 4.0},
                            "buildings": [{"box": {"min": list(BOX[0]), "max": list(BOX[1])}}],
                            "cover": {"cell": 1.0}})


def test_the_zones_lie_round_the_box_and_do_not_overlap():
    z = zones(BOX, (80, 56), (1.0, 1.0))
    names = ["windward", "corners", "sides", "beyond the sides", "lee", "open ground"]
    assert list(z) == names
    stack = np.stack([z[n] for n in names])
    assert stack.sum(0).max() == 1                                   # disjoint
    # column i holds x in [i, i + 1): the windward strip is x 22-24 over z 24-32, the lee x 26-36 m behind
    assert np.argwhere(z["windward"])[:, 0].tolist() == sorted([22, 23] * 8)
    assert set(np.argwhere(z["lee"])[:, 0]) == set(range(34, 44))
    assert z["corners"].sum() == 2 * 4 * 4 and z["sides"].sum() == 2 * 8 * 4
    assert set(np.argwhere(z["beyond the sides"])[:, 1]) == set(range(12, 20)) | set(range(36, 44))
    op = np.argwhere(z["open ground"])
    assert not np.any((op[:, 0] >= 8) & (op[:, 0] < 48) & (op[:, 1] >= 8) & (op[:, 1] < 48))   # 2H clear


def test_a_map_reads_back_its_zones_over_the_open_ground():
    sc = scene()
    depth = np.full((80, 56), 0.1)
    z = zones(BOX, (80, 56), (1.0, 1.0))
    for name, d in (("windward", 0.25), ("corners", 0.02), ("lee", 0.18)):
        depth[z[name]] = d
    depth[24:32, 24:32] = 0.05                                       # the roof: not open ground
    p = pattern(sc, depth)
    open_cols = np.ones((80, 56), bool)
    open_cols[24:32, 24:32] = False
    h0 = depth[open_cols].mean()
    assert p["h0_m"] == pytest.approx(h0)
    assert p["zones"]["windward"]["mean"] == pytest.approx(0.25 / h0)
    assert p["zones"]["corners"]["max"] == pytest.approx(0.02 / h0)
    assert p["zones"]["lee"]["min"] == pytest.approx(0.18 / h0)
    assert p["open_scatter"] == pytest.approx(0.0, abs=1e-12)


def test_a_triangular_drift_against_a_step_reads_back_its_height_and_length():
    """A low roof (x 16-40 m, 4 m up) against a 12 m building: 5 cm balanced snow, and a triangle
    rising 1.2 m over the last 6 m to the step; the high roof bare at its windward 2 m."""
    from taichi_snow.bench.drift_pattern import step_drift
    sc = Scene.from_dict({"name": "step", "domain": {"cells": [24, 8, 14], "spacing": 4.0},
                          "buildings": [{"box": {"min": [16, 0, 18], "max": [40, 4, 38]}},
                                        {"box": {"min": [40, 0, 18], "max": [52, 12, 38]}}],
                          "cover": {"cell": 1.0}})
    depth = np.full((96, 56), 0.05)
    x = np.arange(96) + 0.5
    tri = np.clip(1.2 * (x - 34.0) / 6.0, 0.0, None) * (x < 40)
    depth += tri[:, None]
    depth[40:42, :] = 0.0
    s = step_drift(sc, depth)
    assert s["step_m"] == 8.0 and s["en_length_m"] == 15.0             # 2 h = 16, capped at 15 m
    assert s["balanced_m"] == pytest.approx(0.05)
    assert s["drift_height_m"] == pytest.approx(1.2 * 5.5 / 6.0)        # the last column's centre, 39.5 m
    assert s["drift_length_m"] == pytest.approx(40.0 - 35.5 + 0.5)      # the toe: 35.5 m, the first column >= h_d / 10
    assert s["asce_width_m"] == pytest.approx(4 * s["drift_height_m"])
    assert s["high_edge_over_mean"] == 0.0


def test_the_flakes_are_drawn_larger_when_sparse_and_smaller_when_dense():
    """render/drawables.flake_scale: 1 from FLAKE_DENSE to FLAKE_SPACING apart, growing linearly to
    FLAKE_GROW when sparser, and under FLAKE_DENSE shrinking as s^1.5, so n r^2 stays that of flakes
    FLAKE_DENSE apart: the drift scene's 400k flakes do not hide its cube."""
    from types import SimpleNamespace

    from taichi_snow.render.drawables import FLAKE_DENSE, FLAKE_GROW, FLAKE_SPACING, flake_scale

    def scale(spacing, n=1000):
        side = spacing * n ** (1 / 3)
        return flake_scale(SimpleNamespace(snow=SimpleNamespace(count=n), scene=SimpleNamespace(
            domain=SimpleNamespace(size=[side, side, side]))))
    assert scale(1.15) == pytest.approx(1.0) and scale(2.6) == pytest.approx(2.6 / FLAKE_SPACING)
    assert scale(100.0) == FLAKE_GROW
    assert scale(0.5) == pytest.approx((0.5 / FLAKE_DENSE) ** 1.5)
    for s in (0.3, 0.6, 0.9):                            # the same cover of the screen as at FLAKE_DENSE
        assert scale(s) ** 2 / s ** 3 == pytest.approx(1.0 / FLAKE_DENSE ** 3)


def test_the_cover_trade_error_is_the_rms_of_tiled_h_over_h0_against_brute_force():
    from taichi_snow.bench.cover_trade import map_error, near, tiles
    sc = scene()
    rng = np.random.default_rng(3)
    ref = rng.uniform(0.05, 0.15, (80, 56))
    # h/h0 does not see a uniform scale: twice the snow everywhere is no error
    assert map_error(sc, 2.0 * ref, ref) == {"footprint": 0.0, "near": 0.0}
    run = ref + rng.normal(0.0, 0.02, ref.shape)
    t, cx, cz = tiles(run, (1.0, 1.0))
    assert t.shape == (26, 18) and np.isclose(t[3, 5], run[9:12, 15:18].mean())   # 3 x 3 m, whole tiles
    off = np.ones((80, 56), bool)
    off[24:32, 24:32] = False                       # the columns whose centre is over the box
    want = {}
    a, b = run / run[off].mean(), ref / ref[off].mean()
    d = np.array([[a[3 * i:3 * i + 3, 3 * k:3 * k + 3].mean() - b[3 * i:3 * i + 3, 3 * k:3 * k + 3].mean()
                   for k in range(18)] for i in range(26)])
    want["footprint"] = np.sqrt((d ** 2).mean())
    m = near(sc, cx, cz)
    # within H = 8 m of the 24-32 m box: tile centres 16.5 ... 37.5 on both axes
    assert set(np.flatnonzero(m.any(axis=1))) == {i for i in range(26) if 16 <= 3 * i + 1.5 <= 40}
    want["near"] = np.sqrt((d[m] ** 2).mean())
    got = map_error(sc, run, ref)
    assert got == pytest.approx(want, rel=1e-12)
