"""One wind of a bake: the scene turned to it, run for its steps from the scene's start (in this process,
or in a Ray worker: nothing here knows which).

It returns what the driver writes (the driver's disk is the one that counts when the worker is another
machine's): the cover's depth on each column's topmost surface, float64 metres (what `simulate
--cover-out F.npy` writes), the run's stats, and the cover's surfaces, the same for every wind.
"""
import hashlib
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

IGNORED = ("description", "camera")       # scene keys that do not change the snow: not in the hash


def _file_digest(path) -> str:
    return "sha256:" + hashlib.sha256(Path(path).read_bytes()).hexdigest()


def scene_hash(scene) -> str:
    """sha256 of the scene's settings, with every file it names (meshes, heightmaps) by its content
    rather than its path: the key of a bake's runs, so that a rerun skips those already done."""
    def walk(v):
        if isinstance(v, dict):
            return {k: walk(x) for k, x in v.items() if k not in IGNORED}
        if isinstance(v, list):
            return [walk(x) for x in v]
        if isinstance(v, str) and os.path.isabs(v) and os.path.isfile(v):
            return _file_digest(v)
        return v
    d = walk(scene.to_dict())
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()


def run_wind(scene, wind, steps, threads=None):
    """(depth, stats, surface) of `scene` turned to `wind` after `steps` steps, on the CPU with
    `threads` threads (None: every core). A fresh Taichi runtime for each run, so that the offline
    cache serves every run after the first (its keys count fields from the runtime's start)."""
    from .. import runtime
    from ..simulation import Simulation
    from .rose import turned
    t0 = time.perf_counter()
    runtime.ensure("cpu", "f32", threads=threads, fresh=True)
    with Simulation(turned(scene, wind)) as sim:
        sim.step(steps)
        snap = sim.snapshot()
        stats = sim.stats()
        surface = {"cover_base": snap["cover_base"], "open": np.asarray(sim.cover.open, bool)}
        depth = np.asarray(snap["cover_depth"], np.float64)
    stats.update({"wall_s": time.perf_counter() - t0, "threads": runtime.threads(), "host": platform.node()})
    return depth, stats, surface
