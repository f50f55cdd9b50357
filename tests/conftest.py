"""Taichi is initialised once per test session, on the CPU, with the offline cache on, and afresh
before every test that follows one which made fields (fresh_taichi); a module whose module-scoped
fixtures hold fields sets KEEP_TAICHI = True and gets a fresh runtime once, at its start.

Why afresh: Taichi's offline cache (~/.cache/taichi) keys a kernel by its IR, and the IR names every
field by its SNode id, its SNode tree's id and its global identifier, all counted from the runtime's
start. The same Simulation built after other fields (an earlier test's on the same xdist worker, or an
earlier Simulation of the same test) gets other ids and compiles again, from scratch (~15 s of CPU for
a grid Simulation, ~5 s for a particle one). From a fresh runtime the ids, and so the keys, depend only
on what the test itself builds: whatever worker runs it, a rerun of the suite loads its kernels from
the cache, and so does any later test (or child process: a fresh process is a fresh runtime) that
starts with the same Simulation. A fresh runtime costs ~0.4 s; only tests after one that made fields
pay it.
"""
import os
import pathlib
import sys

import pytest
import taichi as ti

from taichi_snow import runtime

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCENES = ROOT / "scenes"

# Taichi keeps at most 100 MB of cached kernels by default and, past that, drops the least recently
# used quarter at every process exit: the suite's kernels (its child processes' too, which inherit
# this) are more than 100 MB, so each worker's exit used to evict kernels the next run needed.
os.environ.setdefault("TI_OFFLINE_CACHE_MAX_SIZE_OF_FILES", str(1 << 30))
# Taichi's IR passes off (runtime.advanced_optimization), here and in the child processes: the
# suite compiles ~9x faster (from an empty cache 8 min 50 s against 21 min 55 s). Every test compares
# runs compiled the same way; the results differ from a user's build only in the last bits.
os.environ.setdefault("TAICHI_SNOW_FAST_COMPILE", "1")


# A run killed while it held Taichi's offline-cache lock (<cache>/ticache.lock, made while the cache's
# metadata is read or written) leaves it behind, and from then on every process warns "Lock ... failed"
# and compiles everything from scratch, caching nothing. No process holds it for long: one older than
# this is stale.
STALE_LOCK_S = 300


def taichi_cache_dir() -> pathlib.Path:
    """Where ti.init keeps the offline cache: TI_OFFLINE_CACHE_FILE_PATH, else Taichi's default
    (~/.cache/taichi/ticache); runtime.ensure passes no path of its own."""
    path = os.environ.get("TI_OFFLINE_CACHE_FILE_PATH")
    if path:
        return pathlib.Path(path).expanduser()
    from taichi.lang import impl
    return pathlib.Path(impl.default_cfg().offline_cache_file_path)


def remove_stale_locks(cache_dir, older_than_s=STALE_LOCK_S, now=None) -> list:
    """Remove the *.lock files in `cache_dir` and its subfolders (a backend's own cache) last
    modified more than `older_than_s` ago; returns the paths removed."""
    import time
    now = time.time() if now is None else now
    cache_dir = pathlib.Path(cache_dir)
    removed = []
    for lock in [*cache_dir.glob("*.lock"), *cache_dir.glob("*/*.lock")]:
        try:
            if now - lock.stat().st_mtime > older_than_s:
                lock.unlink()
                removed.append(lock)
        except FileNotFoundError:       # another process released or removed it meanwhile
            pass
    return removed


def pytest_configure(config):
    if not hasattr(config, "workerinput") and not os.environ.get(CHILD):   # once, before any ti.init
        for lock in remove_stale_locks(taichi_cache_dir()):
            print(f"conftest: removed a stale Taichi offline-cache lock, {lock}", file=sys.stderr)
    runtime.ensure("cpu", "f32")


def pytest_collection_modifyitems(config, items):
    """The long runs first (stable: the same order on every xdist worker), so that with
    `--dist loadgroup` (every test its own unit, a module with xdist_group as one) none of them
    starts last and leaves the other worker idle."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)


def taichi_used() -> bool:
    """Whether any field was materialised since the runtime started (a kernel alone leaves no id)."""
    return ti.lang.impl.get_runtime().prog.get_snode_tree_size() > 0


def fresh_taichi():
    """A new Taichi runtime on the CPU in f32 unless this one never made a field: ids from 0 again,
    so the kernels of a Simulation built next have the keys they have in a fresh process. Every
    field made before is gone (close or drop the Simulations first)."""
    if taichi_used():
        ti.reset()
        runtime._current = None
        runtime.ensure("cpu", "f32")


@pytest.fixture(scope="module", autouse=True)
def _fresh_taichi_per_module(request):
    if getattr(request.module, "KEEP_TAICHI", False):
        fresh_taichi()


@pytest.fixture(autouse=True)
def _fresh_taichi_per_test(request):
    if not getattr(request.module, "KEEP_TAICHI", False):
        fresh_taichi()


@pytest.fixture
def scene_path():
    return lambda name: SCENES / f"{name}.yaml"


# --- tests in a process of their own ----------------------------------------------------------------
# GGUI on lavapipe (Taichi 1.7.4) keeps Vulkan state per process that earlier tests on the same xdist
# worker can leave broken: a frame came back all sky, or with the cover unlit, about one clean-clone
# run in three, never when the test ran alone. A test marked `own_process` is run by a child pytest
# in a fresh interpreter (its fixtures are built there, not here) and its outcome reported here.
# Not pytest-forked nor pytest-isolate: both fork (multiprocessing's "fork"), and a child forked from a
# worker that has started Taichi (pytest_configure above, and every test before on that worker) hangs
# in its first CPU kernel, in taichi::ThreadPool::run waiting for the pool's threads, which a fork does
# not copy (pytest-forked 1.7.5, seen on these tests under -n 2 and on a two-test file; pytest-isolate
# 0.0.17 does not fork on a bare marker and, with --isolate, errors on pytest 9.2's _pytest.warnings).
CHILD = "TAICHI_SNOW_OWN_PROCESS"


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_protocol(item, nextitem):
    if item.get_closest_marker("own_process") is None or os.environ.get(CHILD):
        return None
    import subprocess
    import sys
    from _pytest.reports import TestReport
    item.ihook.pytest_runtest_logstart(nodeid=item.nodeid, location=item.location)
    env = dict(os.environ, **{CHILD: "1"})
    args = [sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider", "-p", "no:xdist",
            "-p", "no:randomly", item.nodeid]
    try:
        child = subprocess.run(args, cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
        out, rc, summary = child.stdout + child.stderr, child.returncode, child.stdout
    except subprocess.TimeoutExpired as e:
        out, rc, summary = f"{e}\n{e.stdout or ''}", -1, ""
    last = summary.strip().splitlines()[-1] if summary.strip() else ""
    if rc == 0 and " skipped" in last and " passed" not in last:
        import re
        said = re.search(r"^SKIPPED \[\d+\] (\S+?):(\d+): (.*)$", summary, re.M)
        outcome = "skipped"
        longrepr = (said[1], int(said[2]), said[3]) if said else (str(item.path), item.location[1], last)
    elif rc == 0:
        outcome, longrepr = "passed", None
    else:
        outcome, longrepr = "failed", f"in its own process (exit {rc}):\n{out}"
    report = TestReport(item.nodeid, item.location, {k: 1 for k in item.keywords}, outcome, longrepr,
                        "call", [])
    item.ihook.pytest_runtest_logreport(report=report)
    # what the item before set up for this one's module and the next does not need goes now, as
    # pytest's own protocol would tear it down after this item (else: "not torn down properly")
    item.session._setupstate.teardown_exact(nextitem)
    item.ihook.pytest_runtest_logfinish(nodeid=item.nodeid, location=item.location)
    return True
