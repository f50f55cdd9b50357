"""Regenerate a cover scene's pictures from one run: the h/h0 map, the depth (NumPy), the drift pattern
round its first box (bench/drift_pattern.py), and the canvas and GGUI screenshots of the final state.

    python tools/cover_shots.py SCENE --steps N [--dir screenshots] [--size 1280x720]

It equals `simulate SCENE --steps N --cover-plot DIR/NAME_map.png` followed by `render SCENE --frames N
--no-wind --renderer canvas|ggui`, but steps the scene once: the state is saved after N steps and each
renderer (GGUI in a process of its own, as it needs) draws it from the checkpoint.
"""
import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from taichi_snow.render.options import RenderOptions

DRAW = """
import sys
from taichi_snow import runtime
runtime.ensure("cpu")
from taichi_snow.render import Camera, render_run
from taichi_snow.render.options import RenderOptions
from taichi_snow.simulation import Simulation
ckpt, out, renderer = sys.argv[1:4]
w, h = (int(v) for v in sys.argv[4].split("x"))
size = float(sys.argv[5])
with Simulation.load(ckpt) as sim:
    render_run(sim, Camera.for_scene(sim.scene), RenderOptions(show_wind=False, snow_size=size), 0, out_png=out,
               renderer=renderer, size=(w, h), progress=False)
print("wrote", out)
"""


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("scene")
    p.add_argument("--steps", type=int, required=True)
    p.add_argument("--dir", default="screenshots")
    p.add_argument("--size", default="1280x720")
    p.add_argument("--data", default="docs/results", help="where the depth (NAME_depth.npy) and its pattern go")
    p.add_argument("--snow-size", type=float, default=RenderOptions.snow_size,
                   help="the flakes' radius in the screenshots, m (smaller: the cover shows through a dense snowfall)")
    p.add_argument("--state", help="keep the state after N steps here (.npz), or draw from it if it exists")
    a = p.parse_args(argv)
    from taichi_snow import cli, runtime
    runtime.ensure("cpu")
    from taichi_snow.bench.drift_pattern import markdown, pattern, step_drift
    from taichi_snow.cover import maps
    from taichi_snow.scene import Scene
    from taichi_snow.simulation import Simulation
    path = cli.scene_file(a.scene)
    scene = Scene.load(path)
    out = Path(a.dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        ckpt = Path(a.state) if a.state else Path(tmp) / "state.npz"
        loaded = ckpt.exists()
        with (Simulation.load(str(ckpt)) if loaded else Simulation(scene)) as sim:
            if sim.steps_done < a.steps:
                sim.step(a.steps - sim.steps_done)
            wall = None if loaded else time.perf_counter() - t0     # (a redraw from a state: no run timed)
            stats = sim.stats()
            snap = sim.snapshot()
            maps.plot_depth(out / f"{scene.name}_map.png", snap, scene, sim.cover.open)
            depth = snap["cover_depth"]
            sim.save(ckpt)
        stats["wall_s"] = wall
        print(json.dumps({k: stats[k] for k in ("steps", "wall_s", "snow_deposited", "snow_eroded", "snow_blown",
                                                "cover_mean_depth_m", "cover_max_depth_m", "cover_mass_error")}))
        import numpy as np
        data = Path(a.data)
        data.mkdir(parents=True, exist_ok=True)
        np.save(data / f"{scene.name}_depth.npy", depth)
        if scene.boxes():
            pat = pattern(scene, depth)
            if len(scene.boxes()) == 2:
                pat["step"] = step_drift(scene, depth)
            pat["run"] = {k: stats[k] for k in ("steps", "wall_s", "snow_deposited", "cover_mean_depth_m")}
            with open(data / f"{scene.name}_pattern.json", "w") as f:
                json.dump(pat, f, indent=1)
            print(markdown(pat))
            if "step" in pat:
                print(json.dumps({k: v for k, v in pat["step"].items() if not isinstance(v, list)}))
        for renderer, name in (("canvas", f"{scene.name}.png"), ("ggui", f"{scene.name}_ggui.png")):
            subprocess.run([sys.executable, "-c", DRAW, str(ckpt), str(out / name), renderer, a.size, str(a.snow_size)],
                           check=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
