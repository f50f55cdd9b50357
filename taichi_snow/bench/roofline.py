"""The grid step's roofline (bench speed): for each phase, the bytes it must move a step, the
bandwidth it achieves, the machine's own streaming bandwidth at that size, and its cost per flake and
per cell.

The floor of a phase is its own data read and written once a step, nothing else (f32 or f64 words,
F faces ~ 3 cells, n flakes):

- snow: each flake's position and velocity read and written (4 vec3) plus its slot id read, and the
  faces' velocity read once: n (12 w + 4 B) + F w;
- reaction: the faces read and written once (the flakes' contributions are the snow pass's): 2 F w;
- air (forcing, advection, viscosity, solids): the faces read and written once: 2 F w;
- pressure: the divergence (F w read, cells written), each iteration's sweep reading and writing the
  pressure and residual (4 cells w), and the correction (F w read and written): (3 F + cells (1 + 4 k)) w
  for k iterations;
- watchdog: the faces read once (F w); it checks each flake inside the snow pass, on the state that
  pass holds, so the flakes add nothing to its floor.

The machine's bandwidth is a streaming triad, a = b + s c over three arrays as large together as the
phase's floor (at least 1 MiB, so a phase that fits in cache is set against the cache's bandwidth),
timed in the same run on the same threads. `floor_ms` is the floor's bytes at that bandwidth, and
`x_floor` the phase's time over it: 1 is the best a phase moving that data can do, and a phase far
above it is limited by something else (arithmetic, latency, atomics, serial loops).
"""
import statistics
import time

import numpy as np
import taichi as ti

MIN_TRIAD_BYTES = 1 << 20


@ti.kernel
def _triad(a: ti.types.ndarray(), b: ti.types.ndarray(), c: ti.types.ndarray(), s: ti.f32):
    for i in a:
        a[i] = b[i] + s * c[i]


def triad_gbs(nbytes: int, repeats: int = 7) -> float:
    """GB/s of a = b + s c over three f32 arrays of nbytes together (bytes counted: 3 x 4 a word)."""
    n = max(int(nbytes), MIN_TRIAD_BYTES) // 12
    a, b, c = (ti.ndarray(ti.f32, n) for _ in range(3))
    b.fill(1.0)
    c.fill(2.0)
    _triad(a, b, c, 0.5)
    ti.sync()
    calls = max(1, int(2e8 // (12 * n)))       # ~200 MB a timing, so that small arrays time well
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            _triad(a, b, c, 0.5)
        ti.sync()
        times.append((time.perf_counter() - t0) / calls)
    return 12 * n / statistics.median(times) / 1e9


def floor_bytes(cells, flakes, iterations, word=4) -> dict:
    """The bytes each phase must move a step (the module's docstring), with one substep."""
    nx, ny, nz = cells
    n_cells = nx * ny * nz
    faces = (nx + 1) * ny * nz + nx * (ny + 1) * nz + nx * ny * (nz + 1)
    return {"snow": flakes * (12 * word + 4) + faces * word,
            "reaction": 2 * faces * word,
            "air": 2 * faces * word,
            "pressure": (3 * faces + n_cells * (1 + 4 * iterations)) * word,
            "watchdog": faces * word}


def rows(phases_ms: dict, cells, flakes, iterations, substeps=1.0, word=4, triad=triad_gbs) -> list:
    """One row per phase of `phases_ms` that has a floor: its ms, floor bytes (per step, times the
    substeps), achieved GB/s, the triad's GB/s at that size, the floor's ms, the ratio, ns/flake, ns/cell."""
    n_cells = int(np.prod(cells))
    out = []
    for name, nbytes in floor_bytes(cells, flakes, iterations, word).items():
        ms = phases_ms.get(name)
        if ms is None or ms <= 0:
            continue
        nbytes = int(nbytes * max(substeps, 1.0))
        machine = triad(nbytes)
        floor_ms = nbytes / (machine * 1e9) * 1e3
        out.append({"phase": name, "ms": ms, "floor_bytes": nbytes, "achieved_gbs": nbytes / (ms * 1e6),
                    "triad_gbs": machine, "floor_ms": floor_ms, "x_floor": ms / floor_ms,
                    "ns_per_flake": 1e6 * ms / flakes if flakes else None, "ns_per_cell": 1e6 * ms / n_cells})
    return out


def markdown(name, table) -> list:
    L = ["", f"Roofline, {name}:", "",
         "| phase | ms | floor MB | achieved GB/s | triad GB/s (same size) | floor ms | x floor | ns/flake | ns/cell |",
         "|---|---|---|---|---|---|---|---|---|"]
    for r in table:
        per_flake = "-" if r["ns_per_flake"] is None else f"{r['ns_per_flake']:.1f}"
        L.append(f"| {r['phase']} | {r['ms']:.2f} | {r['floor_bytes'] / 1e6:.1f} | {r['achieved_gbs']:.1f} | "
                 f"{r['triad_gbs']:.1f} | {r['floor_ms']:.2f} | {r['x_floor']:.1f} | {per_flake} | "
                 f"{r['ns_per_cell']:.1f} |")
    return L


def plot(tables: dict, path, title=""):
    """Achieved against the triad's bandwidth per phase, a panel per grid size (log scale)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(tables), figsize=(4.2 * len(tables), 3.8), squeeze=False)
    for ax, (name, table) in zip(axes[0], tables.items()):
        x = np.arange(len(table))
        ax.bar(x - 0.2, [r["achieved_gbs"] for r in table], 0.4, label="achieved")
        ax.bar(x + 0.2, [r["triad_gbs"] for r in table], 0.4, label="triad (the floor)")
        for i, r in enumerate(table):
            ax.text(i, r["triad_gbs"] * 1.1, f"{r['x_floor']:.0f}x", ha="center", fontsize=7)
        ax.set_xticks(x, [r["phase"] for r in table], fontsize=8)
        ax.set_yscale("log")
        ax.set_ylabel("GB/s")
        ax.set_title(name, fontsize=8)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(title, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
