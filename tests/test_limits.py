"""Sizes checked before anything is allocated: the estimate, its bounds, and the one-line errors."""
import math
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


def test_the_estimate_is_on_the_high_side_of_what_was_measured():
    # README "Speed": 52 bytes per extra flake (peak RSS growth, f32); the estimate counts f64 and NumPy
    assert limits.SNOW_BYTES >= 52
    seed = limits.scene_estimate(Scene.from_dict({"name": "seed"}))
    flakes = limits.scene_estimate(Scene.from_dict({"name": "seed", "snow": {"count": 1_000_000}}))
    assert flakes["snow.count"] - seed["snow.count"] == 999_000 * limits.SNOW_BYTES
    assert flakes["domain.cells"] == seed["domain.cells"] == 13 * 8 * 13 * (
        limits.AIR_BYTES + limits.CHUNKS * limits.FREE_CHUNK_BYTES)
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
    per_air = limits.AIR_BYTES + limits.CHUNKS * limits.FREE_CHUNK_BYTES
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


# ---------------------------------------------------------------- the grid air (air.model: grid)
GRID = "air:\n  model: grid\n"


def test_the_grid_is_counted_per_cell_instead_of_the_air_particles():
    seed = limits.scene_estimate(Scene.from_dict({"name": "g", "air": {"model": "grid"}}))
    assert seed["domain.cells"] == seed["air.reach"] == seed["snow.reach"] == 0      # no air particles
    # cell = spacing by default: 13 x 8 x 13 cells; faces: x and z periodic (13 x 8 x 13 each), y walls (13 x 9 x 13)
    cells, faces = 13 * 8 * 13, 2 * 13 * 8 * 13 + 13 * 9 * 13
    assert limits.grid_faces((13, 8, 13), (True, False, True)) == faces
    assert limits.grid_faces((13, 8, 13), (False, False, False)) == 3 * 14 * 8 * 13 - 14 * 8 * 13 + 13 * 9 * 13
    fluid, sums, sort = cells * limits.GRID_CELL_BYTES, faces * limits.GRID_REACTION_FACE_BYTES, cells * limits.CELL_BYTES
    sums += limits.outlier_bytes(1000, limits.CHUNKS)          # the reaction's outlier lists, for the seed's 1000 flakes
    assert limits.outlier_bytes(1000, limits.CHUNKS) == 16 * 24 * 64 * 12 and limits.outlier_bytes(10 ** 6, 16) == 16 * 24 * (62500 // 16) * 12
    assert seed["air.cell"] == fluid + sums + sort      # the fluid, the reaction's sums, the flakes' sort
    calm = limits.scene_estimate(Scene.from_dict({"name": "g", "air": {"model": "grid"}, "snow": {"reaction": 0}}))
    assert calm["air.cell"] == fluid + sort             # no reaction: no sums
    air_only = limits.scene_estimate(Scene.from_dict({"name": "g", "air": {"model": "grid"}, "snow": {"count": 0}}))
    assert air_only["air.cell"] == fluid
    fine = limits.scene_estimate(Scene.from_dict({"name": "g", "air": {"model": "grid", "cell": 1.0},
                                                  "snow": {"count": 0}}))
    assert fine["air.cell"] == 52 * 32 * 52 * limits.GRID_CELL_BYTES
    # the particle model does not count a grid, whatever air.cell says (the key is only the grid's)
    assert limits.scene_estimate(Scene.from_dict({"name": "p", "air": {"cell": 1.0}}))["air.cell"] == 0
    # 3 faces x 3 copies + pressure, divergence, r, z, d, q + multigrid + solid + solid velocity = 20 floats
    assert limits.GRID_FLOATS_PER_CELL >= 3 * 3 + 2 + 4 + 1 + 1 + 3
    assert limits.GRID_CELL_BYTES == limits.GRID_FLOATS_PER_CELL * limits.FLOAT


@pytest.mark.parametrize("size, cell, shape", [
    ((52, 32, 52), 4.0, (13, 8, 13)),
    ((52, 32, 52), 3.0, (17, 11, 17)),       # 17.33, 10.67: the nearest whole number of cells
    ((52, 32, 52), 100.0, (1, 1, 1)),        # coarser than the domain: one cell along each axis
    ((52, 32, 52), 40.0, (1, 1, 1)),         # 1.3, 0.8 -> 1, and never 0
    ((8, 4, 8), 0.5, (16, 8, 16)),
])
def test_grid_shape_rounds_to_whole_cells_and_never_below_one(size, cell, shape):
    assert limits.grid_shape(size, cell) == shape


def test_grid_shape_is_the_solvers():
    from taichi_snow.grid import fluid
    for data in ({}, {"cell": 3.0}, {"cell": 100.0}, {"cell": 0.7}):
        s = Scene.from_dict({"name": "g", "air": {"model": "grid", **data}})
        assert tuple(fluid.grid_shape(s)) == limits.grid_shape(s.domain.size, s.air.cell or s.domain.spacing)


@pytest.mark.parametrize("text, line, reason", [
    (GRID + "  cell: 0\n", 4, "must be > 0, got 0"),
    (GRID + "  cell: -2\n", 4, "must be > 0, got -2"),
    (GRID + "  cell: fine\n", 4, "expected a number, got 'fine'"),
    (GRID + "  max_iterations: 0\n", 4, "must be >= 1, got 0"),
])
def test_bad_grid_keys_are_one_line_errors(tmp_path, text, line, reason):
    path = tmp_path / "big.yaml"
    path.write_text("name: big\n" + text, encoding="utf-8")
    with pytest.raises(SceneError) as info:
        Scene.load(path)
    key = "air.max_iterations" if "max_iterations" in text else "air.cell"
    assert str(info.value) == f"{path}:{line}: {key}: {reason}"


def test_a_grid_too_fine_for_the_machine_names_air_cell(tmp_path):
    path, err = refused(tmp_path, GRID + "  cell: 0.001\n")      # 52000 x 32000 x 52000 cells
    assert (err.line, err.key) == (4, "air.cell")
    assert str(err).startswith(f"{path}:4: air.cell: the scene needs about ")
    assert "this machine has" in str(err) and "\n" not in str(err)


def test_a_grid_axis_longer_than_the_bound_is_refused_even_with_memory_to_spare(tmp_path):
    # 4000 m x 4 m x 4 m at 0.5 m: 8000 x 8 x 8 cells = 512k cells, 123 MB: only the axis is too long
    text = "domain: {cells: [1000, 1, 1], fixed_layers: []}\n" + GRID + "  cell: 0.5\n"
    path, err = refused(tmp_path, text)
    assert str(err) == (f"{path}:5: air.cell: 8000 grid cells along x (4000 m / 0.5 m per cell) is more than "
                        f"the {limits.MAX_GRID_AXIS} a grid axis may have")
    edge = limits.MAX_GRID_AXIS * 0.5   # exactly MAX_GRID_AXIS cells loads
    ok = load(tmp_path, f"domain: {{cells: [{int(edge)}, 1, 1], spacing: 1}}\n" + GRID + "  cell: 0.5\n")[1]
    assert limits.grid_shape(ok.domain.size, ok.air.cell)[0] == limits.MAX_GRID_AXIS


def test_the_grid_faces_stay_within_32_bit_indices(monkeypatch):
    monkeypatch.setattr(limits, "available_bytes", lambda: 2**80)
    faces = 2 * 1733 * 1067 * 1733 + 1733 * 1068 * 1733      # x, z periodic; y walls
    with pytest.raises(SceneError) as info:      # 1733 x 1067 x 1733 cells, every axis under the bound
        Scene.from_dict({"name": "huge", "air": {"model": "grid", "cell": 0.03}, "snow": {"reaction": 0}})
    assert info.value.key == "air.cell"
    assert info.value.reason == (f"{faces} grid faces (1733 x 1067 x 1733 cells) is more than the "
                                 f"{limits.MAX_CELLS} the kernels can index (32-bit)")
    with pytest.raises(SceneError) as info:      # the reaction's sums: a row of faces per chunk
        Scene.from_dict({"name": "big", "air": {"model": "grid", "cell": 0.1}})
    rows = limits.CHUNKS * limits.grid_faces((520, 320, 520), (True, False, True))
    assert info.value.reason == (f"{rows} grid face sums (520 x 320 x 520 cells, 16 rows) is more than the "
                                 f"{limits.MAX_CELLS} the kernels can index (32-bit)")
    assert Scene.from_dict({"name": "big", "air": {"model": "grid", "cell": 0.1}, "snow": {"reaction": 0}})


def test_a_grid_coarser_than_the_domain_and_grid_keys_on_other_models_load(tmp_path):
    coarse = load(tmp_path, GRID + "  cell: 100\n")[1]
    assert limits.grid_shape(coarse.domain.size, coarse.air.cell) == (1, 1, 1)
    for model in ("particles", "none"):          # the grid's keys are accepted, unused, and never size-checked
        s = load(tmp_path, f"air:\n  model: {model}\n  cell: 0.001\n  advection: maccormack\n  slip: no-slip\n"
                           "  kinematic_viscosity: 0.1\n  tolerance: 1e-6\n  max_iterations: 10000\n")[1]
        assert (s.air.cell, s.air.advection, s.air.max_iterations) == (0.001, "maccormack", 10000)
        key, _ = limits.check_scene(s.replace(**{"air.model": "grid"}))   # but a switch to the grid is checked
        assert key == "air.cell"


def test_check_of_a_bad_grid_exits_2_with_one_line(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_text("name: big\n" + GRID + "  cell: 0\n", encoding="utf-8")
    r = subprocess.run([sys.executable, "-m", "taichi_snow", "check", str(path)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and r.stderr == f"{path}:4: air.cell: must be > 0, got 0\n", r.stderr


def test_the_grid_estimate_is_on_the_high_side_of_the_fields_a_grid_simulation_makes(monkeypatch):
    """Every Taichi field a grid Simulation makes goes through runtime.field / runtime.vector: count
    them (floats at 8 bytes, as the estimate does) with every grid option on."""
    import taichi as ti
    from taichi_snow import runtime
    from taichi_snow.simulation import Simulation
    made = []

    def recording(name):
        make = getattr(runtime, name)

        def record(*args):
            n, dtype, shape = (args[0] if name == "vector" else 1), args[-2], args[-1]
            shape = (shape,) if isinstance(shape, int) else tuple(shape)
            made.append((n * (8 if dtype in (float, ti.f32, ti.f64) else 4) * math.prod(shape), shape))
            return make(*args)
        return record

    for name in ("field", "vector"):
        monkeypatch.setattr(runtime, name, recording(name))
    scene = Scene.from_dict({
        "name": "all", "domain": {"cells": [8, 4, 8]}, "snow": {"count": 1000},
        "air": {"model": "grid", "cell": 1.0, "advection": "maccormack", "slip": "no-slip",
                "kinematic_viscosity": 0.01},
        "wind": [{"type": "global", "velocity": [2, 0, 0]},
                 {"type": "local", "force": [0, 1, 0], "box": {"min": [0, 0, 0], "max": [8, 8, 8]}}],
        "buildings": [{"box": {"min": [12, 0, 12], "max": [16, 8, 16]}}],
        "movers": [{"path": [[0, 8, 16], [32, 8, 16]], "speed": 4, "radius": 2}]})
    Simulation(scene).close()
    cells = 32 * 16 * 32
    grid = sum(b for b, shape in made if len(shape) == 3)     # faces, cells and the multigrid levels
    assert 20 * 8 * cells < grid <= cells * limits.GRID_CELL_BYTES, grid / cells / 8
    faces = limits.grid_faces((32, 16, 32), (True, False, True))
    sums = [shape for _, shape in made if len(shape) == 2 and shape[1] == faces]      # the reaction's sums
    assert len(sums) == 1 and 1 <= sums[0][0] <= limits.CHUNKS
    assert sum(b for b, _ in made) <= sum(limits.scene_estimate(scene).values())
