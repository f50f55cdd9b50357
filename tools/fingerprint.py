"""The bytes of every shipped scene after a few steps, for checking that a refactor changes no result.

    python tools/fingerprint.py SCENES_DIR [--steps N] [--only NAME ...] > prints.json

Each case is a shipped scene, or a shipped scene with a few keys changed (the other air model, the
other integrator, a cover with erosion), run for N steps on the CPU with 2 threads; what it prints is
the SHA-256 of every array of `snapshot()` and of the stats that are not timings, per case. Two
commits that give the same JSON give the same bytes. Run it from the repository root of each.
"""
import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

VARIANTS = {   # shipped scene -> {case name: overrides}; every case runs the scene itself too
    "building": {"grid": {"air.model": "grid"}, "stable": {"time.integrator": "stable"},
                 "grid-stable": {"air.model": "grid", "time.integrator": "stable"},
                 "cover": {"cover.erosion": {"threshold": 0.5}},
                 "none-cover": {"air.model": "none", "cover.erosion": {"threshold": 0.5}}},
    "calm": {"stable": {"time.integrator": "stable"}, "none": {"air.model": "none"},
             "none-stable": {"air.model": "none", "time.integrator": "stable"}},
    "global_wind": {"grid": {"air.model": "grid"}},
    "local_wind": {"grid-stable": {"air.model": "grid", "time.integrator": "stable"}},
    "mover": {"grid": {"air.model": "grid"}, "stable": {"time.integrator": "stable"}},
    "sealed": {"stable": {"time.integrator": "stable"}},
}
TIMINGS = {"wall_ms_per_step"}


def digest(snap, stats) -> dict:
    out = {}
    for k in sorted(snap):
        out[k] = hashlib.sha256(np.ascontiguousarray(snap[k]).tobytes()).hexdigest()[:16]
    plain = {k: v for k, v in stats.items() if k not in TIMINGS}
    out["stats"] = hashlib.sha256(json.dumps(plain, sort_keys=True, default=str).encode()).hexdigest()[:16]
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("scenes")
    ap.add_argument("--steps", type=int, default=12)
    ap.add_argument("--only", nargs="*")
    a = ap.parse_args(argv)
    import taichi as ti
    from taichi_snow import Scene, Simulation
    ti.init(arch=ti.cpu, cpu_max_num_threads=2, offline_cache=True)
    result = {}
    for path in sorted(Path(a.scenes).glob("*.yaml")):
        name = path.stem
        if a.only and name not in a.only:
            continue
        cases = {name: {}}
        cases.update({f"{name}:{k}": v for k, v in VARIANTS.get(name, {}).items()})
        for case, over in cases.items():
            scene = Scene.load(path, over)
            with Simulation(scene, threads=2) as sim:
                sim.step(a.steps)
                result[case] = digest(sim.snapshot(), sim.stats())
            print(case, "done", file=sys.stderr, flush=True)
    json.dump(result, sys.stdout, indent=1, sort_keys=True)


if __name__ == "__main__":
    main()
