"""Commands as a new user meets them: shipped scenes by name from any folder, `scenes`, the headless
demo that never overwrites a tracked file, playback speed handed to the window, progress on long runs."""
import hashlib
import json
import os
import subprocess
import sys

from taichi_snow import cli, data

from conftest import ROOT
from test_cli import cli as run_cli

SEED_SCENES = list(data.SEED_SCENES)
SHIPPED = sorted(SEED_SCENES + ["drift", "roof_step", "storm", "village"])   # the thesis's six, the cover's three, the meshes' one


def test_scenes_lists_every_shipped_scene_with_its_description(tmp_path):
    r = run_cli("scenes", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    rows = [line.split(None, 1) for line in r.stdout.splitlines()]
    assert [name for name, _ in rows] == SHIPPED == data.scene_names()
    from taichi_snow import Scene
    for name, description in rows:
        assert description == Scene.load(data.scene_path(name)).description


def test_a_bare_name_names_a_shipped_scene_unless_a_file_here_has_it(tmp_path):
    r = run_cli("simulate", "calm", "--steps", 10, "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    st = json.loads(r.stdout)
    assert st["scene"] == "calm" and st["steps"] == 10
    (tmp_path / "calm").write_text("name: mine\nsnow: {count: 7}\n")        # a file here wins
    r = run_cli("check", "calm", cwd=tmp_path)
    assert r.returncode == 0 and "scene: mine" in r.stdout and "snow particles: 7" in r.stdout
    r = run_cli("check", "calm.yaml", cwd=tmp_path)                        # a path is a path
    assert r.returncode == 2 and r.stderr.strip() == "calm.yaml: <file>: no such file"


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.exists() else None


def test_headless_run_writes_to_a_fresh_folder_not_to_the_tracked_screenshot(tmp_path):
    tracked = ROOT / "screenshots" / "building.png"
    before = _digest(tracked), tracked.stat().st_mtime_ns if tracked.exists() else None
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["TMPDIR"] = str(tmp_path)
    r = run_cli("run", "--max-frames", 2, "--size", "64x48", env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    out = r.stdout.strip().splitlines()[-1].removeprefix("wrote ")
    assert out.startswith(str(tmp_path / "taichi-snow-")) and out.endswith("/building.png")
    assert open(out, "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    assert "no display" in r.stderr
    assert (_digest(tracked), tracked.stat().st_mtime_ns if tracked.exists() else None) == before
    named = tmp_path / "mine" / "shot.png"
    r = run_cli("run", "calm", "--max-frames", 2, "--size", "64x48", "--screenshot", named, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip().splitlines()[-1] == f"wrote {named}" and named.read_bytes()[:4] == b"\x89PNG"


def test_run_hands_the_playback_speed_to_the_window(monkeypatch, capsys):
    from taichi_snow import render
    from taichi_snow.render import window as app
    seen = {}

    class FakeDemo:
        def __init__(self, scene_path, **kw):
            seen.update(kw, scene_path=scene_path)

        def run(self, max_frames=None, screenshot=None):
            seen.update(max_frames=max_frames)
            return max_frames

    monkeypatch.setattr(app, "display_available", lambda: True)
    monkeypatch.setattr(render, "vulkan_available", lambda: True)
    monkeypatch.setattr(app, "Demo", FakeDemo)
    assert cli.main(["run", "calm", "--speed", "2.5", "--max-frames", "3"]) == 0
    assert seen["speed"] == 2.5 and seen["max_frames"] == 3 and seen["scene_path"] == str(data.scene_path("calm"))
    assert cli.main(["run", "calm"]) == 0 and seen["speed"] == 1.0


def test_progress_on_a_long_run_goes_to_stderr_and_never_into_json(monkeypatch, capsys):
    monkeypatch.setattr(cli, "LONG_RUN", 20)       # stderr is not a terminal here: only a long run shows it
    assert cli.main(["simulate", "calm", "--steps", "24"]) == 0
    out, err = capsys.readouterr()
    assert "24/24" in err and "step/s" in err and "24/24" not in out
    assert cli.main(["simulate", "calm", "--steps", "24", "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["steps"] == 24 and "24/24" not in err


def test_progress_shows_on_a_terminal_or_for_a_long_run(monkeypatch):
    args = cli.build_parser().parse_args(["simulate", "calm"])
    for tty, steps, json_out, shown in [(False, cli.LONG_RUN - 1, False, False), (False, cli.LONG_RUN, False, True),
                                        (False, 4800, True, False), (True, 10, False, True), (True, 10, True, True)]:
        monkeypatch.setattr(cli.sys.stderr, "isatty", lambda: tty)
        args.json = json_out
        assert cli._progress(args, steps) is shown


def test_help_scenes_check_and_bad_flags_answer_without_starting_taichi(tmp_path):
    """The package's names load on first use, so these answer in a fraction of Taichi's start-up."""
    code = ("import contextlib, io, sys\nfrom taichi_snow import cli\n"
            "for argv in (['scenes'], ['check', 'calm'], ['simulate', 'calm', '--steps', '-3'], ['check', 'nope']):\n"
            "    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):\n"
            "        print(argv, cli.main(argv), file=sys.__stdout__)\n"
            "print('taichi' in sys.modules)\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split("\n")[-2] == "False" and r.stdout.count(" 0\n") == 2 and r.stdout.count(" 2\n") == 2
    from taichi_snow import Simulation, SimulationDiverged       # the names still import as before
    assert Simulation.__module__ == "taichi_snow.simulation" and SimulationDiverged.__name__ == "SimulationDiverged"
