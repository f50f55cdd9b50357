"""The command line as a user meets it: summaries, JSON, and one-line errors with exit code 2."""
import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT
from taichi_snow import data

KEYS = {"steps", "sim_time_s", "air_particles", "snow_particles", "snow_mean_velocity", "snow_respawned_ground",
        "snow_respawned_collision", "air_max_speed", "finite", "wall_ms_per_step"}


def cli(*args, timeout=600, cwd=ROOT, env=None):
    return subprocess.run([sys.executable, "-m", "taichi_snow", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout, env=env)


TAICHI_LOG = re.compile(r"^\[Taichi\] Starting on arch|^\[[DIWE] \d\d/\d\d/\d\d ")   # Taichi's own notices


def errors(r):
    """stderr's lines, less Taichi's own: its start notice and its logger's lines (e.g. the offline
    cache's lock warning when several processes compile at once)."""
    return [x for x in r.stderr.splitlines() if x.strip() and not TAICHI_LOG.match(x)]


@pytest.mark.parametrize("name", data.SEED_SCENES)
def test_check_every_scene(name):
    r = cli("check", f"scenes/{name}.yaml")
    assert r.returncode == 0, r.stderr
    assert "air particles:" in r.stdout and "snow particles: 1000" in r.stdout and "52 x 32 x 52 m" in r.stdout


def test_check_summary_counts_building():
    r = cli("check", "scenes/building.yaml")
    assert "building 25" in r.stdout and "buildings" in r.stdout


def test_simulate_json_is_one_object_with_the_contract_keys(tmp_path):
    out = tmp_path / "state.npz"
    r = cli("simulate", "scenes/building.yaml", "--steps", 30, "--json", "--out", out)
    assert r.returncode == 0, r.stderr
    stats = json.loads(r.stdout)          # exactly one JSON object, nothing else on stdout
    assert KEYS <= set(stats)
    assert stats["steps"] == 30 and stats["finite"] is True
    assert stats["air_particles"] == {"free": 994, "fixed": 333, "building": 25, "mover": 0}
    from taichi_snow import Simulation
    with Simulation.load(out) as sim:                 # --out writes a checkpoint
        snap = sim.snapshot()
        assert sim.steps_done == 30 and sim.scene.name == "building"
        assert snap["snow_pos"].shape == (1000, 3) and np.isfinite(snap["air_vel"]).all()
        assert sim.stats()["snow_mean_velocity"] == stats["snow_mean_velocity"]


BAD = {
    "unknown.yaml": ("name: x\nsnow:\n  fal_speed: 1\n", 3, "snow.fal_speed"),
    "notyaml.yaml": ("name: x\nsnow: {count: [1, 2\n", None, "<file>"),
    "dt.yaml": ("name: x\ntime:\n  dt: -1\n", 3, "time.dt"),
    "winds.yaml": ("name: x\nwind:\n" + "".join("  - {type: global, force: [1, 0, 0]}\n" for _ in range(33)), 2, "wind"),
}


@pytest.mark.parametrize("command", ["check", "simulate"])
@pytest.mark.parametrize("fname", sorted(BAD))
def test_bad_scene_exits_2_with_one_line(tmp_path, command, fname):
    text, line, key = BAD[fname]
    path = tmp_path / fname
    path.write_text(text)
    r = cli(command, path)
    assert r.returncode == 2
    err = r.stderr.strip()
    assert "\n" not in err and "Traceback" not in err
    assert err.startswith(f"{path}:") and f": {key}: " in err
    if line is not None:
        assert err.startswith(f"{path}:{line}: ")
    assert r.stdout == ""


def test_quality_preset_applies_the_measured_point():
    """resolve() applies a preset's knobs (pure: no Simulation) and pins its integrator, so the
    scene's own integrator does not leak into a preset."""
    from taichi_snow import Scene
    from taichi_snow.presets import BY_ID, PRESETS, resolve
    base = Scene.load(ROOT / "scenes" / "building.yaml")
    acc = resolve(base.replace(quality="accurate"))
    assert BY_ID[PRESETS["accurate"]].label == "grid, 2 m, MacCormack" and acc.quality is None
    assert acc.air.model == "grid" and acc.air.cell == 2.0 and acc.air.advection == "maccormack"
    assert acc.domain.spacing == 4.0 and acc.domain.cells == (13, 8, 13)
    assert np.allclose(acc.domain.size, [52, 32, 52]) and acc.time.integrator == "stable"
    bal = resolve(base.replace(quality="balanced"))
    assert bal.air.model == "grid" and bal.air.cell == 4.0 and bal.air.advection == "maccormack"
    for integ in ("paper", "stable"):
        fast = resolve(base.replace(quality="fast", **{"time.integrator": integ}))
        assert fast.domain.spacing == 4.0 and fast.time.integrator == "paper"
    assert resolve(base) is base


def test_every_trade_point_pins_its_integrator_and_the_table_matches_the_points():
    from taichi_snow.presets import BY_ID, POINTS, REFERENCE, load_trade
    trade = load_trade()
    assert trade["reference"] == REFERENCE.id
    assert [p["id"] for p in trade["points"]] == [p.id for p in POINTS + [REFERENCE]]
    for row in trade["points"]:
        pt = BY_ID[row["id"]]
        assert pt.knobs["integrator"] in ("paper", "stable")
        assert row["knobs"] == pt.knobs and row["name"] == pt.label
    assert BY_ID["seed"].knobs == {"integrator": "paper"}


def _particle_points(trade):
    from taichi_snow.presets import budget_candidates
    return budget_candidates(trade, "particles")


def test_pick_for_budget_is_pure_and_rescales_by_the_seed_time_here():
    """The contract, checked against the shipped table (its numbers are measurements, so the
    expected picks are derived from it): the lowest lee error that fits, rescaled by the seed's
    time here; the fastest when nothing fits; never a point of another air model."""
    from taichi_snow.presets import load_trade, pick_for_budget
    trade = load_trade()
    pts = _particle_points(trade)
    seed = next(p for p in trade["points"] if p["id"] == "seed")
    roomy = pick_for_budget(trade, 1e6, seed["ms_per_step"])
    assert roomy.fits and roomy.scale == 1.0
    assert roomy.point == min(pts, key=lambda p: p["lee_error"])
    # on a machine twice as slow, a budget of 2.5 x the seed's measured cost fits only the cheap points
    slow = pick_for_budget(trade, 2.5 * seed["ms_per_step"], 2 * seed["ms_per_step"])
    cheap = [p for p in pts if 2 * p["ms_per_step"] <= 2.5 * seed["ms_per_step"]]
    assert slow.fits and slow.scale == 2.0 and slow.ms_here <= 2.5 * seed["ms_per_step"]
    assert slow.point == min(cheap, key=lambda p: p["lee_error"])
    none = pick_for_budget(trade, 1e-6, seed["ms_per_step"])
    assert not none.fits and none.point == min(pts, key=lambda p: p["ms_per_step"])
    assert all(p["knobs"].get("air") != "grid" for p in pts)


@pytest.mark.parametrize("budget", [1e-3, 1e6])
def test_budget_picks_a_measured_configuration(budget):
    from taichi_snow.presets import load_trade
    pts = _particle_points(load_trade())
    r = cli("simulate", "calm", "--steps", 3, "--json", "--budget-ms", budget)
    assert r.returncode == 0, r.stderr[-2000:]
    assert ("nothing measured fits" if budget < 1 else "picked") in r.stderr and "picked" in r.stderr
    assert json.loads(r.stdout)["steps"] == 3
    # with all the time in the world the most accurate measured point, with none the fastest
    want = min(pts, key=lambda p: p["lee_error"]) if budget > 1 else min(pts, key=lambda p: p["ms_per_step"])
    assert f"picked '{want['name']}'" in r.stderr
    assert json.loads(r.stdout)["integrator"] == want["knobs"]["integrator"]


def test_integrator_flag_and_divergence_exit_code(tmp_path):
    """paper at dt = 2 s with alpha = 2000 blows up (the stability map's red corner): the watchdog
    stops it, simulate exits 3 with one line naming the scene; stable runs it."""
    bad = tmp_path / "stiff.yaml"
    bad.write_text("name: stiff\ntime: {dt: 2.0, integrator: paper}\nair: {repulsion: 2000}\nsnow: {count: 50}\n")
    r = cli("simulate", bad, "--steps", 5, "--json")
    assert r.returncode == 3, r.stdout + r.stderr[-2000:]
    assert errors(r) == [errors(r)[0]] and errors(r)[0].startswith(f"{bad}: ") and "diverged" in errors(r)[0]
    assert r.stdout == ""
    r = cli("simulate", bad, "--steps", 2, "--json", "--integrator", "stable")
    assert r.returncode == 0, r.stderr[-2000:]
    st = json.loads(r.stdout)
    assert st["finite"] and st["integrator"] == "stable" and st["substeps_mean"] > 10


def test_bench_speed_quick_writes_its_table_json_and_plot(tmp_path):
    """The speed bench runs end to end (small sizes) and reports finite, positive numbers; its
    timings are not asserted, since the machine is shared."""
    js, md, png = tmp_path / "s.json", tmp_path / "s.md", tmp_path / "s.png"
    r = cli("bench", "speed", "--quick", "--json", js, "--md", md, "--plot", png, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(js.read_text())
    assert [s["snow"] for s in out["sizes"]] == [1000, 100_000]
    times = [s["ms_per_step"] for s in out["sizes"]] + [s["ns_per_flake"] for s in out["scaling"]]
    times += [out["peers"]["taichi_ms"], out["peers"]["numpy_scipy_ms"]]
    times += [b[k] for b in out["brute_force"] for k in ("grid_ms", "brute_ms")]
    times += [r[k] for r in out["render"] for k in ("canvas_ms", "canvas_moving_camera_ms")]
    assert all(np.isfinite(t) and t > 0 for t in times)
    assert {"air", "binning", "snow", "reaction", "sort"} <= set(out["sizes"][0]["phases_ms"])
    assert "| paper | 1352 | 1000 |" in md.read_text()
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the roofline of each grid row, and its plot beside the scaling plot
    for row in out["grid_sizes"]:
        assert {r["phase"] for r in row["roofline"]} >= {"snow", "air", "pressure"}
        assert all(r["triad_gbs"] > 0 and r["x_floor"] > 0 and np.isfinite(r["achieved_gbs"]) for r in row["roofline"])
    assert "| phase | ms | floor MB |" in md.read_text()
    assert (tmp_path / "s_roofline.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p["sides"] for p in out["pairs"]] == [["particles", "grid"], ["walls", "periodic"], ["target", "boundary_layer"]]
    assert all(p["ratio"] > 0 for p in out["pairs"])


def test_vulkan_backend_runs_the_gpu_code_paths_and_agrees_with_the_cpu():
    """`--arch vulkan` (in CI: lavapipe, Mesa's CPU Vulkan driver) runs the code a GPU runs: the
    blocked parallel scan, the atomic scatter and atomic reaction sums, no serial loops. Its
    statistics after 8 s of the building scene agree with the CPU backend's."""
    runs = {}
    for arch in ("cpu", "vulkan"):
        r = cli("simulate", "scenes/building.yaml", "--steps", 192, "--arch", arch, "--json")
        assert r.returncode == 0, r.stderr[-3000:]
        runs[arch] = json.loads(r.stdout)
    if runs["vulkan"]["arch"] != "vulkan":
        why = "no Vulkan device here (apt-get install mesa-vulkan-drivers)"
        if os.environ.get("CI") == "true":      # CI installs lavapipe (.ci/run): missing it is a failure
            pytest.fail(why)
        pytest.skip(why)
    cpu, vk = runs["cpu"], runs["vulkan"]
    assert vk["finite"] and vk["features"] == cpu["features"] and vk["air_particles"] == cpu["air_particles"]
    for k in (0, 1):                                   # drift and fall speed of the snow
        assert vk["snow_mean_velocity"][k] == pytest.approx(cpu["snow_mean_velocity"][k], rel=0.05)
    for k in ("snow_respawned_ground", "snow_respawned_collision"):
        assert vk[k] == pytest.approx(cpu[k], rel=0.1, abs=3)
    assert vk["air_max_speed"] == pytest.approx(cpu["air_max_speed"], rel=0.1)


def test_the_shipped_trade_table_is_the_one_bench_trade_md_shows(tmp_path):
    """taichi_snow/data/trade.json (read by --budget-ms) and docs/results/trade.md are one measurement: the
    bench's own writers reproduce the committed table from the shipped JSON, and its plot draws."""
    from taichi_snow.bench import trade
    from taichi_snow.presets import load_trade
    table = load_trade()
    assert trade.markdown(table) == (ROOT / "docs" / "results" / "trade.md").read_text()
    trade.plot(table, tmp_path / "t.png")
    assert (tmp_path / "t.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
