"""`--air particles|grid|none`: the CLI's override of `air.model` on check, simulate, run and render.

The override is applied to the file's mapping before it is validated, so the grid keys the scene does
not set take their defaults and the grid's size is checked with the file's lines.
"""
import json
import re
import subprocess
import sys

import pytest

from taichi_snow import cli, limits
from taichi_snow.scene import AIR_MODELS, Scene

from conftest import ROOT
from test_cli import cli as run_cli, errors
from test_cli_commands import SEED_SCENES


def one_line(capsys):
    err = capsys.readouterr().err.strip()
    assert err and "\n" not in err and "Traceback" not in err, err
    return err


@pytest.mark.parametrize("name", SEED_SCENES)
def test_every_shipped_scene_passes_check_on_the_grid(capsys, name):
    assert cli.main(["check", name, "--air", "grid"]) == 0
    out = capsys.readouterr().out
    # the seed's domain, 52 x 32 x 52 m at 4 m: one grid cell per air particle by default
    assert "air: grid 13 x 8 x 13 = 1352 cells of 4 x 4 x 4 m (air.cell 4 m = domain.spacing)" in out
    assert "air particles:" not in out and "features: grid_air, advection_semi-lagrangian" in out
    assert "semi-lagrangian, free slip on solids" in out and "at most 200 iterations" in out
    assert "(unused on the grid: its top and bottom are always walls)" in out


def test_check_shows_the_grid_keys_of_the_file_and_a_grid_one_cell_thick(tmp_path, capsys):
    path = tmp_path / "g.yaml"
    path.write_text("name: g\nair:\n  model: grid\n  cell: 3\n  advection: maccormack\n  slip: no-slip\n"
                    "  kinematic_viscosity: 0.01\n  tolerance: 1e-4\n  max_iterations: 50\n", encoding="utf-8")
    assert cli.main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    # 52 / 3 = 17.3 -> 17 cells of 3.059 m; 32 / 3 = 10.7 -> 11 cells of 2.909 m
    assert ("air: grid 17 x 11 x 17 = 3179 cells of 3.059 x 2.909 x 3.059 m (air.cell 3 m), maccormack, no-slip "
            "slip on solids, kinematic viscosity 0.01 m^2/s, pressure to max |div u| <= 0.0001 1/s in at most 50 "
            "iterations") in out
    assert "one cell along" not in out
    path.write_text("name: g\nair: {model: grid, cell: 40}\n", encoding="utf-8")   # 1.3 x 0.8 x 1.3 -> 1 x 1 x 1
    assert cli.main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "air: grid 1 x 1 x 1 = 1 cells of 52 x 32 x 52 m" in out
    assert "one cell along x, y, z: air.cell is about as coarse as the domain there" in out


def test_the_override_replaces_the_files_model_either_way(tmp_path, capsys):
    path = tmp_path / "g.yaml"
    path.write_text("name: g\nair: {model: grid}\n", encoding="utf-8")
    for model in AIR_MODELS:
        assert cli.main(["check", str(path), "--air", model]) == 0
        out = capsys.readouterr().out
        assert ("air: grid" in out) == (model == "grid") and ("air particles: 1352" in out) == (model == "particles")
    assert "air particles: 0" in (cli.main(["check", "building", "--air", "none"]), capsys.readouterr().out)[1]


@pytest.mark.parametrize("command", ["check", "simulate", "run", "render"])
def test_a_bad_air_value_exits_2_with_one_line(capsys, command):
    with pytest.raises(SystemExit) as info:
        cli.main([command, "calm", "--air", "gird"])
    assert info.value.code == 2
    assert one_line(capsys) == (f"taichi-snow {command}: error: argument --air: invalid choice: 'gird' (choose "
                                f"from 'particles', 'grid', 'none') (see taichi-snow {command} --help)")


def test_a_bad_air_value_from_the_shell():
    r = run_cli("simulate", "calm", "--air", "fluid", "--steps", 1)
    assert r.returncode == 2 and r.stdout == ""
    assert errors(r) == ["taichi-snow simulate: error: argument --air: invalid choice: 'fluid' (choose from "
                         "'particles', 'grid', 'none') (see taichi-snow simulate --help)"]


def test_the_grid_the_flag_asks_for_is_size_checked_with_the_files_line(tmp_path, capsys):
    path = tmp_path / "fine.yaml"        # a particle scene: air.cell is unused, so it loads ...
    path.write_text("name: fine\nair:\n  reach: 2\n  cell: 0.001\n", encoding="utf-8")
    assert Scene.load(path).air.model == "particles"
    for argv in (["check", str(path)], ["simulate", str(path), "--steps", "1"], ["render", str(path)],
                 ["run", str(path), "--max-frames", "1"]):
        assert cli.main(argv + ["--air", "grid"]) == 2       # ... but not on a grid of 52000 x 32000 x 52000
        assert one_line(capsys).startswith(f"{path}:4: air.cell: the scene needs about ")
    path.write_text("name: thin\ndomain: {cells: [1000, 1, 1], fixed_layers: []}\nair: {cell: 0.5}\n",
                    encoding="utf-8")
    assert cli.main(["check", str(path), "--air", "grid"]) == 2
    assert one_line(capsys) == (f"{path}:3: air.cell: 8000 grid cells along x (4000 m / 0.5 m per cell) is more "
                                f"than the {limits.MAX_GRID_AXIS} a grid axis may have")


def test_the_flag_comes_before_the_quality_preset_and_the_grid_follows_its_spacing():
    """`--quality fast` pins the particle air; `--air grid` before it changes the model, and the grid
    follows the spacing; `accurate` (a grid point) sets its own cell."""
    args = cli.build_parser().parse_args(["simulate", "building", "--air", "grid", "--quality", "fast"])
    scene, _ = cli._prepare(args)
    assert scene.air.model == "grid" and scene.domain.spacing == 4.0 and scene.air.cell is None
    assert limits.grid_shape(scene.domain.size, scene.domain.spacing) == (13, 8, 13)
    args = cli.build_parser().parse_args(["simulate", "building", "--air", "particles", "--quality", "accurate"])
    scene, _ = cli._prepare(args)
    assert scene.air.model == "grid" and scene.air.cell == 2.0
    args = cli.build_parser().parse_args(["run", "mover", "--air", "none"])
    assert cli._prepare(args)[0].air.model == "none"
    assert cli._prepare(cli.build_parser().parse_args(["simulate", "mover"]))[0].air.model == "particles"


def test_resume_refuses_the_air_flag(tmp_path, capsys):
    state = tmp_path / "s.npz"
    state.write_bytes(b"")
    assert cli.main(["simulate", "calm", "--resume", str(state), "--air", "grid"]) == 2
    assert one_line(capsys) == "taichi-snow: --air: cannot be combined with --resume (the checkpoint fixes the scene)"


def test_showing_the_air_particles_is_now_show_air():
    p = cli.build_parser()
    for command in ("render", "run", "screenshots"):
        argv = [command] + (["calm"] if command == "render" else []) + ["--show-air"]
        assert p.parse_args(argv).show_air is True
    assert p.parse_args(["render", "calm", "--air", "grid"]).show_air is False


# ---------------------------------------------------------------- on the grid (needs the grid air)
GRID_STATS = {"air_model", "grid_cells", "divergence_max", "divergence_rms", "pressure_iterations", "air_max_speed"}


# In one child process with a time limit (so that a solver that stops converging fails instead of
# hanging): each shipped scene with --air grid, a scene without the reaction, and one run in words.
SIX = ("import contextlib, io, sys\nfrom taichi_snow import cli\n"
       "for arg in sys.argv[1:]:\n"
       "    out = io.StringIO()\n"
       "    words = arg.startswith('words:')\n"
       "    argv = ['simulate', arg.removeprefix('words:'), '--air', 'grid', '--steps', '6']\n"
       "    with contextlib.redirect_stdout(out):\n"
       "        rc = cli.main(argv + ([] if words else ['--json']))\n"
       "    print(arg, rc, out.getvalue().strip().replace('\\n', '|'), flush=True)\n")
STILL = ("name: still\nsnow: {reaction: 0}\nwind:\n  - {type: global, velocity: [-4, 0, 0]}\n"
         "buildings:\n  - box: {min: [20, 0, 24], max: [40, 20, 28]}\n")


# The six scenes' physics on the grid is tests/test_physics.py's; here the CLI path, on the two shipped
# scenes that add movers and walls, a scene with no reaction and the words output: four simulations.
ON_GRID = ["mover", "sealed"]


@pytest.mark.slow     # four simulations, each compiling its grid kernels: ~2 min
def test_shipped_scenes_simulate_on_the_grid(tmp_path):
    still = tmp_path / "still.yaml"
    still.write_text(STILL, encoding="utf-8")
    r = subprocess.run([sys.executable, "-c", SIX, *ON_GRID, str(still), "words:building"], cwd=ROOT,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = {arg: (rc, text) for arg, rc, text in (line.split(" ", 2) for line in r.stdout.splitlines())}
    assert list(rows) == ON_GRID + [str(still), "words:building"], r.stdout
    for name in ON_GRID + [str(still)]:
        rc, text = rows[name]
        assert rc == "0", (name, r.stderr[-2000:])
        st = json.loads(text)
        assert GRID_STATS <= set(st), (name, GRID_STATS - set(st))
        assert st["air_model"] == "grid" and list(st["grid_cells"]) == [13, 8, 13], name
        assert sum(st["air_particles"].values()) == 0, name                # no air particles on a grid
        assert st["finite"] and st["steps"] == 6 and st["snow_particles"] == 1000, name
        assert 0 <= st["pressure_iterations"] <= 200, name
        assert 0 <= st["divergence_rms"] <= st["divergence_max"] < 1, name
        assert st["snow_mean_velocity"][1] < 0, name                       # the snow falls
    # without the reaction (which adds the flakes' impulses to the faces after the projection), the
    # divergence the stats report is the projection's: under air.tolerance
    st = json.loads(rows[str(still)][1])
    assert st["divergence_max"] <= 1e-3 and st["pressure_iterations"] >= 0.5, st
    rc, text = rows["words:building"]
    assert rc == "0"
    line = next(x for x in text.split("|") if x.startswith("  grid "))
    assert re.fullmatch(r"  grid 13 x 8 x 13: divergence max \S+, rms \S+ 1/s after projection, "
                        r"[0-9.]+ pressure iterations per solve", line), line


def test_a_grid_run_of_the_building_renders_headless(tmp_path):
    out = tmp_path / "building_grid.png"
    r = run_cli("render", "building", "--air", "grid", "--frames", 6, "--renderer", "canvas", "--size", "160x90",
                "--out", out, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert out.stat().st_size > 0 and f"wrote {out}" in r.stdout


def test_the_wind_arrows_flags_reach_the_render_options(capsys):
    p = cli.build_parser()
    scene = Scene.load(cli.scene_file("building"))
    opts = cli._options(p.parse_args(["render", "building", "--air", "grid", "--slice-height", "6.5"]), scene)
    assert opts.show_wind is True and opts.slice_height == 6.5
    opts = cli._options(p.parse_args(["render", "building", "--no-wind"]), scene)
    assert opts.show_wind is False and opts.slice_height is None            # None: the renderer's default
    for argv in (["render", "building", "--slice-height", "40"], ["run", "building", "--slice-height", "-1"]):
        assert cli.main(argv + ["--air", "grid"]) == 2                      # the domain is 32 m high
        assert one_line(capsys) == (f"taichi-snow: --slice-height: must lie in the domain's height [0, 32] m, "
                                    f"got {argv[-1]}")



def test_no_cover_reaches_the_render_options():
    p = cli.build_parser()
    scene = Scene.load(cli.scene_file("drift"))
    assert cli._options(p.parse_args(["render", "drift"]), scene).show_cover is True
    assert cli._options(p.parse_args(["render", "drift", "--no-cover"]), scene).show_cover is False
    assert cli._options(p.parse_args(["run", "drift", "--no-cover"]), scene).show_cover is False

def _trade(with_grid=True):
    seed = {"id": "seed", "name": "seed: paper, 4 m, 1 substep", "knobs": {"integrator": "paper"},
            "ms_per_step": 1.0, "lee_error": 0.35}
    pts = [seed, {"id": "stable_2m", "name": "stable, 2 m", "knobs": {"integrator": "stable", "spacing": 2.0},
                  "ms_per_step": 6.0, "lee_error": 0.2}]
    if with_grid:
        knobs = lambda cell, adv: {"integrator": "stable", "air": "grid", "cell": cell, "advection": adv}  # noqa: E731
        pts += [{"id": "grid_4m_sl", "name": "grid, 4 m, semi-Lagrangian", "knobs": knobs(4.0, "semi-lagrangian"),
                 "ms_per_step": 0.5, "lee_error": 0.3},
                {"id": "grid_2m_mc", "name": "grid, 2 m, MacCormack", "knobs": knobs(2.0, "maccormack"),
                 "ms_per_step": 3.0, "lee_error": 0.1}]
    return {"reference": "reference", "points": pts}


def test_a_budget_on_a_grid_scene_picks_among_the_grids_points(monkeypatch, capsys):
    from taichi_snow import presets
    from taichi_snow.bench import timing
    timed = []
    monkeypatch.setattr(timing, "time_point", lambda scene, knobs, arch="cpu": timed.append(
        (scene.air.model, presets.configure(scene, knobs).air.model)) or 2.0)    # this machine: twice as slow
    monkeypatch.setattr(presets, "load_trade", _trade)
    parse = cli.build_parser().parse_args
    scene, _ = cli._prepare(parse(["simulate", "building", "--air", "grid", "--budget-ms", "7"]))
    assert (scene.air.model, scene.air.cell, scene.air.advection) == ("grid", 2.0, "maccormack")   # 6 ms here
    assert timed == [("grid", "particles")]        # the seed point timed as measured: on particles
    assert "picked 'grid, 2 m, MacCormack'" in capsys.readouterr().err
    scene, _ = cli._prepare(parse(["simulate", "building", "--air", "grid", "--budget-ms", "2"]))
    assert (scene.air.model, scene.air.cell) == ("grid", 4.0)                    # 1 ms here; 2 m needs 6
    scene, _ = cli._prepare(parse(["simulate", "building", "--budget-ms", "100"]))
    assert scene.air.model == "particles" and scene.domain.spacing == 2.0        # particles stay particles
    monkeypatch.setattr(presets, "load_trade", lambda: _trade(with_grid=False))
    capsys.readouterr()
    assert cli.main(["simulate", "building", "--air", "grid", "--budget-ms", "7"]) == 2
    assert one_line(capsys).startswith("taichi-snow: --budget-ms: the shipped trade table has no measured grid-air")
