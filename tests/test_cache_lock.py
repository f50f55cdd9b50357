"""conftest's guard against a stale Taichi offline-cache lock (a killed run's ticache.lock, after which
every process runs with no cache), on a temporary folder."""
import os
import subprocess
import sys
import time

from conftest import ROOT, STALE_LOCK_S, remove_stale_locks, taichi_cache_dir


def test_only_old_lock_files_are_removed(tmp_path):
    old, fresh, backend = tmp_path / "ticache.lock", tmp_path / "other.lock", tmp_path / "gfx" / "metadata.lock"
    backend.parent.mkdir()
    kept = [tmp_path / "ticache.tcb", tmp_path / "T0123.tic", fresh]
    for p in (old, backend, *kept):
        p.write_text("")
    long_ago = time.time() - STALE_LOCK_S - 60
    for p in (old, backend, tmp_path / "ticache.tcb"):
        os.utime(p, (long_ago, long_ago))
    assert sorted(remove_stale_locks(tmp_path)) == sorted([old, backend])
    assert not old.exists() and not backend.exists() and all(p.exists() for p in kept)
    assert remove_stale_locks(tmp_path, now=time.time() + STALE_LOCK_S + 1) == [fresh]
    assert remove_stale_locks(tmp_path / "absent") == []


def test_the_cache_folder_is_taichis(monkeypatch, tmp_path):
    monkeypatch.setenv("TI_OFFLINE_CACHE_FILE_PATH", str(tmp_path))
    assert taichi_cache_dir() == tmp_path
    monkeypatch.delenv("TI_OFFLINE_CACHE_FILE_PATH")
    from taichi.lang import impl
    assert str(taichi_cache_dir()) == impl.default_cfg().offline_cache_file_path


def test_a_session_starts_by_removing_a_stale_lock(tmp_path):
    """A pytest session (this conftest) with the cache in tmp_path removes the stale lock before
    Taichi starts, so the kernel it compiles is cached."""
    (tmp_path / "tests").mkdir()
    lock = tmp_path / "cache" / "ticache.lock"
    lock.parent.mkdir()
    lock.write_text("")
    os.utime(lock, (time.time() - STALE_LOCK_S - 60,) * 2)
    (tmp_path / "tests" / "test_k.py").write_text(
        "import taichi as ti\n"
        "def test_k():\n"
        "    x = ti.field(ti.f32, 4)\n"
        "    @ti.kernel\n"
        "    def k():\n"
        "        for i in x: x[i] = 1.0\n"
        "    k()\n")
    env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=str(lock.parent))
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist",
                        "--rootdir", str(tmp_path), "--confcutdir", str(tmp_path), "-c", os.devnull,
                        "-p", "conftest", str(tmp_path / "tests")], cwd=ROOT / "tests", env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "removed a stale Taichi offline-cache lock" in r.stderr and "Lock" not in r.stderr, r.stderr
    assert not lock.exists() and list(lock.parent.glob("*.tic"))
