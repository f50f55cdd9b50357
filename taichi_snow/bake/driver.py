"""`taichi-snow bake`: run a scene under every wind of a rose and combine the covers.

The runs go one after another in this process (one worker, no Ray needed), or as Ray tasks on a local
cluster or on the one at `address`: each task asks for `threads` CPUs, at most `workers` run at once,
and a task whose worker dies is retried (RETRIES). Each run's result is written under DIR/runs/ as it
lands, its stats.json last, keyed by the scene's hash, the steps and the wind: a rerun into the same DIR
skips the runs already done, and Ctrl-C leaves those in place. The combined outputs are written when
every run is in, from the runs' files in the rose's order, so they are the same bytes however the runs
were spread (combine.py).
"""
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from . import combine
from .one_run import run_wind, scene_hash
from .rose import reference

RETRIES = 3          # Ray's retries of a task whose worker died
SURFACE = "surface.npz"


class ThreadsError(ValueError):
    """--threads more than any machine of the cluster has."""


def run_dir(out, wind) -> Path:
    return Path(out) / "runs" / wind.key


def _done(out, wind, key) -> bool:
    """Whether the run of `wind` is in `out` under this key (the scene's hash and the steps) and this
    exact wind (the folder's name rounds it)."""
    d = run_dir(out, wind)
    try:
        st = json.loads((d / "stats.json").read_text())
    except (OSError, ValueError):
        return False
    w = st.get("wind", {})
    return (st.get("bake_key") == key and w.get("from_deg") == wind.from_deg and w.get("speed") == wind.speed
            and (d / "depth.npy").is_file())


def _surface(out, key):
    """The cover's surfaces kept in `out` for this key, or None."""
    try:
        f = np.load(Path(out) / SURFACE)
    except (OSError, ValueError):
        return None
    return f if str(f["bake_key"]) == key else None


def _write_atomic(path: Path, write):
    """write(f) into a file beside `path`, renamed onto it when whole: a run killed midway leaves no half file."""
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "wb") as f:
        write(f)
    os.replace(tmp, path)


def _save_run(out, wind, key, depth, stats, surface):
    """A run's files: depth.npy, then stats.json (its presence marks the run done); the surfaces once."""
    d = run_dir(out, wind)
    d.mkdir(parents=True, exist_ok=True)
    _write_atomic(d / "depth.npy", lambda f: np.save(f, depth))
    if _surface(out, key) is None:
        _write_atomic(Path(out) / SURFACE, lambda f: np.savez(f, bake_key=np.array(key), **surface))
    stats = dict(stats, bake_key=key, wind={"from_deg": wind.from_deg, "speed": wind.speed,
                                            "frequency": wind.frequency})
    _write_atomic(d / "stats.json", lambda f: f.write(json.dumps(stats, indent=1).encode()))


def _bar(total, initial):
    from tqdm import tqdm
    return tqdm(total=total, initial=initial, desc="bake", unit="run", file=sys.stderr,
                mininterval=0.5 if sys.stderr.isatty() else 10.0)


def _local(scene, todo, steps, threads, save, bar):
    for wind in todo:
        save(wind, *run_wind(scene, wind, steps, threads))
        bar.update(1)


def _ray_threads(ray, threads, workers, local):
    """CPUs per task: --threads, else the smallest machine's cores over the runs it may hold at once
    (this machine's over W locally; a whole machine on a cluster). Refused when no machine has that many."""
    nodes = [n["Resources"].get("CPU", 0) for n in ray.nodes() if n.get("Alive")]
    biggest, smallest = int(max(nodes, default=0)), int(min(nodes, default=0))
    if threads is None:
        threads = max(1, smallest // workers if local else smallest)
    if threads > biggest:
        raise ThreadsError(f"{threads}: no machine of the Ray cluster has that many CPUs (the most: {biggest})")
    return threads


def _ray(scene, todo, steps, threads, workers, address, save, bar):
    """The runs as Ray tasks, at most `workers` at once; returns the threads each ran on."""
    import ray
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:       # a cluster of its own, even where another one runs on this machine
            ray.init(address="local", num_cpus=max(os.cpu_count() or 1, workers * (threads or 1)),
                     include_dashboard=False, log_to_driver=False)
    pending = {}
    try:
        threads = _ray_threads(ray, threads, workers, local=not address)
        task = ray.remote(num_cpus=threads, max_retries=RETRIES)(run_wind)
        ref_scene = ray.put(scene)
        queue = list(todo)
        while queue or pending:
            while queue and len(pending) < workers:
                w = queue.pop(0)
                pending[task.remote(ref_scene, w, steps, threads)] = w
            ready, _ = ray.wait(list(pending), num_returns=1)
            w = pending.pop(ready[0])
            try:
                result = ray.get(ready[0])
            except ray.exceptions.RayTaskError as e:     # the run's own error, not Ray's wrapping of it
                raise e.cause from None
            save(w, *result)
            bar.update(1)
        return threads
    finally:
        for r in pending:
            try:
                ray.cancel(r, force=True)
            except Exception:        # Ray may be going down too (Ctrl-C reaches its processes)
                pass
        if started_here:
            ray.shutdown()


def bake(scene, winds, steps, out, workers=1, threads=None, address=None, cover_obj=None, say=print):
    """Run and combine; returns bake.json's content. workers == 1 and no address: in this process."""
    from ..bench.timing import machine
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    h = scene_hash(scene)
    key = f"{h}:{steps}"
    todo = [w for w in winds if not _done(out, w, key)]
    on_ray = workers > 1 or address is not None
    times = {}

    def save(wind, depth, stats, surface):
        _save_run(out, wind, key, depth, stats, surface)
        times[wind.key] = stats["wall_s"]

    bearing, speed = reference(scene)
    say(f"bake {scene.name} (its own wind: from_deg {bearing!r}, speed {speed!r}): "
        f"{len(winds)} winds, {len(winds) - len(todo)} already done in {out}, "
        f"{len(todo)} to run on {workers} worker{'s' if workers > 1 else ''}"
        + (f" (Ray{', ' + address if address else ', local'})" if on_ray else ""))
    t0 = time.perf_counter()
    with _bar(len(winds), len(winds) - len(todo)) as bar:
        if todo and on_ray:
            threads = _ray(scene, todo, steps, threads, workers, address, save, bar)
        elif todo:
            _local(scene, todo, steps, threads, save, bar)
    wall = time.perf_counter() - t0
    depths = [np.load(run_dir(out, w) / "depth.npy") for w in winds]
    report = combine.write(scene, winds, depths, out, _surface(out, key), cover_obj)
    info = {"scene": scene.name, "scene_source": str(scene.source), "scene_hash": h, "steps": steps,
            "scene_wind": {"from_deg": bearing, "speed": speed},
            "rose": [{"from_deg": w.from_deg, "speed": w.speed, "frequency": w.frequency, "run": w.key} for w in winds],
            "runs": {w.key: {"wall_s": json.loads((run_dir(out, w) / "stats.json").read_text())["wall_s"],
                             "this_bake": w.key in times} for w in winds},
            "workers": workers, "threads": threads, "ray": on_ray, "address": address,
            "wall_s": wall, "machine": machine(), **report}
    (out / "bake.json").write_text(json.dumps(info, indent=1))
    return info
