"""`taichi-snow bench stability`: where each integrator stops being safe.

A grid over dt x alpha and over dt x b, on the building scene (wind, building, reaction). A point
is diverged when the watchdog raises, or when any particle moves faster than 100 m/s, far beyond
any wind in the scene.
"""
import json
from pathlib import Path

import numpy as np

from .. import data
from ..scene import Scene
from ..simulation import Simulation
from ..watchdog import SimulationDiverged
from .timing import machine

DTS = [1e-3, 1 / 96, 1 / 24, 0.1, 0.25, 0.5, 1.0, 2.0]
ALPHAS = [0.0, 0.5, 2.0, 10.0, 50.0, 250.0, 1000.0, 2000.0]
DRAGS = [0.0, 1.0, 9.37, 30.0, 100.0, 300.0, 1000.0, 9368.0]
BLOWUP = 100.0   # m/s


def outcome(scene, seconds=3.0):
    steps = int(min(max(3, np.ceil(seconds / scene.time.dt)), 240))
    with Simulation(scene) as sim:
        try:
            sim.step(steps)
        except SimulationDiverged:
            return "diverged", 0.0
        st = sim.stats()
        vmax = max(st["air_max_speed"], float(np.abs(sim.snapshot()["snow_vel"]).max(initial=0.0)))
    return ("stable" if st["finite"] and vmax < BLOWUP else "diverged"), st["substeps_mean"]


def run(json_path=None, plot_path=None, say=print):
    base = Scene.load(data.scene_path("building"))
    out = {"machine": machine(), "dts": DTS, "alphas": ALPHAS, "drags": DRAGS, "maps": {}}
    for integ in ("paper", "stable"):
        for name, values, key in (("alpha", ALPHAS, "air.repulsion"), ("b", DRAGS, None)):
            grid, subs = [], []
            for v in values:
                row, srow = [], []
                for dt in DTS:
                    ch = {"time.dt": dt, "time.integrator": integ}
                    if key:
                        ch[key] = v
                    else:
                        ch["snow.drag"], ch["snow.fall_speed"] = v, None
                    o, s = outcome(base.replace(**ch))
                    row.append(o)
                    srow.append(s)
                grid.append(row)
                subs.append(srow)
                say(f"stability {integ} {name}={v:g}: " + " ".join("." if o == "stable" else "X" for o in row))
            out["maps"][f"{integ}:dt-{name}"] = {"outcome": grid, "substeps_mean": subs}
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(out, indent=1))
    if plot_path:
        plot(out, plot_path)
    return out


def plot(out, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 4, figsize=(18, 4.4))
    for ax, key in zip(axes, ("paper:dt-alpha", "stable:dt-alpha", "paper:dt-b", "stable:dt-b")):
        m = out["maps"][key]
        ok = np.array([[o == "stable" for o in row] for row in m["outcome"]], float)
        ax.imshow(ok, cmap="RdYlGn", vmin=0, vmax=1, origin="lower", aspect="auto")
        ys = out["alphas"] if key.endswith("alpha") else out["drags"]
        ax.set_xticks(range(len(out["dts"])), [f"{d:.3g}" for d in out["dts"]], rotation=45, fontsize=7)
        ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys], fontsize=7)
        for i, row in enumerate(m["substeps_mean"]):
            for j, s in enumerate(row):
                if m["outcome"][i][j] == "stable" and s > 1:
                    ax.text(j, i, f"{s:.0f}", ha="center", va="center", fontsize=6)
        ax.set_xlabel("dt (s)")
        ax.set_ylabel("alpha (1/s^2)" if key.endswith("alpha") else "drag b (1/s)")
        ax.set_title(f"{key.split(':')[0]}: green stable, red diverged", fontsize=9)
    fig.suptitle(f"taichi-snow stability map (building scene; numbers: mean adaptive substeps) - {out['machine']}",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
