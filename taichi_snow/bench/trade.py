"""`taichi-snow bench trade`: what each knob costs and what it buys.

Every point (presets.POINTS) is a configuration (integrator, substeps, air spacing over the same 52x32x52 m
domain, precision, reaction, or the conventional foil). For each we measure four errors and
the cost (median ms/step of the building scene). Definitions are in docs/metrics.md.
"""
import math
import time

import numpy as np
from scipy.spatial import cKDTree

from .. import data, metrics, runtime
from ..presets import POINTS, REFERENCE, configure
from ..scene import Scene
from ..simulation import Simulation
from .timing import machine, time_steps, write_outputs

UNIFORM = {"name": "uniform", "seed": 4, "air": {"viscosity": 2.0}, "snow": {"reaction": 0.0},
           "wind": [{"type": "global", "velocity": [3.0, 0, 0], "relax": 0.5, "fraction": 1.0}]}


def density_cv(snap, scene):
    """Coefficient of variation of the free air's neighbour count within r_e (incompressibility)."""
    free = snap["air_kind"] == 0
    if free.sum() < 2:
        return float("nan")
    size = scene.domain.size
    re = scene.air.reach * scene.domain.spacing
    p = snap["air_pos"]
    box = np.array([size[0], size[1] + 4 * re + 1, size[2]]) if scene.domain.sides == "periodic" else size + 4 * re + 1
    tree = cKDTree(np.mod(p, box), boxsize=box)
    counts = np.array([len(x) for x in tree.query_ball_point(np.mod(p[free], box), re)], float)
    return float(counts.std() / counts.mean())


def lee_field(snaps, box, shape=(4, 3, 4)):
    """Time-mean snow velocity on a coarse grid just behind the block (wind toward -x)."""
    lo = np.array([box.min[0] - 16.0, 0.0, box.min[2] - 4.0])
    hi = np.array([box.min[0], box.max[1], box.max[2] + 4.0])
    total = np.zeros(shape + (3,))
    count = np.zeros(shape)
    for s in snaps:
        p, v = s["snow_pos"], s["snow_vel"]
        m = metrics.in_box(p, lo, hi)
        idx = np.minimum(((p[m] - lo) / (hi - lo) * shape).astype(int), np.array(shape) - 1)
        np.add.at(total, tuple(idx.T), v[m])
        np.add.at(count, tuple(idx.T), 1)
    return total / np.maximum(count, 1)[..., None]


def sample(sim, warm_steps, n, every):
    sim.step(warm_steps)
    out = []
    for _ in range(n):
        sim.step(every)
        out.append(sim.snapshot())
    return out


def measure(knobs, seconds=20.0, say=print):
    prec = knobs.get("precision", "f32")
    calm = configure(Scene.load(data.scene_path("calm")), knobs)
    uni = configure(Scene.from_dict(UNIFORM), knobs)
    bld = configure(Scene.load(data.scene_path("building")), knobs)
    spd = int(round(1.0 / calm.time.dt))                     # steps per second
    warm, n, every = int(10 * spd), int(seconds * spd / 6), 6
    t0 = time.perf_counter()
    sim = Simulation(calm, precision=prec)
    snaps = sample(sim, warm, n // 2, every)
    ny = calm.domain.size[1]
    fall = np.mean([metrics.fall_speed(s, 0.25 * ny, 0.75 * ny) for s in snaps])
    sim.close()
    sim = Simulation(uni, precision=prec)
    snaps = sample(sim, warm, n // 2, every)
    mids = [(s["snow_pos"][:, 1] > 0.25 * ny) & (s["snow_pos"][:, 1] < 0.75 * ny) for s in snaps]
    snow_vx = np.mean([s["snow_vel"][m, 0].mean() for s, m in zip(snaps, mids)])
    if uni.air.model == "particles":
        air_vx = np.mean([s["air_vel"][s["air_kind"] == 0, 0].mean() for s in snaps])
        cv = density_cv(snaps[-1], uni)
    else:
        air_vx, cv = 3.0, float("nan")    # the foil has no air: it should drift with the wind it never sees
    sim.close()
    sim = Simulation(bld, precision=prec)
    compile_s, ms, runs = time_steps(sim)
    snaps = sample(sim, warm, n, every)
    field = lee_field(snaps, bld.buildings[0].box)
    lee_ratio = metrics.lee_ratio(snaps, bld.buildings[0].box)
    n_free = int(sim.layout.n_free)
    sim.close()
    return {
        "fall_speed": float(fall), "fall_error": float(abs(fall - calm.snow.fall_speed) / calm.snow.fall_speed),
        "drift_error": float(abs(snow_vx - air_vx) / abs(air_vx)), "density_cv": cv,
        "lee_ratio": float(lee_ratio), "lee_field": field.tolist(),
        "ms_per_step": float(ms), "ms_runs": runs, "compile_s": float(compile_s),
        "air_particles": n_free, "wall_s": time.perf_counter() - t0,
    }


def pareto(points, key):
    """Indices of the points no other point beats on both cost and error."""
    front = []
    for i, p in enumerate(points):
        if not math.isfinite(p[key]):
            continue
        if not any(q is not p and math.isfinite(q[key]) and q["ms_per_step"] <= p["ms_per_step"]
                   and q[key] <= p[key] and (q["ms_per_step"] < p["ms_per_step"] or q[key] < p[key])
                   for q in points):
            front.append(i)
    return front


def run(json_path=None, plot_path=None, md_path=None, seconds=20.0, say=print):
    results = []
    todo = sorted(POINTS + [REFERENCE], key=lambda p: p.knobs.get("precision", "f32"))   # f32 first: one re-init
    for pt in todo:
        say(f"trade: {pt.label} ...")
        r = {"id": pt.id, "name": pt.label, "knobs": dict(pt.knobs)}
        r.update(measure(pt.knobs, seconds))
        results.append(r)
        say(f"  {r['ms_per_step']:.2f} ms/step, fall {r['fall_error']:.3f}, drift {r['drift_error']:.3f}, "
            f"cv {r['density_cv']:.3f}, lee ratio {r['lee_ratio']:.2f} ({r['wall_s']:.0f} s)")
    ref = next(r for r in results if r["id"] == REFERENCE.id)
    rf = np.asarray(ref["lee_field"])
    for r in results:
        f = np.asarray(r["lee_field"])
        r["lee_error"] = float(np.linalg.norm(f - rf) / np.linalg.norm(rf))
    pts = [r for r in results if r is not ref]
    for i in pareto(pts, "lee_error"):
        pts[i]["pareto"] = True
    runtime.ensure("cpu", "f32")
    out = {"machine": machine(), "seconds_sampled": seconds, "reference": REFERENCE.id, "points": results}
    return out, write_outputs(out, markdown(out), json_path, md_path, plot_path, plot)


def markdown(out):
    rows = ["| point | ms/step | compile s | fall err | drift err | density CV | lee ratio | lee err vs ref | front |",
            "|---|---|---|---|---|---|---|---|---|"]
    for r in out["points"]:
        rows.append(f"| {r['name']} | {r['ms_per_step']:.2f} | {r['compile_s']:.1f} | {r['fall_error']:.3f} | "
                    f"{r['drift_error']:.3f} | {r['density_cv']:.3f} | {r['lee_ratio']:.2f} | "
                    f"{r['lee_error']:.3f} | {'yes' if r.get('pareto') else ''} |")
    return f"Machine: {out['machine']}\n\n" + "\n".join(rows) + "\n"


def plot(out, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    pts = [r for r in out["points"] if r["id"] != out["reference"]]
    fig, axes = plt.subplots(1, 4, figsize=(18, 4.6))
    for ax, key, label in zip(axes, ("lee_error", "fall_error", "drift_error", "density_cv"),
                              ("lee field error vs reference", "still-air fall speed error",
                               "drift error in uniform wind", "air density CV")):
        xs = [r["ms_per_step"] for r in pts]
        ys = [r[key] for r in pts]
        ax.scatter(xs, ys, c="tab:blue")
        front = sorted((pts[i] for i in pareto(pts, key)), key=lambda r: r["ms_per_step"])
        ax.plot([r["ms_per_step"] for r in front], [r[key] for r in front], "r--", label="Pareto front")
        for r in pts:
            if math.isfinite(r[key]):
                ax.annotate(r["name"], (r["ms_per_step"], r[key]), fontsize=6, xytext=(3, 3), textcoords="offset points")
        ax.set_xscale("log")
        ax.set_xlabel("ms/step (building scene, median of 5)")
        ax.set_title(label)
        ax.legend(fontsize=7)
    fig.suptitle(f"taichi-snow speed/accuracy trade - {out['machine']}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
