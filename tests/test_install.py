"""An install that works anywhere: a wheel built from this tree, installed into a fresh venv, run from
an empty folder, finds its scenes and its trade table as package data, not in the source tree.

One test (about half a minute): the wheel is built from a copy of the tree, so the build leaves
nothing behind in the clone; the venv sees the system's site-packages (taichi is not downloaded
again; this pip installs into it), and the test checks that the venv's own copy of taichi_snow is the one imported.
"""
import json
import os
import shutil
import subprocess
import sys

import pytest

from conftest import ROOT

SOURCES = ("pyproject.toml", "README.md", "taichi_snow")


def run(cmd, cwd, env=None, timeout=600):
    r = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"{cmd}: exit {r.returncode}\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}"
    return r


@pytest.mark.install
def test_wheel_installs_into_a_fresh_venv_and_runs_shipped_scenes_by_name(tmp_path):
    src, wheels, venv, work = (tmp_path / d for d in ("src", "wheels", "venv", "work"))
    src.mkdir()
    for name in SOURCES:
        p = ROOT / name
        if p.is_dir():
            shutil.copytree(p, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy(p, src / name)
    run([sys.executable, "-m", "pip", "wheel", ".", "--no-deps", "--no-build-isolation", "-q", "-w", wheels], src)
    wheel = next(wheels.glob("taichi_snow-*.whl"))
    # --without-pip: no ensurepip needed (Debian's python lacks it); this pip installs into the venv
    run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", venv], tmp_path)
    py, exe = venv / "bin" / "python", venv / "bin" / "taichi-snow"
    run([sys.executable, "-m", "pip", "--python", py, "install", "-q", "--no-deps", "--no-index", "--ignore-installed", wheel], tmp_path)
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "DISPLAY", "WAYLAND_DISPLAY")}
    env["TMPDIR"] = str(tmp_path)

    where = run([py, "-c", "import taichi_snow; print(taichi_snow.__file__)"], work, env).stdout.strip()
    assert where.startswith(str(venv)), where          # the wheel's copy, not the tree nor the system's

    listed = run([exe, "scenes"], work, env).stdout
    assert [line.split()[0] for line in listed.splitlines()] == [
        "building", "calm", "drift", "global_wind", "local_wind", "mover", "roof_step", "sealed", "village"]
    assert "calm" in run([exe, "check", "calm"], work, env).stdout
    sim = json.loads(run([exe, "simulate", "calm", "--steps", 10, "--json"], work, env).stdout)
    assert sim["scene"] == "calm" and sim["steps"] == 10 and sim["finite"]
    r = run([exe, "render", "building", "--renderer", "canvas", "--frames", 2, "--size", "64x48",
             "--out", "b.png"], work, env)
    assert (work / "b.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", r.stderr
    trade = run([py, "-c", "from taichi_snow import presets; print(presets.load_trade()['reference'])"], work, env)
    assert trade.stdout.strip() == "reference"                              # the shipped trade table (--budget-ms)
    r = run([exe, "run", "--max-frames", 2, "--size", "64x48"], work, env)   # the default scene, headless
    out = r.stdout.strip().splitlines()[-1].removeprefix("wrote ")
    assert out.startswith(str(tmp_path / "taichi-snow-")) and out.endswith("building.png") and os.path.isfile(out)
    # nothing else written here (GGUI's Dear ImGui leaves its imgui.ini settings file in the folder it runs in)
    assert sorted(p.name for p in work.iterdir() if p.name != "imgui.ini") == ["b.png"]
