"""Checkpoints through the command line: `simulate --out` writes one, `--resume` continues it in a
fresh process, and 100 + 100 steps give the same bytes as 200 straight, on 1, 2 and 8 threads
(the building scene: snow sorts every 16 steps and respawns at the ground and by collision fall
inside both halves)."""
import json

import numpy as np

from test_cli import cli, errors


def checkpoint(path):
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def test_resumed_run_equals_the_straight_run_bit_for_bit_on_any_thread_count(tmp_path):
    straight, half, resumed = tmp_path / "straight.npz", tmp_path / "half.npz", tmp_path / "resumed.npz"
    r = cli("simulate", "building", "--steps", 200, "--threads", 1, "--json", "--out", straight)
    assert r.returncode == 0, r.stderr[-2000:]
    whole = json.loads(r.stdout)
    r = cli("simulate", "building", "--steps", 100, "--threads", 2, "--json", "--out", half)
    assert r.returncode == 0, r.stderr[-2000:]
    first = json.loads(r.stdout)
    r = cli("simulate", "building", "--steps", 100, "--threads", 8, "--json", "--resume", half, "--out", resumed)
    assert r.returncode == 0, r.stderr[-2000:]
    second = json.loads(r.stdout)
    assert second["steps"] == whole["steps"] == 200
    for key in ("snow_respawned_ground", "snow_respawned_collision"):
        assert 0 < first[key] < second[key] == whole[key]           # respawns in both halves
    a, b, h = checkpoint(straight), checkpoint(resumed), checkpoint(half)
    positions = [k for k in a if "pos" in k]            # the state arrays (names are the checkpoint's)
    assert sorted(a) == sorted(b) == sorted(h) and len(positions) >= 2
    differ = [k for k in a if a[k].dtype != b[k].dtype or a[k].shape != b[k].shape or a[k].tobytes() != b[k].tobytes()]
    assert differ == []
    assert all(not np.array_equal(h[k], a[k]) for k in positions)          # the second half did move


def test_resume_refuses_another_scene_and_scene_flags(tmp_path):
    state = tmp_path / "calm.npz"
    r = cli("simulate", "calm", "--steps", 2, "--out", state)
    assert r.returncode == 0, r.stderr[-2000:]
    r = cli("simulate", "building", "--steps", 2, "--resume", state)
    assert r.returncode == 2 and errors(r) == [f"taichi-snow: --resume: {state} continues scene 'calm', not 'building'"]
    r = cli("simulate", "calm", "--steps", 2, "--resume", state, "--quality", "fast")
    assert r.returncode == 2
    assert r.stderr.strip() == ("taichi-snow: --quality: cannot be combined with --resume "
                                "(the checkpoint fixes the scene)")
    r = cli("simulate", "calm", "--steps", 2, "--resume", tmp_path / "missing.npz")
    assert r.returncode == 2 and r.stderr.strip() == f"taichi-snow: --resume: {tmp_path / 'missing.npz'}: no such file"
