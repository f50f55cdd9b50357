"""Optional dependencies are extras (pyproject.toml): the main job runs without them, and a flag that
needs a missing one says, on one line with exit 2, which pip command installs it. A missing module is
made here by putting None in sys.modules (import then fails, and importlib.util.find_spec answers None):
in this process for the guard, in a child process for the main job."""
import json
import subprocess
import sys

import pytest

from taichi_snow import cli

from conftest import ROOT
from test_cli import errors

EXTRA_MODULES = {"usd": "pxr", "video": "imageio_ffmpeg", "plot": "matplotlib", "ray": "ray"}


@pytest.mark.parametrize("extra, flag, argv", [
    ("usd", "--format usd", ["simulate", "calm", "--steps", "1", "--export", "{tmp}/usd", "--format", "usd"]),
    ("video", "--video", ["render", "calm", "--frames", "1", "--renderer", "canvas", "--size", "64x48", "--video", "{tmp}/v.mp4"]),
    ("plot", "--cover-plot", ["simulate", "calm", "--steps", "1", "--cover-plot", "{tmp}/c.png"]),
], ids=["usd", "video", "plot"])
def test_a_flag_whose_extra_is_missing_names_the_pip_command(extra, flag, argv, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, EXTRA_MODULES[extra], None)
    rc = cli.main([a.format(tmp=tmp_path) for a in argv])
    out, err = capsys.readouterr()
    assert (rc, out, err) == (2, "", f"taichi-snow: {flag}: needs the extra: pip install 'taichi-snow[{extra}]'\n")
    assert not list(tmp_path.iterdir())                                    # refused before anything ran


def test_bench_plot_without_matplotlib_is_refused_before_the_bench_runs(monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    args = cli.build_parser().parse_args(["bench", "speed", "--quick", "--plot", "speed.png"])
    with pytest.raises(cli.FlagError, match=r"^--plot: needs the extra: pip install 'taichi-snow\[plot\]'$"):
        cli.check_flags(args)
    args = cli.build_parser().parse_args(["bench", "speed", "--quick"])
    cli.check_flags(args)                                                  # no plot: no matplotlib needed


def test_with_the_extras_present_the_flags_pass_the_check(tmp_path):
    for argv in (["simulate", "calm", "--export", str(tmp_path), "--format", "usd"],
                 ["render", "calm", "--video", "v.mp4"], ["simulate", "calm", "--cover-plot", "c.png"]):
        cli.check_flags(cli.build_parser().parse_args(argv))


BLOCKED = ("import sys\n"
           "for m in sys.argv[1].split(','):\n"
           "    sys.modules[m] = None\n"
           "from taichi_snow.cli import main\n"
           "sys.exit(main(sys.argv[2:]))\n")


def child(modules, *argv, cwd):
    return subprocess.run([sys.executable, "-c", BLOCKED, ",".join(modules), *map(str, argv)], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


def test_the_main_job_needs_no_extra(tmp_path):
    """scenes, check (the village's meshes too) and simulate with none of the extras' modules; and the
    message, alone on stderr with no traceback, from a command line."""
    blocked = sorted(EXTRA_MODULES.values())
    r = child(blocked, "scenes", cwd=tmp_path)
    assert r.returncode == 0 and "village" in r.stdout, r.stderr[-3000:]
    r = child(blocked, "check", "village", cwd=tmp_path)
    assert r.returncode == 0 and "village" in r.stdout, r.stderr[-3000:]
    r = child(blocked, "simulate", "calm", "--steps", 3, "--json", "--export", tmp_path / "ply", cwd=tmp_path)
    assert r.returncode == 0 and json.loads(r.stdout)["steps"] == 3, r.stderr[-3000:]
    r = child(["pxr"], "simulate", "calm", "--steps", 3, "--export", tmp_path / "usd", "--format", "usd", cwd=tmp_path)
    assert (r.returncode, r.stdout, errors(r)) == (
        2, "", ["taichi-snow: --format usd: needs the extra: pip install 'taichi-snow[usd]'"]), r.stderr[-3000:]


def test_the_test_extra_installs_every_other_extra():
    """CI (.ci/run: pip install '.[test]') tests every extra."""
    import re
    text = (ROOT / "pyproject.toml").read_text()
    test = re.search(r"^test = \[(.*)\]", text, re.M).group(1)
    named = re.search(r'"taichi-snow\[([a-z,]+)\]"', test).group(1).split(",")
    assert sorted(named) == sorted(cli.EXTRAS) and cli.EXTRAS == EXTRA_MODULES
