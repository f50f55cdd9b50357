"""`taichi-snow bake` (taichi_snow/bake/): the rose's conventions against hand-worked winds, a bad rose and
a missing Ray refused on one line, a one-wind bake equal to `simulate --cover-out` byte for byte, and a
bake on Ray with one of its workers killed mid-run that still gives the same bytes as the same bake in
one process, then a rerun that skips every finished run."""
import csv
import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from taichi_snow import cli
from taichi_snow.bake import roofs, rose
from taichi_snow.scene import Scene


YARD = """name: yard
seed: 3
domain: {cells: [8, 4, 8], spacing: 2.0}
snow: {count: 3000, fall_speed: 1.0}
wind:
  - {type: global, velocity: [3.0, 0, 1.0], relax: 1.0, fraction: 1.0}
buildings:
  - {box: {min: [5, 0, 6], max: [9, 3, 10]}}
cover: {cell: 1.0, accelerate: 600}
"""
OWN_BEARING = math.degrees(math.atan2(-3.0, -1.0)) % 360.0    # the yard's wind blows toward +x, a little +z
OWN_SPEED = math.hypot(3.0, 1.0)
OUTPUTS = ("depth.npy", "depth.png", "max_depth.npy", "loads.csv")


@pytest.fixture
def yard(tmp_path):
    p = tmp_path / "yard.yaml"
    p.write_text(YARD)
    return p


def wind_scene(wind):
    return Scene.from_dict({"name": "w", "wind": [wind]})


def test_a_bearing_is_where_the_wind_comes_from_clockwise_from_north():
    sc = wind_scene({"type": "global", "velocity": [3.0, 0, 0]})          # toward east: from the west
    assert rose.reference(sc) == (270.0, 3.0)
    north = rose.turned(sc, rose.Wind(0.0, 6.0, 1.0))                    # from the north, twice as fast
    assert north.wind[0].velocity == pytest.approx([0.0, 0.0, -6.0], abs=1e-12)
    east = rose.turned(sc, rose.Wind(90.0, 3.0, 1.0))
    assert east.wind[0].velocity == pytest.approx([-3.0, 0.0, 0.0], abs=1e-12)
    assert rose.turned(sc, rose.Wind(270.0, 3.0, 1.0)) is sc             # its own wind: the scene itself
    bl = wind_scene({"type": "boundary_layer", "speed": 4.0, "height": 10.0, "roughness": 0.01,
                     "direction": [0.0, 0.0, 1.0]})                      # toward north: from the south
    assert rose.reference(bl) == (180.0, 4.0)
    t = rose.turned(bl, rose.Wind(225.0, 2.0, 1.0))                      # from the south-west
    assert t.wind[0].direction == pytest.approx([math.sqrt(0.5), 0.0, math.sqrt(0.5)], abs=1e-12)
    assert t.wind[0].speed == pytest.approx(2.0)
    force = wind_scene({"type": "global", "force": [0.0, 0, -2.0]})      # a force: speed is a factor on it
    assert rose.reference(force) == (0.0, 1.0)
    assert rose.turned(force, rose.Wind(0.0, 1.5, 1.0)).wind[0].force == pytest.approx([0, 0, -3.0])
    ws = rose.even(sc, 4, [2.0, 4.0])
    assert [(w.from_deg, w.speed) for w in ws] == [(270.0, 2.0), (270.0, 4.0), (0.0, 2.0), (0.0, 4.0),
                                                 (90.0, 2.0), (90.0, 4.0), (180.0, 2.0), (180.0, 4.0)]
    assert sum(w.frequency for w in ws) == pytest.approx(1.0)


def test_a_rose_is_read_and_normalised(tmp_path):
    p = tmp_path / "rose.csv"
    p.write_text("from_deg,speed,frequency\n0,3,2\n\n90,3,1\n180,0,1\n")       # a blank line is no wind
    assert rose.read(p) == [rose.Wind(0.0, 3.0, 0.5), rose.Wind(90.0, 3.0, 0.25), rose.Wind(180.0, 0.0, 0.25)]
    p.write_text("from_deg,speed,frequency\n0,3,1\n360,3,1\n")
    with pytest.raises(rose.RoseError, match=r"rose.csv:3: from_deg: the same wind as line 2"):
        rose.read(p)                                                   # 360 is 0: one wind, given twice
    p.write_text("speed,from_deg,frequency\n3,10,3\n5,200,1\n")         # the columns in any order
    assert rose.read(p) == [rose.Wind(10.0, 3.0, 0.75), rose.Wind(200.0, 5.0, 0.25)]


@pytest.mark.parametrize("text, where", [
    ("from_deg,speed\n0,3\n", "rose.csv:1: frequency: missing column"),
    ("from_deg,speed,frequency\n0,3,1\n400,3,1\n", "rose.csv:3: from_deg: 400 is outside 0-360"),
    ("from_deg,speed,frequency\n0,-3,1\n", "rose.csv:2: speed: -3 is negative"),
    ("from_deg,speed,frequency\n0,3,-1\n", "rose.csv:2: frequency: -1 is negative"),
    ("from_deg,speed,frequency\n0,fast,1\n", "rose.csv:2: speed: 'fast' is not a number"),
    ("from_deg,speed,frequency\n", "rose.csv: rows: no winds"),
], ids=["missing column", "bearing", "speed", "frequency", "not a number", "no rows"])
def test_a_bad_rose_is_one_line_naming_the_file_and_line(text, where, yard, tmp_path, capsys):
    (tmp_path / "rose.csv").write_text(text)
    rc = cli.main(["bake", str(yard), "--steps", "1", "--rose", str(tmp_path / "rose.csv"), "--out", str(tmp_path / "o")])
    out, err = capsys.readouterr()
    assert rc == 2 and out == "" and len(err.splitlines()) == 1
    assert err.startswith(f"{tmp_path}/{where}"), err
    assert not (tmp_path / "o").exists()


def test_more_than_one_worker_without_ray_names_the_pip_command(yard, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)
    rc = cli.main(["bake", str(yard), "--steps", "1", "--directions", "2", "--workers", "2", "--out", str(tmp_path / "o")])
    out, err = capsys.readouterr()
    assert (rc, out, err) == (2, "", "taichi-snow: --workers: needs the extra: pip install 'taichi-snow[ray]'\n")
    assert not (tmp_path / "o").exists()


def test_two_speeds_that_are_one_run_are_refused(yard, tmp_path, capsys):
    rc = cli.main(["bake", str(yard), "--steps", "1", "--directions", "2", "--speeds", "3,3.0004", "--out", str(tmp_path / "o")])
    out, err = capsys.readouterr()
    assert rc == 2 and err.startswith("taichi-snow: --speeds: 3.0,3.0004: two speeds are the same") and not out


def test_the_roofs_loads_are_the_depth_times_the_density_on_each_buildings_top():
    bare = Scene.from_dict({"name": "bare", "domain": {"cells": [4, 4, 4], "spacing": 2.0}, "cover": {"cell": 1.0}})
    assert np.array_equal(roofs.owners(bare, np.ones((8, 8), bool)), np.full((8, 8), roofs.NONE))
    sc = Scene.from_dict({"name": "two", "domain": {"cells": [8, 4, 8], "spacing": 2.0},
                          "buildings": [{"box": {"min": [2, 0, 2], "max": [6, 3, 6]}},
                                        {"box": {"min": [6, 0, 2], "max": [12, 5, 8]}}],
                          "cover": {"cell": 1.0, "density": 120.0}})
    shape = (16, 16)
    opened = np.ones(shape, bool)
    opened[2:12, 2:8] = False
    owner = roofs.owners(sc, opened)
    want = np.full(shape, roofs.NONE)
    want[2:6, 2:6] = 0
    want[6:12, 2:8] = 1        # the column at x 6.5 is the taller one's; the shared edge at x = 6 is no centre
    want[2:6, 6:8] = roofs.NONE
    assert np.array_equal(owner, want)
    depth = np.arange(256.0).reshape(shape) / 1000.0
    got = roofs.loads(depth, owner, 120.0)
    assert got == [(i, int((want == i).sum()), pytest.approx(120.0 * depth[want == i].mean()),
                    pytest.approx(120.0 * depth[want == i].max())) for i in (0, 1)]


def test_a_rose_of_the_scenes_own_wind_bakes_what_simulate_gives(yard, tmp_path):
    (tmp_path / "rose.csv").write_text(f"from_deg,speed,frequency\n{OWN_BEARING!r},{OWN_SPEED!r},3\n")
    assert cli.main(["simulate", str(yard), "--steps", "40", "--cover-out", str(tmp_path / "sim.npy")]) == 0
    assert cli.main(["bake", str(yard), "--steps", "40", "--rose", str(tmp_path / "rose.csv"),
                     "--out", str(tmp_path / "bake")]) == 0
    a, b = np.load(tmp_path / "sim.npy"), np.load(tmp_path / "bake" / "depth.npy")
    assert a.dtype == b.dtype == np.float64 and a.shape == b.shape and a.max() > 0
    assert (tmp_path / "sim.npy").read_bytes() == (tmp_path / "bake" / "depth.npy").read_bytes()
    info = json.loads((tmp_path / "bake" / "bake.json").read_text())
    assert [r["frequency"] for r in info["rose"]] == [1.0]
    with open(tmp_path / "bake" / "loads.csv") as f:
        rows = list(csv.DictReader(f))
    exp = [r for r in rows if r["wind"] == "expected"]
    assert len(exp) == 1 and float(exp[0]["mean_kg_m2"]) > 0


def _bake(yard, out, *flags, **kw):
    return subprocess.Popen([sys.executable, "-m", "taichi_snow.cli", "bake", str(yard), "--steps", "240",
                             "--directions", "3", "--threads", "1", "--out", str(out), *flags],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _descends_from(pid, root):
    """Whether process `pid` is `root` or one of its descendants (Ray's workers are the bake's)."""
    from pathlib import Path
    while pid > 1:
        if pid == root:
            return True
        try:
            pid = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            return False
    return False


def _running_a_wind(pid):
    from pathlib import Path
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().startswith(b"ray::run_wind")
    except OSError:
        return False


def _kill_a_run(proc, timeout=300, after_s=1.5):
    """SIGKILL the first of the bake's Ray workers seen running a wind (its process title is
    ray::run_wind), `after_s` into its run and while it still is; the pid, or None if the bake ended first."""
    from pathlib import Path
    seen = {}
    t0 = time.time()
    while proc.poll() is None and time.time() - t0 < timeout:
        for p in Path("/proc").glob("[0-9]*"):
            pid = int(p.name)
            if pid not in seen and _running_a_wind(pid) and _descends_from(pid, proc.pid):
                seen[pid] = time.time()
        for pid, since in list(seen.items()):
            if not _running_a_wind(pid):
                del seen[pid]
            elif time.time() - since > after_s:
                os.kill(pid, signal.SIGKILL)
                return pid
        time.sleep(0.05)
    return None


@pytest.mark.slow
def test_a_bake_on_ray_with_a_worker_killed_gives_the_bytes_of_one_process_and_a_rerun_skips_it(yard, tmp_path):
    one = _bake(yard, tmp_path / "one")
    _, err = one.communicate(timeout=600)
    assert one.returncode == 0, err[-3000:]
    ray = _bake(yard, tmp_path / "ray", "--workers", "2")
    killed = _kill_a_run(ray)
    _, err = ray.communicate(timeout=600)
    assert ray.returncode == 0, err[-3000:]
    assert killed is not None, "the bake ended before a worker could be killed"
    runs = sorted(p.name for p in (tmp_path / "one" / "runs").iterdir())
    assert len(runs) == 3 and runs == sorted(p.name for p in (tmp_path / "ray" / "runs").iterdir())
    for f in OUTPUTS + tuple(f"runs/{r}/depth.npy" for r in runs):
        assert (tmp_path / "one" / f).read_bytes() == (tmp_path / "ray" / f).read_bytes(), f
    info = json.loads((tmp_path / "ray" / "bake.json").read_text())
    assert info["ray"] and info["workers"] == 2 and all(r["this_bake"] for r in info["runs"].values())
    before = {f: (tmp_path / "ray" / f).read_bytes() for f in OUTPUTS}
    again = _bake(yard, tmp_path / "ray")
    out, err = again.communicate(timeout=600)
    assert again.returncode == 0, err[-3000:]
    assert "3 already done" in err and not any("Starting on arch" in x for x in err.splitlines())
    info = json.loads((tmp_path / "ray" / "bake.json").read_text())
    assert not any(r["this_bake"] for r in info["runs"].values())
    assert before == {f: (tmp_path / "ray" / f).read_bytes() for f in OUTPUTS}


def test_without_ray_one_worker_bakes_in_this_process(yard, tmp_path):
    """Ray blocked (None in sys.modules, as tests/test_extras.py does): --workers 1 needs none of it."""
    code = ("import sys\nsys.modules['ray'] = None\nfrom taichi_snow.cli import main\n"
            "sys.exit(main(sys.argv[1:]))\n")
    r = subprocess.run([sys.executable, "-c", code, "bake", str(yard), "--steps", "5", "--directions", "2",
                        "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    info = json.loads((tmp_path / "o" / "bake.json").read_text())
    assert not info["ray"] and len(info["runs"]) == 2
    assert np.load(tmp_path / "o" / "depth.npy").shape == (16, 16)   # 16 m over 1 m columns
