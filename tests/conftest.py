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

import pytest
import taichi as ti

from taichi_snow import runtime

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCENES = ROOT / "taichi_snow" / "scenes"

# Taichi keeps at most 100 MB of cached kernels by default and, past that, drops the least recently
# used quarter at every process exit: the suite's kernels (its child processes' too, which inherit
# this) are more than 100 MB, so each worker's exit used to evict kernels the next run needed.
os.environ.setdefault("TI_OFFLINE_CACHE_MAX_SIZE_OF_FILES", str(1 << 30))


def pytest_configure(config):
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
