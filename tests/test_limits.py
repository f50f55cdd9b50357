"""Sizes checked before anything is allocated: the estimate, its bounds, and the one-line errors."""
import subprocess
import sys
import time
import tracemalloc

import pytest

from taichi_snow import limits
from taichi_snow.scene import Scene, SceneError


def load(tmp_path, text):
    path = tmp_path / "big.yaml"
    path.write_text("name: big\n" + text, encoding="utf-8")
    return path, Scene.load(path)


def refused(tmp_path, text):
    path = tmp_path / "big.yaml"
    path.write_text("name: big\n" + text, encoding="utf-8")
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(SceneError) as info:
            Scene.load(path)
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert time.perf_counter() - t0 < 1.0 and peak < 5 * 2**20   # refused before allocating anything
    return path, info.value


@pytest.mark.parametrize("text, line, key", [
    ("snow:\n  count: 100000000000000\n", 3, "snow.count"),
    ("domain: {cells: [100000, 100000, 100000]}\n", 2, "domain.cells"),
    ("domain:\n  spacing: 4\n  cells: [4000, 400, 4000]\n", 4, "domain.cells"),
    ("snow: {reach: 0.00001, collision_distance: 0}\n", 2, "snow.reach"),
    ("air:\n  reach: 0.00001\n", 3, "air.reach"),
])
def test_a_scene_too_big_for_the_machine_is_a_scene_error(tmp_path, text, line, key):
    path, err = refused(tmp_path, text)
    assert (err.line, err.key) == (line, key), str(err)
    assert str(err).startswith(f"{path}:{line}: {key}: the scene needs about ")
    assert f"more than the {limits.show_bytes(limits.available_bytes())} this machine has" in str(err)
    assert "\n" not in str(err)


def test_stated_bounds_apply_even_with_the_memory_to_spare():
    parts = limits.estimate((13, 8, 13), 4.0, snow_count=2**31)
    assert limits.check(parts, {"snow.count": (2**31, limits.MAX_PARTICLES, "flakes")}, memory=2**80) == (
        "snow.count", f"{2**31} flakes is more than the {2**31 - 1} the kernels can index (32-bit)")
    assert limits.check(parts, {"snow.count": (2**31 - 1, limits.MAX_PARTICLES, "flakes")}, memory=2**80) is None
    assert limits.check(parts, {}, memory=0) is None           # memory unknown: only the stated bounds


def test_substeps_bounded(tmp_path):
    assert load(tmp_path, f"time: {{substeps: {limits.MAX_SUBSTEPS}}}\n")[1].time.substeps == limits.MAX_SUBSTEPS
    path, err = refused(tmp_path, f"time:\n  substeps: {limits.MAX_SUBSTEPS + 1}\n")
    assert (err.line, err.key) == (3, "time.substeps")
    assert err.reason == f"must be <= {limits.MAX_SUBSTEPS}, got {limits.MAX_SUBSTEPS + 1}"


def test_the_bounds_agree_with_the_engine():
    from taichi_snow import config, simulation
    assert limits.MAX_SUBSTEPS == simulation.MAX_SUBSTEPS
    assert limits.MAX_CHUNKS >= config.CHUNKS     # the per-chunk sums' rows are counted for every chunk


def test_the_estimate_is_on_the_high_side_of_what_was_measured():
    # README "Speed": 52 bytes per extra flake (peak RSS growth, f32); the estimate counts f64 and NumPy
    assert limits.SNOW_BYTES >= 52
    seed = limits.scene_estimate(Scene.from_dict({"name": "seed"}))
    flakes = limits.scene_estimate(Scene.from_dict({"name": "seed", "snow": {"count": 1_000_000}}))
    assert flakes["snow.count"] - seed["snow.count"] == 999_000 * limits.SNOW_BYTES
    assert flakes["domain.cells"] == seed["domain.cells"] == 13 * 8 * 13 * (
        limits.AIR_BYTES + limits.MAX_CHUNKS * limits.FREE_CHUNK_BYTES)
    # (64, 32, 64) air + 1M flakes peaked at 417 MB RSS, Taichi's runtime included (README, "Speed")
    big = limits.scene_estimate(Scene.from_dict({"name": "big", "domain": {"cells": [64, 32, 64]},
                                                 "snow": {"count": 1_000_000}}))
    assert 150e6 < sum(big.values()) < 1e9
    assert limits.scene_estimate(Scene.from_dict({"name": "foil", "air": {"model": "none"}}))["domain.cells"] == 0


def test_buildings_and_movers_count_as_air():
    base = limits.scene_estimate(Scene.from_dict({"name": "b"}))
    more = limits.scene_estimate(Scene.from_dict({
        "name": "b", "buildings": [{"box": {"min": [24, 0, 16], "max": [28, 20, 36]}}],
        "movers": [{"path": [[0, 12, 26], [52, 12, 26]], "speed": 8, "radius": 4}]}))
    per_air = limits.AIR_BYTES + limits.MAX_CHUNKS * limits.FREE_CHUNK_BYTES
    assert more["domain.cells"] - base["domain.cells"] == (1 * 5 * 5 + 3 ** 3) * per_air
    assert limits.box_particles([24, 0, 16], [28, 20, 36], 4.0) == 25
    assert limits.grid_cells((52, 32, 52), 8.0, (True, False, True)) == 6 * 4 * 6
    assert limits.grid_cells((8, 32, 8), 4.0, (True, False, True)) == 1 * 8 * 1   # 2 periodic cells: one


def test_large_but_reasonable_scenes_still_load(tmp_path):
    s = load(tmp_path, "domain: {cells: [64, 32, 64]}\nsnow: {count: 1000000}\n")[1]
    assert s.snow.count == 1_000_000
    load(tmp_path, "snow: {count: 0}\nair: {model: none}\n")


def test_show_bytes():
    assert [limits.show_bytes(n) for n in (512, 1536, 3 * 2**30, 2.13 * 2**50)] == [
        "512 B", "1.5 KiB", "3 GiB", "2.13 PiB"]


def test_check_exits_2_with_one_line(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_text("name: big\nsnow: {count: 100000000000000}\n", encoding="utf-8")
    r = subprocess.run([sys.executable, "-m", "taichi_snow", "check", str(path)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{path}:2: snow.count: the scene needs about ")
    assert "Traceback" not in r.stderr


def test_check_scene_for_a_scene_changed_after_loading():
    s = Scene.from_dict({"name": "s"})
    assert limits.check_scene(s) is None
    key, reason = limits.check_scene(s.replace(**{"snow.count": 10**14}))
    assert key == "snow.count" and "this machine has" in reason
    key, _ = limits.check_scene(s.replace(**{"domain.cells": (10000, 1000, 10000)}))   # e.g. a finer preset
    assert key == "domain.cells"


@pytest.mark.parametrize("data, key", [
    ({"snow": {"count": 2**31}}, "snow.count"),
    ({"domain": {"cells": [2**11, 2**10, 2**10]}}, "domain.cells"),
    ({"air": {"reach": 1e-4}}, "air.reach"),
    ({"snow": {"reach": 1e-4, "collision_distance": 0}}, "snow.reach"),
])
def test_32_bit_bounds_on_a_machine_with_memory_to_spare(monkeypatch, data, key):
    monkeypatch.setattr(limits, "available_bytes", lambda: 2**80)
    with pytest.raises(SceneError) as info:
        Scene.from_dict({"name": "huge", **data})
    assert info.value.key == key and "the kernels can index (32-bit)" in info.value.reason
