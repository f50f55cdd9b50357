"""An install that works anywhere: a wheel built from this tree, installed into a fresh venv, run from
an empty folder, finds its scenes (the top-level scenes/, shipped as the package taichi_snow.scenes)
and its trade table as package data, not in the source tree; an editable install maps scenes/ too.

Two tests (about half a minute and a few seconds): the wheel is built from a copy of the tree, so the
build leaves nothing behind in the clone. The new venv sees the packages of the environment that runs
the tests (taichi is not downloaded again; this pip installs into it), whether that is the system's
Python or a venv (a venv's --system-site-packages would give the base interpreter's packages instead,
and run their .pth files, e.g. another checkout's editable install): see make_venv. The tests check
that the venv's own copy of taichi_snow is the one imported.
"""
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from conftest import ROOT
from test_cli_commands import SHIPPED

SOURCES = ("pyproject.toml", "README.md", "taichi_snow", "scenes")
IGNORED = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "imgui.ini")


def run(cmd, cwd, env=None, timeout=600):
    r = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"{cmd}: exit {r.returncode}\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}"
    return r


def copy_sources(src):
    src.mkdir()
    for name in SOURCES:
        p = ROOT / name
        if p.is_dir():
            shutil.copytree(p, src / name, ignore=IGNORED)
        else:
            shutil.copy(p, src / name)


def running_site_packages() -> list:
    """The site-packages folders the running interpreter imports from (a venv's, the system's, the user's)."""
    return [p for p in sys.path if os.path.basename(p) in ("site-packages", "dist-packages") and os.path.isdir(p)]


OWN = ("taichi_snow", "taichi-snow", "__editable__", "__editable___taichi_snow")


def make_venv(venv, cwd):
    """A venv without pip (no ensurepip needed: Debian's python lacks it; this pip installs into it)
    whose imports fall back to the running interpreter's packages, less any taichi_snow installed
    there (which would shadow the copy under test: an editable install's finder comes after sys.path)
    and less their .pth files: a folder of links to each site-packages folder's other entries, named
    in a .pth file of the venv's site-packages. Returns the venv's python."""
    run([sys.executable, "-m", "venv", "--without-pip", venv], cwd)
    py = venv / "bin" / "python"
    views = []
    for i, site in enumerate(running_site_packages()):
        view = venv / "running-env" / str(i)
        view.mkdir(parents=True)
        for entry in os.scandir(site):
            if not entry.name.startswith(OWN) and not entry.name.endswith(".pth"):
                (view / entry.name).symlink_to(entry.path)
        views.append(str(view))
    purelib = run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd).stdout.strip()
    Path(purelib, "_taichi_snow_test_env.pth").write_text("".join(v + "\n" for v in views))
    return py


def clean_env(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "DISPLAY", "WAYLAND_DISPLAY")}
    env["TMPDIR"] = str(tmp_path)
    return env


def test_the_venv_sees_the_running_environment_less_taichi_snow(tmp_path):
    """make_venv's venv imports what the running interpreter imports (pytest, taichi, from wherever
    they are), but no taichi_snow and no .pth file of the running environment's (an editable install)."""
    py = make_venv(tmp_path / "venv", tmp_path)
    code = ("import importlib.util, os, sys, pytest, taichi; print(os.path.realpath(pytest.__file__)); "
            "print(importlib.util.find_spec('taichi_snow') is None, any('__editable__' in p for p in sys.path))")
    where, no_snow, editable = run([py, "-c", code], tmp_path, clean_env(tmp_path)).stdout.split()
    import pytest as here
    assert (where, no_snow, editable) == (os.path.realpath(here.__file__), "True", "False")


@pytest.mark.install
def test_wheel_installs_into_a_fresh_venv_and_runs_shipped_scenes_by_name(tmp_path):
    src, wheels, venv, work = (tmp_path / d for d in ("src", "wheels", "venv", "work"))
    copy_sources(src)
    run([sys.executable, "-m", "pip", "wheel", ".", "--no-deps", "--no-build-isolation", "-q", "-w", wheels], src)
    wheel = next(wheels.glob("taichi_snow-*.whl"))
    # every file of the package and of scenes/ is in the wheel (a subpackage left out of pyproject.toml's list is not)
    tree = {str(p.relative_to(src)) for p in (src / "taichi_snow").rglob("*") if p.is_file()}
    tree |= {"taichi_snow/scenes/" + str(p.relative_to(src / "scenes")) for p in (src / "scenes").rglob("*") if p.is_file()}
    shipped = {n for n in zipfile.ZipFile(wheel).namelist() if not n.startswith("taichi_snow-")}
    assert shipped == tree, f"only in the tree: {sorted(tree - shipped)}; only in the wheel: {sorted(shipped - tree)}"
    py, exe = make_venv(venv, tmp_path), venv / "bin" / "taichi-snow"
    run([sys.executable, "-m", "pip", "--python", py, "install", "-q", "--no-deps", "--no-index", "--ignore-installed", wheel], tmp_path)
    work.mkdir()
    env = clean_env(tmp_path)

    where = run([py, "-c", "import taichi_snow; print(taichi_snow.__file__)"], work, env).stdout.strip()
    assert where.startswith(str(venv)), where          # the wheel's copy, not the tree nor the system's

    listed = run([exe, "scenes"], work, env).stdout
    assert [line.split()[0] for line in listed.splitlines()] == SHIPPED     # every scene of the tree's scenes/
    assert "calm" in run([exe, "check", "calm"], work, env).stdout
    assert "village" in run([exe, "check", "village"], work, env).stdout        # its meshes and heightmap too
    found = run([py, "-c", "from importlib import resources; print(resources.files('taichi_snow.scenes'))"], work, env)
    assert found.stdout.strip().startswith(str(venv)), found.stdout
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


@pytest.mark.install
def test_an_editable_install_finds_the_top_level_scenes(tmp_path):
    """pip install -e maps the package taichi_snow.scenes to the tree's scenes/ (pyproject.toml's
    package-dir; setuptools' editable finder maps only a regular package there, hence its __init__.py)."""
    src, venv, work = tmp_path / "src", tmp_path / "venv", tmp_path / "work"
    copy_sources(src)
    py, exe = make_venv(venv, tmp_path), venv / "bin" / "taichi-snow"
    run([sys.executable, "-m", "pip", "--python", py, "install", "-q", "--no-deps", "--no-build-isolation",
         "--no-index", "--ignore-installed", "-e", src], tmp_path)
    work.mkdir()
    env = clean_env(tmp_path)
    code = ("import taichi_snow; from importlib import resources; print(taichi_snow.__file__); "
            "print(resources.files('taichi_snow.scenes')); print(resources.files('taichi_snow.scenes').joinpath('village', 'barn.obj').is_file())")
    where, scenes, barn = run([py, "-c", code], work, env).stdout.split()
    assert (where, scenes, barn) == (str(src / "taichi_snow" / "__init__.py"), str(src / "scenes"), "True")
    listed = run([exe, "scenes"], work, env).stdout
    assert [line.split()[0] for line in listed.splitlines()] == SHIPPED     # every scene of the tree's scenes/
    assert "village" in run([exe, "check", "village"], work, env).stdout
