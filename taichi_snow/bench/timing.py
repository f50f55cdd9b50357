"""Timing done the same way everywhere: compile apart, warm-up, median of repeats, one process."""
import json
import platform
import statistics
import time
from pathlib import Path

import taichi as ti


def gpu_name(arch: str) -> str:
    """The card's name where nvidia-smi can tell it, else the arch."""
    import subprocess
    try:
        r = subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"], capture_output=True,
                           text=True, timeout=10)
        if r.returncode == 0 and r.stdout.strip():
            return r.stdout.strip().splitlines()[0]
    except (OSError, subprocess.SubprocessError):
        pass
    return arch


def machine(arch: str = "x64") -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import os
    host = f"{cpu}, {os.cpu_count()} cores, {platform.system()}"
    return host if arch in ("x64", "arm64") else f"{gpu_name(arch)} ({arch}) on {host}"


def time_steps(sim, steps=20, repeats=5, warmup=3):
    """(compile_s, median ms/step, all repeats) for sim.step, compile measured on its first step."""
    t0 = time.perf_counter()
    sim.step(1)
    ti.sync()
    compile_s = time.perf_counter() - t0
    sim.step(warmup)
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        sim.step(steps)
        ti.sync()
        runs.append(1000.0 * (time.perf_counter() - t0) / steps)
    return compile_s, statistics.median(runs), runs


def round_robin(sims, steps, repeats, warmup):
    """Median ms/step of each of `sims`, timed in turn `repeats` times (each `steps` steps, after
    `warmup`), so that the machine's drift falls on all of them alike; all repeats too."""
    for s in sims:
        s.step(warmup)
    runs = [[] for _ in sims]
    for _ in range(repeats):
        for k, s in enumerate(sims):
            t0 = time.perf_counter()
            s.step(steps)
            ti.sync()
            runs[k].append(1000.0 * (time.perf_counter() - t0) / steps)
    return [statistics.median(r) for r in runs], runs


def write_outputs(out, table, json_path=None, md_path=None, plot_path=None, plot=None):
    """Write a bench's results as JSON, its table as Markdown and its plot as PNG; return the table."""
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(out, indent=1))
    if md_path:
        Path(md_path).write_text(table)
    if plot_path and plot is not None:
        plot(out, plot_path)
    return table


def time_point(scene, knobs, arch="cpu", steps=10, repeats=5):
    """Median ms/step of `scene` with a trade point's knobs applied, on this machine (--budget-ms)."""
    from ..presets import configure
    from ..simulation import Simulation
    with Simulation(configure(scene, knobs), arch=arch, precision=knobs.get("precision", "f32")) as sim:
        _, ms, _ = time_steps(sim, steps=steps, repeats=repeats)
    return ms
