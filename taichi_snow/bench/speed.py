"""`taichi-snow bench speed`: phases, sizes, scaling, peers, memory and rendering, in one process.

Every number is a median of at least 5 repeats after warm-up; compilation is reported apart.
"""
import itertools
import os
import resource
import statistics
import time

import numpy as np
import taichi as ti

from .. import data, reference, runtime
from ..render import Camera, RenderOptions
from ..scene import Scene
from ..simulation import Simulation
from ..snow import SORT_EVERY
from ..particles.weights import w1
from . import roofline
from .timing import machine, round_robin, time_steps, write_outputs

# Timed after 10 s of simulated time. The air starts on a lattice with one particle per snow cell,
# where the neighbour loops' branches are predictable; once it has left the lattice they are not,
# and the loops run up to 1.5x slower. A user's run lives in that later state.
WARM_STEPS = 240
# The grid rows: name, snow cells (the grid is one cell per snow cell: air.cell is
# the spacing), flakes, the target in steps/s on the 2-core CPU (None: reported only).
GRID_SIZES = [("grid 13x8x13 + 1000 (seed-sized)", (13, 8, 13), 1000, 1500.0),
              ("grid 64x16x64 + 1M", (64, 16, 64), 1_000_000, 30.0),
              ("grid 64x32x64 + 1M", (64, 32, 64), 1_000_000, 20.0),
              ("grid 128x32x128 + 1M (NTNU)", (128, 32, 128), 1_000_000, 8.0)]
GRID_QUICK = [GRID_SIZES[0], ("grid 32x8x32 + 100k", (32, 8, 32), 100_000, None)]
GRID_GPU = [("grid 256x64x256 + 10M", (256, 64, 256), 10_000_000, None)]
GRID_SNOW_NS_TARGET = 15.0       # ns per flake in the snow phase on a grid, at 1M flakes
GRID_WARM_STEPS = 24             # 1 s: the wind has started the grid's flow and the pressure's warm start
BIG_STEPS, BIG_PROFILE_STEPS = 4, 2   # the large grid rows (seconds per step on this CPU): steps per repeat (3)


def sized(cells, snow):
    base = Scene.load(data.scene_path("building"))
    d = base.domain
    f = np.array(cells) / np.array(d.cells)
    box = base.buildings[0].box
    lo, hi = box.min * [f[0], 1, f[2]], box.max * [f[0], 1, f[2]]
    # the snowfall's own mass shared by the flakes (snowfall.py), not the seed's alpha_b per flake,
    # which makes a million flakes 600 kg of snow in each m^3 of air and drives the air to 28 m/s
    sc = base.replace(**{"domain.cells": tuple(cells), "snow.count": int(snow), "snow.reaction": None})
    sc.buildings[0].box.min, sc.buildings[0].box.max = lo, hi      # the block keeps its place in the domain
    return sc


def grid_sized(cells, snow, advection="semi-lagrangian"):
    """`sized` on grid air: one grid cell per snow cell (air.cell = the spacing)."""
    return sized(cells, snow).replace(**{"air.model": "grid", "air.advection": advection})


# The snow cover's share of the step (the target: at most 10 %): the building scene with its wind,
# without and with a cover with erosion, timed round-robin in one run, at the seed's size (particle air)
# and at 1M flakes on the grid air
COVER = {"cell": 1.0, "accelerate": 60.0, "erosion": {"threshold": 5.0}}
COVER_SIZES = [("paper + cover (particle air)", (13, 8, 13), 1000, "particles"),
               ("64x16x64 + 1M + cover (grid air)", (64, 16, 64), 1_000_000, "grid")]


# Pairs of one scene timed round-robin in one run: the grid against the particle air (target >= 4x),
# periodic sides against walls on the grid (target <= 1.2x), and on the grid the boundary-layer wind
# with its eddies, rough walls and flow-rate hold against the scene's own target wind (target <= 1.25x)
def _models(cells, snow, side):
    return sized(cells, snow).replace(**{"air.model": side})


def _sides(cells, snow, side):
    return grid_sized(cells, snow).replace(**{"domain.sides": side})


def _winds(cells, snow, side):
    """The building scene on the grid, with its target wind, or a boundary layer of its speed at
    10 m over snow (z0 2e-4 m) along the same direction: the eddies (the mixing length), the rough
    walls and the flow rate's hold on, and the flakes' random walk."""
    sc = grid_sized(cells, snow)
    if side == "target":
        return sc
    d = sc.to_dict()
    v = np.asarray(d["wind"][0]["velocity"], float)
    d["wind"] = [{"type": "boundary_layer", "speed": float(np.linalg.norm(v)), "height": 10.0,
                  "roughness": 2e-4, "direction": (v / np.linalg.norm(v)).tolist()}]
    return Scene.from_dict(d)


PAIRS = [("grid against particle air", "particles", "grid", _models, 4.0, ">="),
         ("periodic against walls (grid)", "walls", "periodic", _sides, 1.2, "<="),
         ("boundary layer and eddies against the target wind (grid)", "target", "boundary_layer", _winds,
          1.25, "<=")]
PAIR_SIZE, PAIR_QUICK = ((64, 32, 64), 1_000_000), ((32, 8, 32), 100_000)
PAIR_REPEATS = 11               # the pairs' repeats (3 with --quick): the shared host's noise is ~10 % a repeat


def pair_rows(size, arch="cpu", warm=24, repeats=5, steps=4, say=print, names=None):
    """Per pair (those of `names`, or all): each side's median ms/step, timed alternately in one
    process, and their ratio (">=": the first side's time over the second's, the speed-up; "<=": the
    second's over the first's, the slow-down)."""
    cells, snow = size
    rows = []
    for name, a, b, build, target, sense in PAIRS:
        if names is not None and name not in names:
            continue
        sims = [Simulation(arch=arch, scene=build(cells, snow, side)) for side in (a, b)]
        ms, _ = round_robin(sims, steps, repeats, warm)
        for s in sims:
            s.close()
        ratio = ms[0] / ms[1] if sense == ">=" else ms[1] / ms[0]
        hit = ratio >= target if sense == ">=" else ratio <= target
        rows.append({"pair": name, "size": f"{'x'.join(map(str, cells))} + {snow}", "sides": [a, b],
                     "ms": ms, "ratio": ratio, "target": f"{sense} {target:g}", "hit": bool(hit)})
        say(f"pair: {name}: {a} {ms[0]:.1f} ms, {b} {ms[1]:.1f} ms: {ratio:.2f}x (target {sense} {target:g})")
    return rows


def cover_rows(sizes, arch="cpu", warm=24, repeats=11, say=print):
    """Per size: ms/step without and with the cover (median of `repeats`, round-robin) and its share."""
    from ..scene.model import CoverCfg, ErosionCfg
    rows = []
    for name, cells, snow, model in sizes:
        bare = sized(cells, snow)
        if model == "grid":
            bare = bare.replace(**{"air.model": "grid"})
        covered = bare.replace(cover=CoverCfg(cell=COVER["cell"], accelerate=COVER["accelerate"],
                                              erosion=ErosionCfg(threshold=COVER["erosion"]["threshold"])))
        sims = [Simulation(arch=arch, scene=bare), Simulation(arch=arch, scene=covered)]
        steps = 8 * SORT_EVERY if snow <= 1000 else 8
        (without, with_cover), _ = round_robin(sims, steps, repeats, warm)
        ph = phases(sims[1], steps=4)
        row = {"size": name, "ms_without": without, "ms_with": with_cover,
               "share": 1.0 - without / with_cover, "cover_phase_ms": ph.get("cover", 0.0)}
        for s in sims:
            s.close()
        say(f"cover: {name}: {without:.2f} -> {with_cover:.2f} ms/step, the cover's share {100 * row['share']:.0f} %")
        rows.append(row)
    return rows


def load_note() -> str:
    """The machine's load while measuring (the 1, 5 and 15 min load averages over its cores)."""
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.1f} / {five:.1f} / {fifteen:.1f} on {os.cpu_count()} cores"


def rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


@ti.data_oriented
class BruteForce:
    """The O(N^2) repulsion pass (2.8) with no grid: the peer the binning beats."""

    def __init__(self, sim):
        self.air = sim.air

    @ti.kernel
    def repulsion(self, dt: float):
        a = self.air
        for i in range(a.n_free):
            acc = ti.Vector([0.0, 0.0, 0.0])
            for j in range(a.count):
                if j != i:
                    d = a.bins.min_image(a.pos[j] - a.pos[i])
                    r = d.norm()
                    if r <= a.re:
                        acc += -a.alpha[None] * d * w1(r, a.re)
            a.du[i] = dt * acc


@ti.kernel
def _empty():
    pass


@ti.kernel
def _loop(x: ti.template(), serialize: ti.template()):
    ti.loop_config(serialize=serialize)
    for i in range(x.shape[0]):
        x[i] += 1.0


def launch_costs(items=1352, calls=300):
    """Microseconds per call: an empty kernel, and a loop over `items` run in parallel or serially
    (why small loops run serially: runtime.serial)."""
    x = ti.field(float, items)
    out = {}
    for name, fn in (("empty_kernel_us", _empty), ("parallel_loop_us", lambda: _loop(x, False)),
                     ("serial_loop_us", lambda: _loop(x, True))):
        out[name] = 1000 * median_ms(lambda: [fn() for _ in range(calls)], repeats=5) / calls
    return out


def median_ms(fn, repeats=5):
    fn()
    ti.sync()
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ti.sync()
        runs.append(1000 * (time.perf_counter() - t0))
    return statistics.median(runs)


def phases(sim, steps=10, repeats=5):
    out = []
    for _ in range(repeats):
        sim.profile = {}
        sim.step(steps)
        out.append({k: 1000 * v / steps for k, v in sim.profile.items()})
    sim.profile = None
    return {k: statistics.median(o.get(k, 0.0) for o in out) for k in sorted(set().union(*out))}


def grid_phases(sim, steps):
    """phases(), with the grid's host phase (the pressure solve) charged apart as `pressure`."""
    table = sim.phases
    sim.phases = [p._replace(cost="pressure") if p.host else p for p in table]
    try:
        return phases(sim, steps=steps)
    finally:
        sim.phases = table


def grid_rows(sizes, arch="cpu", warm=GRID_WARM_STEPS, say=print):
    """ms/step, steps/s against the target, the phases (pressure apart), the pressure solve's ms
    and iterations per solve, and the snow phase per flake, for each grid size."""
    rows = []
    for name, cells, snow, target in sizes:
        sim = Simulation(arch=arch, scene=grid_sized(cells, snow))
        small = snow <= 1000
        steps, repeats, prof = (13 * SORT_EVERY, 5, SORT_EVERY) if small else (BIG_STEPS, 3, BIG_PROFILE_STEPS)
        compile_s, ms, runs = time_steps(sim, steps=steps, repeats=repeats, warmup=warm)
        subs0 = sim.substeps_taken
        ph = grid_phases(sim, steps=prof)
        st = sim.stats()
        subs = (sim.substeps_taken - subs0) / (5 * prof)
        row = {"size": name, "grid_cells": st["grid_cells"], "snow": snow, "ms_per_step": ms,
               "steps_per_s": 1000 / ms, "target_steps_per_s": target,
               "hit": None if target is None else bool(1000 / ms >= target), "compile_s": compile_s,
               "phases_ms": ph, "substeps_per_step": subs,
               "pressure_ms_per_solve": ph.get("pressure", 0.0) / max(subs, 1e-9),
               "pressure_iterations": st["pressure_iterations"], "divergence_max": st["divergence_max"],
               "snow_ns_per_flake": 1e6 * ph.get("snow", 0.0) / snow, "peak_rss_mb": rss_mb(), "load": load_note(),
               "roofline": roofline.rows(ph, st["grid_cells"], snow, st["pressure_iterations"], subs,
                                         word=8 if sim.precision == "f64" else 4)}
        sim.close()
        say(f"speed: {name}: {ms:.2f} ms/step ({1000 / ms:.0f} steps/s, target {target}), pressure "
            f"{row['pressure_ms_per_solve']:.2f} ms/solve, {row['pressure_iterations']:.1f} its, phases "
            + ", ".join(f"{k} {v:.2f}" for k, v in ph.items()))
        rows.append(row)
    return rows


def grid_only(json_path=None, md_path=None, base_json=None, quick=False, arch="cpu", say=print):
    """The grid rows alone, merged into an earlier full run's results (base_json) when given:
    the particle rows are then that run's, on the machine and load it names."""
    import json
    out = json.loads(open(base_json).read()) if base_json else {"machine": machine(), "arch": arch}
    sizes = (GRID_QUICK if quick else GRID_SIZES) + (GRID_GPU if arch != "cpu" and not quick else [])
    runtime.ensure(arch)
    out["grid_sizes"] = grid_rows(sizes, arch, say=say)
    out["grid_machine"] = f"{machine(runtime.current_arch_name())}, {load_note()}"
    out["grid_warm_steps"] = GRID_WARM_STEPS
    return out, write_outputs(out, markdown(out), json_path, md_path)


def cover_only(json_path=None, md_path=None, base_json=None, arch="cpu", say=print):
    """The cover rows alone, merged into an earlier full run's results (base_json) when given."""
    import json
    out = json.loads(open(base_json).read()) if base_json else {"machine": machine(), "arch": arch}
    runtime.ensure(arch)
    out["cover"] = cover_rows(COVER_SIZES, arch, say=say)
    out["cover_machine"] = f"{machine(runtime.current_arch_name())}, {load_note()}"
    return out, write_outputs(out, markdown(out), json_path, md_path)


def pairs_only(json_path=None, md_path=None, base_json=None, quick=False, arch="cpu", say=print, names=None):
    """The pairs alone (those of `names`, or all), each row with its machine, put in place of an earlier
    run's rows of the same names (base_json) when given; the other rows stay as that run measured them."""
    import json
    from pathlib import Path
    out = json.loads(Path(base_json).read_text()) if base_json else {"machine": machine(), "arch": arch}
    runtime.ensure(arch)
    rows = pair_rows(PAIR_QUICK if quick else PAIR_SIZE, arch, repeats=3 if quick else PAIR_REPEATS, say=say, names=names)
    note = f"{machine(runtime.current_arch_name())}, {load_note()}"
    kept = {r["pair"]: r for r in out.get("pairs", [])}
    kept.update({r["pair"]: dict(r, machine=note) for r in rows})
    out["pairs"] = [kept[p[0]] for p in PAIRS if p[0] in kept]
    return out, write_outputs(out, markdown(out), json_path, md_path)


def run(json_path=None, plot_path=None, md_path=None, quick=False, arch="cpu", say=print):
    sizes = [("paper", (13, 8, 13), 1000), ("32x16x32 + 100k", (32, 16, 32), 100_000)]
    warm = 24 if quick else WARM_STEPS
    if not quick:
        sizes += [("64x32x64 + 100k", (64, 32, 64), 100_000), ("64x32x64 + 300k", (64, 32, 64), 300_000),
                  ("64x32x64 + 1M", (64, 32, 64), 1_000_000)]
        if arch != "cpu":
            sizes += [("64x32x64 + 10M", (64, 32, 64), 10_000_000)]
    runtime.ensure(arch)
    launch = launch_costs()
    say("launch: " + ", ".join(f"{k} {v:.1f}" for k, v in launch.items()))
    rows = []
    for name, cells, snow in sizes:
        sim = Simulation(arch=arch, scene=sized(cells, snow))
        # whole sort periods, so that every repeat holds the same share of sorting
        steps = 13 * SORT_EVERY if snow <= 1000 else SORT_EVERY
        compile_s, ms, runs = time_steps(sim, steps=steps, repeats=5, warmup=warm)
        ph = phases(sim, steps=SORT_EVERY)
        row = {"size": name, "air": int(len(sim.layout.air_pos)), "snow": snow, "ms_per_step": ms,
               "steps_per_s": 1000 / ms, "compile_s": compile_s, "phases_ms": ph, "peak_rss_mb": rss_mb()}
        sim.close()
        say(f"speed: {name}: {ms:.2f} ms/step ({1000 / ms:.0f} steps/s), phases "
            + ", ".join(f"{k} {v:.2f}" for k, v in ph.items()))
        rows.append(row)
    # scaling: cost per flake from 10k to 1M over the 131k-air (or, quick, 16k-air) lattice
    cells = (32, 16, 32) if quick else (64, 32, 64)
    counts = [10_000, 100_000] if quick else [10_000, 30_000, 100_000, 300_000, 1_000_000]
    scaling, rss, peer = [], [], None
    for n in counts:
        sim = Simulation(arch=arch, scene=sized(cells, n))
        sim.step(warm)
        ph = phases(sim, steps=4)
        per = 1e6 * ph.get("snow", 0.0) / n          # ns per flake in the snow phase
        scaling.append({"snow": n, "snow_phase_ms": ph.get("snow", 0.0), "ns_per_flake": per,
                        "reaction_ms": ph.get("reaction", 0.0)})
        rss.append(rss_mb())
        if n == 100_000:
            peer = sim                               # the peers' scene: kept for them
        else:
            sim.close()
        say(f"scaling: {n} flakes: snow phase {ph.get('snow', 0.0):.2f} ms = {per:.1f} ns/flake")
    bytes_per_flake = (rss[-1] - rss[0]) * 2 ** 20 / (counts[-1] - counts[0])
    # peers at 131k air + 100k snow (16k air in quick mode): the scaling's Simulation of that size
    sim = peer
    ours = median_ms(lambda: sim.step(1))
    snap = sim.snapshot()
    numpy_ms = median_ms(lambda: reference.paper_step(sim.scene, sim.layout, snap, sim.t), repeats=5)
    peers = {"size": f"{cells} air + 100k snow", "taichi_ms": ours, "numpy_scipy_ms": numpy_ms,
             "speedup_vs_numpy": numpy_ms / ours}
    say(f"peers: taichi {ours:.1f} ms, numpy/scipy {numpy_ms:.1f} ms ({numpy_ms / ours:.0f}x)")
    brute = []
    for c in [(13, 8, 13), (20, 12, 20)] + ([] if quick else [(26, 16, 26)]):
        s2 = Simulation(arch=arch, scene=sized(c, 1000))
        s2.step(warm)
        bf = BruteForce(s2)
        grid_ms = median_ms(lambda: (s2.run_phase("bin r*"), s2.run_phase("repulsion")))
        bf_ms = median_ms(lambda: bf.repulsion(s2.dt))
        brute.append({"air": int(len(s2.layout.air_pos)), "grid_ms": grid_ms, "brute_ms": bf_ms})
        s2.close()
        say(f"brute force: {len(s2.layout.air_pos)} air: grid {grid_ms:.2f} ms vs O(N^2) {bf_ms:.2f} ms")
    # rendering: a headless canvas frame at 1280x720
    from ..render.canvas import CanvasRenderer
    render = []
    for n in (100_000, 1_000_000) if not quick else (100_000,):
        s3 = peer if n == 100_000 else Simulation(arch=arch, scene=sized(cells, n))   # the peers' scene: theirs
        s3.step(2)
        cr = CanvasRenderer(s3, 1280, 720)
        cam = Camera.for_scene(s3.scene)
        cam.position = np.asarray(s3.scene.domain.size) * [1.5, 1.2, 2.1]
        cam.lookat = np.asarray(s3.scene.domain.size) * [0.5, 0.35, 0.5]
        ms = median_ms(lambda: cr.render(cam, RenderOptions()))       # the background is kept
        other = Camera.for_scene(s3.scene)
        other.position, other.lookat = cam.position * [1.02, 1.0, 1.0], cam.lookat
        frames = itertools.cycle([other, cam])          # a new camera every frame: redrawn
        moving = median_ms(lambda: cr.render(next(frames), RenderOptions()))
        render.append({"snow": n, "canvas_ms": ms, "canvas_moving_camera_ms": moving})
        if s3 is not peer:
            s3.close()
        say(f"render: canvas 1280x720, {n} flakes: {ms:.1f} ms (camera moving: {moving:.1f} ms)")
    gsizes = (GRID_QUICK if quick else GRID_SIZES) + (GRID_GPU if arch != "cpu" and not quick else [])
    grid = grid_rows(gsizes, arch, warm=min(warm, GRID_WARM_STEPS), say=say)
    cover = cover_rows(COVER_SIZES[:1] if quick else COVER_SIZES, arch, say=say)
    pairs = pair_rows(PAIR_QUICK if quick else PAIR_SIZE, arch, warm=min(warm, GRID_WARM_STEPS),
                      repeats=3 if quick else PAIR_REPEATS, say=say)
    out = {"machine": machine(sim.arch), "arch": sim.arch, "warm_steps": warm, "launch": launch, "sizes": rows, "scaling": scaling,
           "bytes_per_flake_rss": bytes_per_flake, "peers": peers, "brute_force": brute, "render": render,
           "grid_sizes": grid, "grid_machine": f"{machine(sim.arch)}, {load_note()}",
           "grid_warm_steps": min(warm, GRID_WARM_STEPS), "cover": cover, "pairs": pairs}
    return out, write_outputs(out, markdown(out), json_path, md_path, plot_path, plot)


def markdown(out):
    L = [f"Machine: {out['machine']}, Taichi arch {out['arch']}", "",
         f"Timed after {out['warm_steps']} steps of warm-up ({WARM_STEPS} = 10 s: the air has left its "
         "starting lattice).",
         "ms/step is the fused step (one kernel per substep). The phase columns come from a profiling run",
         "that launches each phase alone and waits for it, so they add up to more than ms/step. snow is the",
         "drag pass, which also sums the reaction; reaction is applying those sums; sort is the counting",
         "sort of the flakes every 16 steps, per step.", "",
         "| size | air | snow | ms/step | steps/s | compile s | binning | air | snow | reaction | sort | peak RSS MB |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in out["sizes"]:
        p = r["phases_ms"]
        L.append(f"| {r['size']} | {r['air']} | {r['snow']} | {r['ms_per_step']:.2f} | {r['steps_per_s']:.0f} | "
                 f"{r['compile_s']:.1f} | {p.get('binning', 0):.2f} | {p.get('air', 0):.2f} | "
                 f"{p.get('snow', 0):.2f} | {p.get('reaction', 0):.2f} | {p.get('sort', 0):.2f} | "
                 f"{r['peak_rss_mb']:.0f} |")
    la = out["launch"]
    L += ["", f"Launch, per call with 1352 items: an empty kernel {la['empty_kernel_us']:.0f} us, a parallel loop "
          f"{la['parallel_loop_us']:.0f} us, the same loop serial {la['serial_loop_us']:.0f} us."]
    L += ["", "| flakes | snow phase ms | ns/flake |", "|---|---|---|"]
    L += [f"| {s['snow']} | {s['snow_phase_ms']:.2f} | {s['ns_per_flake']:.1f} |" for s in out["scaling"]]
    p = out["peers"]
    L += ["", f"Peers at {p['size']}: Taichi {p['taichi_ms']:.1f} ms/step, NumPy+SciPy reference "
          f"{p['numpy_scipy_ms']:.0f} ms/step: {p['speedup_vs_numpy']:.0f}x.", "",
          "| air particles | grid repulsion ms | O(N^2) repulsion ms |", "|---|---|---|"]
    L += [f"| {b['air']} | {b['grid_ms']:.2f} | {b['brute_ms']:.2f} |" for b in out["brute_force"]]
    L += ["", f"Memory: {out['bytes_per_flake_rss']:.0f} bytes per extra flake (peak RSS growth)."]
    L += [f"Canvas 1280x720, {r['snow']} flakes: {r['canvas_ms']:.1f} ms with a still camera (the background "
          f"is kept), {r['canvas_moving_camera_ms']:.1f} ms with the camera moving every frame" for r in out["render"]]
    if out.get("grid_sizes"):
        L += grid_markdown(out)
    if out.get("pairs"):
        L += ["", "## Pairs: one scene two ways, timed round-robin in one run (the median of the repeats, 4 steps each: "
              "5 before the boundary layer's pair, 11 since)", "",
              "| pair | scene | first | ms/step | second | ms/step | ratio | target | hit |", "|---|---|---|---|---|---|---|---|---|"]
        L += [f"| {r['pair']} | {r['size']} | {r['sides'][0]} | {r['ms'][0]:.1f} | {r['sides'][1]} | {r['ms'][1]:.1f} | "
              f"{r['ratio']:.2f}x | {r['target']} | {'yes' if r['hit'] else 'no'} |" for r in out["pairs"]]
        machines = [f"- {r['pair']}: measured on {r['machine']}." for r in out["pairs"] if r.get("machine")]
        L += [""] + machines if machines else []
    if out.get("cover"):
        L += ["", "## The snow cover's share (a cover with erosion on the building scene; target at most 10 %)", "",
              f"Machine: {out.get('cover_machine', out['machine'])}. Each pair timed round-robin in one run "
              "(median of 11), after 24 steps of warm-up.", "",
              "| size | ms/step without | with the cover | the cover's share | cover phase ms (profiled) |",
              "|---|---|---|---|---|"]
        L += [f"| {r['size']} | {r['ms_without']:.2f} | {r['ms_with']:.2f} | {100 * r['share']:.0f} % | "
              f"{r['cover_phase_ms']:.2f} |" for r in out["cover"]]
    return "\n".join(L) + "\n"


def grid_markdown(out):
    """The grid rows: their targets, hit or missed, and the phases that cost."""
    L = ["", "## Grid air (`air.model: grid`, one cell per snow cell, semi-Lagrangian)", "",
         f"Machine: {out['grid_machine']}. Timed after {out['grid_warm_steps']} steps of warm-up, the median of "
         f"5 repeats of {13 * SORT_EVERY} steps (seed-sized) or 3 of {BIG_STEPS} (the rest). The phases "
         "come from the profiling run (each phase alone); pressure is the projection (the host phase), "
         "air the grid's other phases (forcing, advection, solids).", "",
         "| size | grid | snow | ms/step | steps/s | target | hit | air | pressure | snow | reaction | sort "
         "| pressure ms/solve | iterations/solve | substeps/step | snow ns/flake | max div 1/s |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in out["grid_sizes"]:
        p, t = r["phases_ms"], r["target_steps_per_s"]
        L.append(f"| {r['size']} | {'x'.join(str(n) for n in r['grid_cells'])} | {r['snow']} | "
                 f"{r['ms_per_step']:.2f} | {r['steps_per_s']:.0f} | {'-' if t is None else f'>= {t:g}'} | "
                 f"{'-' if r['hit'] is None else ('yes' if r['hit'] else 'no')} | {p.get('air', 0):.2f} | "
                 f"{p.get('pressure', 0):.2f} | {p.get('snow', 0):.2f} | {p.get('reaction', 0):.2f} | "
                 f"{p.get('sort', 0):.2f} | {r['pressure_ms_per_solve']:.2f} | {r['pressure_iterations']:.1f} | "
                 f"{r['substeps_per_step']:.2f} | {r['snow_ns_per_flake']:.1f} | {r['divergence_max']:.1e} |")
    big = [r for r in out["grid_sizes"] if r["snow"] >= 1_000_000]
    if big:
        ns = min(r["snow_ns_per_flake"] for r in big)
        L += ["", f"Snow phase on a grid: {ns:.1f} ns per flake at 1M flakes (target <= {GRID_SNOW_NS_TARGET:g}: "
              f"{'hit' if ns <= GRID_SNOW_NS_TARGET else 'missed'})."]
    L += ["", "The roofline (taichi_snow/bench/roofline.py): each phase's floor, its own data read and written once a step, "
          "against a streaming triad of that size timed in the same run; x floor is the phase's time over the "
          "floor's."]
    for r in out["grid_sizes"]:
        if r.get("roofline"):
            L += roofline.markdown(r["size"], r["roofline"])
    return L


def plot(out, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    s = out["scaling"]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot([x["snow"] for x in s], [x["ns_per_flake"] for x in s], "o-")
    ax.set_xscale("log")
    ax.set_xlabel("snowflakes")
    ax.set_ylabel("snow phase, ns per flake per step")
    ax.set_ylim(bottom=0)
    ax.set_title(f"cost per flake - {out['machine']}", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    tables = {r["size"]: r["roofline"] for r in out.get("grid_sizes", []) if r.get("roofline")}
    if tables:     # beside the scaling plot: NAME_roofline.png
        import pathlib
        p = pathlib.Path(path)
        roofline.plot(tables, p.with_name(p.stem + "_roofline" + p.suffix), out["machine"])
