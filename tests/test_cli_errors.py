"""Every command answers bad input and failures with one line and a stated exit code, never a
traceback: flags out of bounds (2, before anything is allocated), scenes by an unknown name (2),
unexpected errors (1, --debug shows the traceback), divergence (3, also from a bench) and Ctrl-C (130)."""
import pytest

from taichi_snow import cli
from taichi_snow.render import MAX_PIXELS, MAX_SIDE

from test_cli import cli as run_cli, errors


def one_line(capsys):
    err = capsys.readouterr().err.strip()
    assert err and "\n" not in err and "Traceback" not in err, err
    return err


FLAGS = [
    (["simulate", "calm", "--steps", "-3"], "--steps", "must be >= 0, got -3"),
    (["simulate", "calm", "--steps", str(cli.MAX_STEPS + 1)], "--steps", f"must be <= {cli.MAX_STEPS:,}"),
    (["simulate", "calm", "--every", "0"], "--every", "must be >= 1, got 0"),
    (["simulate", "calm", "--threads", "0"], "--threads", "must be >= 1, got 0"),
    (["simulate", "calm", "--threads", str(cli.MAX_THREADS + 1)], "--threads", "must be <= "),
    (["render", "calm", "--frames", "-3"], "--frames", "must be >= 1, got -3"),
    (["render", "calm", "--frames", "0"], "--frames", "must be >= 1, got 0"),
    (["render", "calm", "--size", "100000x100000"], "--size", f"each side must be 16 to {MAX_SIDE} pixels"),
    (["render", "calm", "--size", "8x600"], "--size", f"each side must be 16 to {MAX_SIDE} pixels, got 8x600"),
    (["run", "--size", f"{MAX_SIDE}x{MAX_SIDE}"], "--size", f"at most {MAX_PIXELS:,} pixels"),
    (["render", "calm", "--every", "-1"], "--every", "must be >= 1"),
    (["run", "--max-frames", "0"], "--max-frames", "must be >= 1"),
    (["run", "--speed", "0"], "--speed", "must be a number > 0"),
    (["run", "--speed", "nan"], "--speed", "must be a number > 0"),
    (["run", "--speed", "1e9"], "--speed", f"<= {cli.MAX_SPEED:g}"),
    (["screenshots", "--frames", "-1"], "--frames", "must be >= 1"),
    (["simulate", "calm", "--budget-ms", "-1"], "--budget-ms", "must be a number > 0"),
    (["bench", "trade", "--seconds", "0"], "--seconds", "must be a number > 0"),
]


@pytest.mark.parametrize("argv,flag,reason", FLAGS, ids=[" ".join(a) for a, _, _ in FLAGS])
def test_a_flag_out_of_bounds_is_one_line_and_exit_2(capsys, argv, flag, reason):
    assert cli.main(argv) == 2
    err = one_line(capsys)
    assert err.startswith(f"taichi-snow: {flag}: ") and reason in err


def test_the_size_is_checked_against_this_machines_memory(capsys, monkeypatch):
    from taichi_snow import limits
    monkeypatch.setattr(limits, "available_bytes", lambda: 2**30)       # a 1 GiB machine
    per_pixel = cli.CANVAS_BYTES_PER_PIXEL + cli.OUTPUT_BYTES_PER_PIXEL
    assert per_pixel == 43
    assert cli.main(["render", "calm", "--size", "8000x4000"]) == 2     # 1.3 GB of buffers
    err = one_line(capsys)
    assert err.startswith("taichi-snow: --size: 8000x4000 needs about 1.3 GiB") and "has 1.0 GiB" in err


def test_huge_render_size_exits_2_before_taichi_starts():
    r = run_cli("render", "calm", "--size", "100000x100000")
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip() == f"taichi-snow: --size: each side must be 16 to {MAX_SIDE} pixels, got 100000x100000"


def test_a_malformed_flag_value_is_one_line_naming_the_flag():
    r = run_cli("simulate", "calm", "--steps", "many")
    assert r.returncode == 2
    err = r.stderr.strip()
    assert "\n" not in err and "argument --steps: invalid int value: 'many'" in err


def test_an_unknown_scene_name_lists_the_shipped_ones(capsys):
    assert cli.main(["check", "no_such_scene"]) == 2
    err = one_line(capsys)
    assert err.startswith("taichi-snow: SCENE: 'no_such_scene' is neither a file here nor a shipped scene")
    assert "(shipped: building, calm, drift, global_wind, local_wind, mover, roof_step, sealed, storm, village)" in err


def test_an_unexpected_error_is_one_line_exit_1_and_debug_shows_the_traceback(capsys, monkeypatch):
    def boom(args):
        raise RuntimeError("the disk\nis full")
    monkeypatch.setattr(cli, "cmd_check", boom)
    assert cli.main(["check", "calm"]) == 1
    assert one_line(capsys) == ("taichi-snow: error: RuntimeError: the disk is full "
                                "(rerun with --debug for the traceback)")
    for argv in (["--debug", "check", "calm"], ["check", "calm", "--debug"]):
        assert cli.main(argv) == 1
        err = capsys.readouterr().err
        assert "Traceback (most recent call last)" in err and 'raise RuntimeError("the disk' in err
        assert err.strip().splitlines()[-1].startswith("taichi-snow: error: RuntimeError: the disk")


def test_ctrl_c_is_one_line_exit_130(capsys, monkeypatch):
    def interrupted(args):
        raise KeyboardInterrupt
    monkeypatch.setattr(cli, "cmd_simulate", interrupted)
    assert cli.main(["simulate", "calm"]) == 130
    assert one_line(capsys) == "taichi-snow: interrupted"


def test_a_diverging_bench_exits_3_with_one_line(capsys, monkeypatch):
    """bench subcommands have no scene: the divergence handler names the bench instead of raising
    AttributeError on args.scene."""
    from taichi_snow.bench import stability
    from taichi_snow.watchdog import SimulationDiverged

    def diverge(**kw):
        raise SimulationDiverged(12, "snow", 7, "velocity")
    monkeypatch.setattr(stability, "run", diverge)
    assert cli.main(["bench", "stability"]) == 3
    err = one_line(capsys)
    assert err.startswith("bench stability: ") and "12" in err


def test_a_real_io_failure_is_one_line_exit_1(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    r = run_cli("simulate", "calm", "--steps", 1, "--export", blocker / "frames")
    assert r.returncode == 1, r.stderr
    assert len(errors(r)) == 1 and errors(r)[0].startswith("taichi-snow: error: ")
    assert errors(r)[0].endswith("(rerun with --debug for the traceback)") and "Traceback" not in r.stderr


def test_video_with_an_unknown_extension_fails_before_the_simulation_is_built():
    r = run_cli("render", "calm", "--video", "x.avi")
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip() == "taichi-snow: --video: x.avi: must end in .gif or .mp4"   # no Taichi start line


def test_help_lists_every_command_and_bench_describes_its_choices():
    top = run_cli("--help")
    assert top.returncode == 0
    for name in ("check", "simulate", "run", "render", "screenshots", "scenes", "schema", "bench"):
        assert f"    {name}" in top.stdout and name in top.stdout.split("\n\n")[1]   # listed and in the description
    b = run_cli("bench", "--help")
    assert b.returncode == 0
    for name, text in cli.BENCHES.items():
        assert f"  {name:10s} {text}" in b.stdout


def test_a_preset_that_makes_the_scene_too_big_is_a_scene_error_before_allocating(capsys, monkeypatch, tmp_path):
    """The file fits; `--quality accurate` (the grid air on 2 m cells: 8x the cells of the 4 m lattice's
    air) no longer does, and the error names the key that grew."""
    from taichi_snow import Scene, limits, presets
    path = tmp_path / "roomy.yaml"
    path.write_text("name: roomy\n")
    as_written = sum(limits.scene_estimate(Scene.load(path)).values())
    accurate = sum(limits.scene_estimate(presets.resolve(Scene.load(path).replace(quality="accurate"))).values())
    assert accurate > 4 * as_written
    monkeypatch.setattr(limits, "available_bytes", lambda: 2 * as_written)
    assert cli.main(["check", str(path)]) == 0
    capsys.readouterr()
    assert cli.main(["simulate", str(path), "--quality", "accurate", "--steps", "1"]) == 2
    err = one_line(capsys)
    assert err.startswith(f"{path}: air.cell: the scene needs about ") and "more than the" in err
