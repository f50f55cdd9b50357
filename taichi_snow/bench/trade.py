"""`taichi-snow bench trade`: what each knob costs and what it buys.

Every point (presets.POINTS) is a configuration (integrator, substeps, air spacing over the same 52x32x52 m
domain, precision, reaction, the conventional foil, or the grid air's cell and advection). For each we
measure the errors and the cost (median ms/step of the building scene). Definitions are in docs/metrics.md.

The lee reference (presets.REFERENCE) is the finest grid run, a fluid solution: a point's lee errors say how
far its time-mean lee, of the snow and of the air, is from the fluid's. `reference_check` measures how
converged that reference is (the same run on another seed, and the next coarser grid).
"""
import math
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from .. import data, metrics, runtime
from ..presets import POINTS, REFERENCE, air_model, configure
from ..scene import Scene
from ..simulation import Simulation
from .lee import lee_air_field, lee_field, lee_slice, plot_slice, relative_error
from .timing import machine, time_steps, write_outputs

UNIFORM = {"name": "uniform", "seed": 4, "air": {"viscosity": 2.0}, "snow": {"reaction": 0.0},
           "wind": [{"type": "global", "velocity": [3.0, 0, 0], "relax": 0.5, "fraction": 1.0}]}
SLICE_POINTS = ("seed", "stable_2m", "grid_2m_mc", REFERENCE.id)   # the points whose slice is kept (figure)
CHECK_SEED = 1                      # reference_check: the reference on another seed
# Warm-up before sampling, simulated seconds. The calm sky starts full of snow at rest, which is at its
# fall speed within 1/k = 0.1 s; the uniform wind spins the air up at rate fraction/relax = 2/s (e^-6 in
# 3 s); the building's wind at 0.2/s, so its lee needs two time constants.
WARM_CALM_S, WARM_UNIFORM_S, WARM_BUILDING_S = 2.0, 3.0, 10.0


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


def sample(sim, warm_steps, n, every):
    sim.step(warm_steps)
    out = []
    for _ in range(n):
        sim.step(every)
        out.append(sim.snapshot())
    return out


def measure(knobs, seconds=20.0, say=print, keep_slice=False, building_only=False, halves=False):
    """One point's errors and cost: still-air fall (calm), drift in a uniform wind, and the
    building scene's lee and cost; `building_only` skips the first two; `halves` keeps the lee
    fields of the first and second half of the samples apart too."""
    prec = knobs.get("precision", "f32")
    bld = configure(Scene.load(data.scene_path("building")), knobs)
    spd = int(round(1.0 / bld.time.dt))                     # steps per second
    n, every = max(2, int(seconds * spd / 6)), 6
    t0 = time.perf_counter()
    out = {} if building_only else still_and_drift(knobs, prec, spd, n, every)
    sim = Simulation(bld, precision=prec)
    compile_s, ms, runs = time_steps(sim)
    snaps = sample(sim, int(WARM_BUILDING_S * spd), n, every)
    box = bld.buildings[0].box
    out.update({
        "lee_ratio": float(metrics.lee_ratio(snaps, box)), "lee_field": lee_field(snaps, box).tolist(),
        "ms_per_step": float(ms), "ms_runs": runs, "compile_s": float(compile_s),
        "air_particles": int(sim.layout.n_free) if sim.air is not None else 0,
    })
    if bld.air.model != "none":
        out["lee_air_field"] = lee_air_field(snaps, box).tolist()
    if halves:       # the sampling noise: the two halves' lee fields
        h = len(snaps) // 2
        out["lee_halves"] = [lee_field(snaps[:h], box).tolist(), lee_field(snaps[h:], box).tolist()]
        if bld.air.model != "none":
            out["lee_air_halves"] = [lee_air_field(snaps[:h], box).tolist(), lee_air_field(snaps[h:], box).tolist()]
    if keep_slice:
        out["lee_slice"] = np.round(lee_slice(snaps, box, bld.domain.size), 4).tolist()
    st = sim.stats()
    out["substeps_mean"] = float(st["substeps_mean"])
    out.update({k: st[k] for k in ("grid_cells", "divergence_max", "pressure_iterations") if k in st})
    sim.close()
    out["wall_s"] = time.perf_counter() - t0
    return out


def still_and_drift(knobs, prec, spd, n, every):
    """The still-air fall speed error (calm) and the drift error in a uniform wind, and the air's density CV."""
    calm = configure(Scene.load(data.scene_path("calm")), knobs)
    uni = configure(Scene.from_dict(UNIFORM), knobs)
    sim = Simulation(calm, precision=prec)
    snaps = sample(sim, int(WARM_CALM_S * spd), n // 2, every)
    ny = calm.domain.size[1]
    fall = np.mean([metrics.fall_speed(s, 0.25 * ny, 0.75 * ny) for s in snaps])
    sim.close()
    sim = Simulation(uni, precision=prec)
    snaps = sample(sim, int(WARM_UNIFORM_S * spd), n // 2, every)
    mids = [(s["snow_pos"][:, 1] > 0.25 * ny) & (s["snow_pos"][:, 1] < 0.75 * ny) for s in snaps]
    snow_vx = np.mean([s["snow_vel"][m, 0].mean() for s, m in zip(snaps, mids)])
    cv = density_cv(snaps[-1], uni) if uni.air.model == "particles" else float("nan")
    if uni.air.model == "none":
        air_vx = 3.0       # the foil has no air: it should drift with the wind it never sees
    else:
        air_vx = np.mean([metrics.free_air(s)[1][:, 0].mean() for s in snaps])
    sim.close()
    return {"fall_speed": float(fall), "fall_error": float(abs(fall - calm.snow.fall_speed) / calm.snow.fall_speed),
            "drift_error": float(abs(snow_vx - air_vx) / abs(air_vx)), "density_cv": cv}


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


def _errors(r, ref):
    r["lee_error"] = relative_error(r["lee_field"], ref["lee_field"])
    r["lee_air_error"] = (relative_error(r["lee_air_field"], ref["lee_air_field"])
                          if "lee_air_field" in r else float("nan"))


def reference_check(ref, seconds=20.0, say=print, runs=()):
    """How converged the reference is. Always: its two halves' lee fields against each other, over the
    reference's norm (the sampling noise; the full mean's is about half that). `runs` may add
    "other_seed" (the same run on another seed) and "twice_finer" (cells half the size), each one
    more reference-sized run; the next coarser grid is a point of the table (grid_2m_mc)."""
    def apart(halves, full):
        return float(np.linalg.norm(np.subtract(*halves)) / np.linalg.norm(full))
    out = {"halves": {"lee_error": apart(ref["lee_halves"], ref["lee_field"]),
                      "lee_air_error": apart(ref["lee_air_halves"], ref["lee_air_field"])}}
    knobs = {"other_seed": dict(REFERENCE.knobs, seed=CHECK_SEED),
             "twice_finer": dict(REFERENCE.knobs, cell=0.5 * REFERENCE.knobs["cell"])}
    for name in runs:
        say(f"trade: reference check, {name} ...")
        r = measure(knobs[name], seconds, building_only=True)
        _errors(r, ref)
        out[name] = {"knobs": knobs[name], "lee_error": r["lee_error"], "lee_air_error": r["lee_air_error"],
                     "ms_per_step": r["ms_per_step"], "wall_s": r["wall_s"]}
        say(f"  lee error {r['lee_error']:.3f}, air lee error {r['lee_air_error']:.3f} ({r['wall_s']:.0f} s)")
    return out


def run(json_path=None, plot_path=None, md_path=None, seconds=20.0, say=print, check_runs=(), slice_path=None):
    """Measure every point; the lee slice figure goes to slice_path (default: lee_slice.png beside the plot).
    The reference is measured on the building scene only (its lee is what the others are held to)."""
    results = {}
    order = POINTS + [REFERENCE]
    for pt in sorted(order, key=lambda p: p.knobs.get("precision", "f32")):   # f32 first: one re-init
        say(f"trade: {pt.label} ...")
        r = {"id": pt.id, "name": pt.label, "knobs": dict(pt.knobs)}
        is_ref = pt is REFERENCE
        r.update(measure(pt.knobs, seconds, keep_slice=pt.id in SLICE_POINTS, building_only=is_ref, halves=is_ref))
        results[pt.id] = r
        say(f"  {r['ms_per_step']:.2f} ms/step, fall {r.get('fall_error', math.nan):.3f}, drift "
            f"{r.get('drift_error', math.nan):.3f}, cv {r.get('density_cv', math.nan):.3f}, lee ratio "
            f"{r['lee_ratio']:.2f} ({r['wall_s']:.0f} s)")
    results = [results[p.id] for p in order]       # the table in the points' order
    ref = results[-1]
    for r in results:
        _errors(r, ref)
    pts = [r for r in results if r is not ref]
    for key, flag in (("lee_error", "pareto"), ("lee_air_error", "pareto_air")):
        for i in pareto(pts, key):
            pts[i][flag] = True
    runtime.ensure("cpu", "f32")
    out = {"machine": machine(), "seconds_sampled": seconds, "reference": REFERENCE.id, "points": results}
    out["reference_check"] = reference_check(ref, seconds, say, check_runs)
    table = write_outputs(out, markdown(out), json_path, md_path, plot_path, plot)
    if slice_path is None and plot_path:
        slice_path = Path(plot_path).parent / "lee_slice.png"
    if slice_path:
        plot_slice(out, slice_path)
    return out, table


def _f(x, fmt=".3f"):
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def markdown(out):
    ref = next(r for r in out["points"] if r["id"] == out["reference"])
    L = [f"Machine: {out['machine']}", "",
         f"Lee errors are against the reference, {ref['name']} (a fluid solution): the time-mean velocity of the "
         "snow (lee err) and of the air (air lee err) on a 4x3x4 grid just behind the block, "
         f"{out['seconds_sampled']:g} s sampled per scene (the building's after {WARM_BUILDING_S:g} s of warm-up, "
         f"calm's after {WARM_CALM_S:g} s, the uniform wind's after {WARM_UNIFORM_S:g} s).", "",
         "| point | ms/step | compile s | fall err | drift err | density CV | lee ratio | lee err vs ref | front "
         "| air lee err vs ref | air front |",
         "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in out["points"]:
        L.append(f"| {r['name']} | {r['ms_per_step']:.2f} | {r['compile_s']:.1f} | {_f(r.get('fall_error'))} | "
                 f"{_f(r.get('drift_error'))} | {_f(r.get('density_cv'))} | {r['lee_ratio']:.2f} | "
                 f"{r['lee_error']:.3f} | {'yes' if r.get('pareto') else ''} | {_f(r.get('lee_air_error'))} | "
                 f"{'yes' if r.get('pareto_air') else ''} |")
    grid = [r for r in out["points"] if "grid_cells" in r]
    if grid:
        L += ["", "| grid point | cells | substeps per step | pressure iterations per solve | max div after projection, 1/s |",
              "|---|---|---|---|---|"]
        L += [f"| {r['name']} | {'x'.join(str(n) for n in r['grid_cells'])} | {r['substeps_mean']:.2f} | "
              f"{r['pressure_iterations']:.1f} | {r['divergence_max']:.2e} |" for r in grid]
    chk = out.get("reference_check")
    if chk:
        L += ["", "The reference's convergence (lee errors against it):", ""]
        what = {"halves": "its first half of the samples against its second (sampling noise; the full mean's is "
                          "about half)", "other_seed": "the same run, another seed (sampling noise)",
                "twice_finer": "the same scheme on cells half the size"}
        L += [f"- {what.get(k, k)}: lee err {c['lee_error']:.3f}, air lee err {c['lee_air_error']:.3f}"
              for k, c in chk.items()]
    return "\n".join(L) + "\n"


def plot(out, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    pts = [r for r in out["points"] if r["id"] != out["reference"]]
    panels = (("lee_error", "snow lee error vs the grid reference"), ("lee_air_error", "air lee error vs the grid reference"),
              ("fall_error", "still-air fall speed error"), ("drift_error", "drift error in uniform wind"),
              ("density_cv", "air density CV"))
    fig, axes = plt.subplots(1, len(panels), figsize=(22, 4.6))
    for ax, (key, label) in zip(axes, panels):
        for model, colour in (("particles", "tab:blue"), ("grid", "tab:orange"), ("none", "tab:gray")):
            sel = [r for r in pts if air_model(r["knobs"]) == model and math.isfinite(r.get(key, math.nan))]
            ax.scatter([r["ms_per_step"] for r in sel], [r[key] for r in sel], c=colour, label=f"{model} air")
        ok = [r for r in pts if math.isfinite(r.get(key, math.nan))]
        front = sorted((ok[i] for i in pareto(ok, key)), key=lambda r: r["ms_per_step"])
        ax.plot([r["ms_per_step"] for r in front], [r[key] for r in front], "r--", label="Pareto front")
        for r in ok:
            ax.annotate(r["name"], (r["ms_per_step"], r[key]), fontsize=6, xytext=(3, 3), textcoords="offset points")
        ax.set_xscale("log")
        ax.set_xlabel("ms/step (building scene, median of 5)")
        ax.set_title(label)
        ax.legend(fontsize=7)
    fig.suptitle(f"taichi-snow speed/accuracy trade - {out['machine']}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
