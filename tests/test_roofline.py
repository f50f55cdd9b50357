"""bench/roofline.py: each phase's floor bytes, counted by hand, and the arithmetic of its row."""
import pytest

from taichi_snow.bench import roofline


def test_floor_bytes_of_a_small_grid_by_hand():
    # 4 x 2 x 3 cells: faces 5*2*3 + 4*3*3 + 4*2*4 = 30 + 36 + 32 = 98; 10 flakes; 2 iterations; f32
    b = roofline.floor_bytes((4, 2, 3), 10, 2)
    assert b["snow"] == 10 * (12 * 4 + 4) + 98 * 4
    assert b["reaction"] == b["air"] == 2 * 98 * 4
    assert b["pressure"] == (3 * 98 + 24 * (1 + 4 * 2)) * 4
    assert b["watchdog"] == 98 * 4
    assert roofline.floor_bytes((4, 2, 3), 10, 2, word=8)["air"] == 2 * b["air"]


def test_a_row_sets_the_phase_against_the_triad():
    triad = lambda nbytes: 10.0                       # GB/s at any size
    rows = roofline.rows({"snow": 2.0, "air": 0.5, "sort": 9.0}, (4, 2, 3), 10, 2, substeps=2.0, triad=triad)
    snow = next(r for r in rows if r["phase"] == "snow")
    assert [r["phase"] for r in rows] == ["snow", "air"]            # sort has no floor; absent phases skipped
    nbytes = 2 * (10 * 52 + 98 * 4)                                  # two substeps
    assert snow["floor_bytes"] == nbytes
    assert snow["floor_ms"] == pytest.approx(nbytes / 10e9 * 1e3)
    assert snow["x_floor"] == pytest.approx(2.0 / snow["floor_ms"])
    assert snow["achieved_gbs"] == pytest.approx(nbytes / 2e6)
    assert snow["ns_per_flake"] == pytest.approx(2e5) and snow["ns_per_cell"] == pytest.approx(2e6 / 24)


def test_the_triad_measures_a_bandwidth():
    from taichi_snow import runtime
    runtime.ensure("cpu")
    gbs = roofline.triad_gbs(3 << 20, repeats=3)
    assert 0.1 < gbs < 10_000
