"""`taichi-snow bench validate`: the grid air (taichi_snow.grid.fluid.Fluid) against published results.

Cases, each built through the Python API (no scene):
- cavity(re, n, advection): the lid-driven square cavity of Ghia, Ghia & Shin (1982), a box of n x n x 1
  cells with z periodic, no-slip walls and the top wall moving at LID in +x, nu = LID * SIDE / re, run to
  a steady state; the error is the largest |u - u_Ghia| on the vertical centreline and |v - v_Ghia| on
  the horizontal one, as a fraction of the lid speed (the computed profile read linearly at their points).
- free_stream(advection): a uniform wind in a periodic box stays uniform.
- divergence(): after one projection, the largest |div u| of any fluid cell is at most the tolerance
  (recomputed here from the faces, not taken from the solver's readout), and a discretely
  divergence-free field passes through the projection unchanged.
- cube(n_per_h, advection): a cube of height H on the floor of a channel 2 H high, periodic in x with a
  fringe that relaxes the air back to the uniform inflow before it wraps round; the recirculation length
  is the distance from the lee face to where the time-mean streamwise velocity of the lowest face row on
  the centreline turns positive, in H, beside Martinuzzi & Tropea (1993).

`python -m taichi_snow.bench.validation [--quick] [--threads N]` writes docs/results/validation.json, .md and .png;
`--only cube --keep docs/results/validation.json` reruns the cubes and keeps the other cases; `--render JSON` rewrites
the .md and .png from a results file without running (with `--keep OTHER.json`: merged, --json written too).
"""
import argparse
import sys
import time

import numpy as np

import taichi as ti

from ..data import ghia
from ..scene.schema import ADVECTIONS
from .timing import machine, write_outputs

LID = 1.0                # lid speed, m/s
SIDE = 1.0               # cavity side, m
LID_WALL = 3             # wall 2 * axis + side: the high y wall
CFL = 0.5                # cells a face's value moves per step at the lid speed
CHECK_TIME = 2.0         # s between steady-state checks
STEADY_RATE = 1e-4       # steady when max |du/dt| < STEADY_RATE * LID^2 / SIDE over a check interval
T_MAX = {100: 60.0, 1000: 120.0}   # s: the cap on the time to steady state
TARGETS = {100: 0.03, 1000: 0.08}  # largest centreline error allowed, fraction of the lid speed
TOLERANCE = 1e-4         # 1/s, pressure solve (|div u| of any cell), relative to LID / SIDE = 1/s
MAX_ITERATIONS = 2000

FREE_WIND = (3.0, 0.0, -1.7)   # m/s, the uniform wind of the free-stream case
FREE_SHAPE = (16, 8, 12)
FREE_STEPS = 200
FREE_CFL = 0.37          # not a whole number of cells per step: the interpolation is exercised
FREE_RELATIVE = 1e-5     # the largest |u - u0| / |u0| allowed

DIV_SHAPE = (24, 16, 8)
DIV_TOLERANCE = 1e-4      # 1/s


def _fluid(shape, size, periodic, **kw):
    from ..grid.fluid import Fluid
    return Fluid(shape, size, periodic, **kw)


def _faces(fluid):
    return [fluid.u[a].to_numpy().astype(np.float64) for a in range(3)]


def _close(fluid):
    close = getattr(fluid, "close", None)
    if close is not None:
        close()


# -- the lid-driven cavity ----------------------------------------------------------------------
def centrelines(u, v, n):
    """(y, u on x = SIDE/2) and (x, v on y = SIDE/2), wall values included, from the face arrays."""
    h = SIDE / n
    mid = n // 2
    col = u[mid, :, 0] if n % 2 == 0 else 0.5 * (u[mid, :, 0] + u[mid + 1, :, 0])
    row = v[:, mid, 0] if n % 2 == 0 else 0.5 * (v[:, mid, 0] + v[:, mid + 1, 0])
    centres = (np.arange(n) + 0.5) * h
    y = np.concatenate([[0.0], centres, [SIDE]])
    x = np.concatenate([[0.0], centres, [SIDE]])
    return (y, np.concatenate([[0.0], col, [LID]])), (x, np.concatenate([[0.0], row, [0.0]]))


def ghia_errors(re, u_line, v_line):
    """Largest |u - u_Ghia| and |v - v_Ghia| / LID at Ghia's points (the profile read linearly)."""
    (y, u), (x, v) = u_line, v_line
    eu = np.abs(np.interp(ghia.Y * SIDE, y, u) / LID - ghia.U[re]).max()
    ev = np.abs(np.interp(ghia.X * SIDE, x, v) / LID - ghia.V[re]).max()
    return float(eu), float(ev)


def cavity(re, n, advection="semi-lagrangian", t_max=None, viscosity=None, steady_rate=STEADY_RATE, say=None):
    """The cavity at Reynolds number re on n x n cells, run until steady (or t_max); its errors.

    viscosity: override nu (m^2/s) while still comparing with Ghia at `re` (the tests use it to check
    that a wrong nu fails)."""
    nu = LID * SIDE / re if viscosity is None else viscosity
    t_max = T_MAX.get(re, 120.0) if t_max is None else t_max
    h = SIDE / n
    fluid = _fluid((n, n, 1), (SIDE, SIDE, h), (False, False, True), viscosity=nu, advection=advection,
                   tolerance=TOLERANCE, max_iterations=MAX_ITERATIONS, walls="no-slip", solids=False)
    fluid.wall_vel[LID_WALL] = (LID, 0.0, 0.0)
    dt = min(CFL * h / LID, 0.9 * fluid.max_stable_dt())
    per_check = max(1, int(round(CHECK_TIME / dt)))
    t0 = time.perf_counter()
    t, steps, rate = 0.0, 0, float("inf")
    prev = np.concatenate([f.ravel() for f in _faces(fluid)])
    while t < t_max - 1e-9:
        for _ in range(per_check):
            fluid.step(dt)
        steps += per_check
        t += per_check * dt
        now = np.concatenate([f.ravel() for f in _faces(fluid)])
        rate = float(np.abs(now - prev).max() / (per_check * dt)) / (LID * LID / SIDE)
        prev = now
        if say:
            say(f"cavity Re={re} n={n} {advection}: t={t:.1f} s, max|du/dt|={rate:.2e} U^2/L")
        if rate < steady_rate:
            break
    seconds = time.perf_counter() - t0
    uf = _faces(fluid)
    u_line, v_line = centrelines(uf[0], uf[1], n)
    eu, ev = ghia_errors(re, u_line, v_line)
    div_max, div_rms = fluid.divergence()
    out = {"case": "cavity", "re": re, "n": n, "advection": advection, "nu": nu, "dt": dt,
           "error_u": eu, "error_v": ev, "error": max(eu, ev), "target": TARGETS.get(re),
           "steady": rate < steady_rate, "t": t, "rate": rate, "steps": steps, "seconds": seconds,
           "divergence_max": div_max, "divergence_rms": div_rms, "iterations_mean": fluid.iterations_mean(),
           "u_line": [a.tolist() for a in u_line], "v_line": [a.tolist() for a in v_line]}
    _close(fluid)
    return out


# -- free stream and divergence --------------------------------------------------------------------
def free_stream(advection="semi-lagrangian", steps=FREE_STEPS, viscosity=0.1):
    """A uniform wind in a box periodic in x and z (free-slip walls in y) after `steps` steps."""
    size = tuple(float(n) for n in FREE_SHAPE)
    fluid = _fluid(FREE_SHAPE, size, (True, False, True), viscosity=viscosity, advection=advection,
                   tolerance=1e-3, max_iterations=200, solids=False)
    for a in range(3):
        fluid.u[a].fill(FREE_WIND[a])
    fluid.u[1].fill(0.0)
    speed = float(np.linalg.norm(FREE_WIND))
    dt = min(FREE_CFL * min(fluid.h) / speed, 0.9 * fluid.max_stable_dt())
    t0 = time.perf_counter()
    for _ in range(steps):
        fluid.step(dt)
    seconds = time.perf_counter() - t0
    uf = _faces(fluid)
    dev = max(float(np.abs(uf[a] - FREE_WIND[a]).max()) for a in range(3)) / speed
    out = {"case": "free stream", "advection": advection, "shape": list(FREE_SHAPE), "steps": steps, "dt": dt,
           "relative_deviation": dev, "limit": FREE_RELATIVE, "seconds": seconds}
    _close(fluid)
    return out


def face_divergence(uf, shape, h, periodic):
    """div u of every cell (1/s) from the face arrays, brute force: sum_a (u_a[I + e_a] - u_a[I]) / h_a."""
    div = np.zeros(shape)
    for a in range(3):
        f = uf[a]
        if periodic[a]:
            hi = np.roll(f, -1, axis=a)
        else:
            hi = np.take(f, range(1, shape[a] + 1), axis=a)
            f = np.take(f, range(shape[a]), axis=a)
        div += (hi - f) / h[a]
    return div


def divergence(tolerance=DIV_TOLERANCE):
    """One projection of a rough field in a closed box; then a divergence-free field (the discrete
    curl of a stream function) through the same solver, which must leave it unchanged."""
    rng = np.random.default_rng(7)
    size = tuple(float(n) for n in DIV_SHAPE)
    periodic = (False, False, True)
    fluid = _fluid(DIV_SHAPE, size, periodic, tolerance=tolerance, max_iterations=10000, solids=False)
    dtype = fluid.u[0].to_numpy().dtype
    for a in range(3):
        f = rng.normal(0.0, 1.0, fluid.u[a].shape)
        if not periodic[a]:
            sl = [slice(None)] * 3
            sl[a] = [0, DIV_SHAPE[a]]
            f[tuple(sl)] = 0.0
        fluid.u[a].from_numpy(f.astype(dtype))
    before = np.abs(face_divergence(_faces(fluid), DIV_SHAPE, fluid.h, periodic)).max()
    t0 = time.perf_counter()
    iters = fluid.project(1.0)
    seconds = time.perf_counter() - t0
    after = np.abs(face_divergence(_faces(fluid), DIV_SHAPE, fluid.h, periodic)).max()
    reported, rms = fluid.divergence()
    # u = d psi / dy, v = -d psi / dx with psi on the cell corners, 0 on the walls: div = 0 exactly
    nx, ny, nz = DIV_SHAPE
    xc, yc = np.meshgrid(np.arange(nx + 1), np.arange(ny + 1), indexing="ij")
    psi = 3.0 * np.sin(np.pi * xc / nx) * np.sin(2 * np.pi * yc / ny)
    u = np.repeat((psi[:, 1:] - psi[:, :-1])[:, :, None], nz, axis=2)
    v = np.repeat((psi[:-1, :] - psi[1:, :])[:, :, None], nz, axis=2)
    fluid.u[0].from_numpy(u.astype(dtype))
    fluid.u[1].from_numpy(v.astype(dtype))
    fluid.u[2].fill(0.0)
    fluid.pressure.phi.fill(0.0)
    fluid.project(1.0)
    uf = _faces(fluid)
    change = max(float(np.abs(uf[0] - u).max()), float(np.abs(uf[1] - v).max()), float(np.abs(uf[2]).max()))
    _close(fluid)
    return {"case": "divergence", "shape": list(DIV_SHAPE), "tolerance": tolerance, "before": float(before),
            "after": float(after), "reported": reported, "reported_rms": rms, "iterations": int(iters),
            "ms": 1000.0 * seconds, "solenoidal_change": change,
            "solenoidal_max": float(max(np.abs(u).max(), np.abs(v).max()))}


# -- the surface-mounted cube ---------------------------------------------------------------------
H = 1.0                  # cube height, m
WIND = 1.0               # inflow speed, m/s
CHANNEL = (14.0, 2.0, 6.0)   # x (periodic), y (floor to lid, 2 H as in Martinuzzi & Tropea), z (side walls)
CUBE_X = 3.0             # upstream face of the cube, m; centred in z
FRINGE = (11.0, 14.0)    # x range where the air relaxes back to the uniform inflow before it wraps round
FRINGE_RATE = 4.0        # 1/s
CUBE_RE = 40_000         # U H / nu, Martinuzzi & Tropea's Reynolds number
CUBE_CFL = 0.5
WINDOW = 10.0            # s (10 H/U): the floor flow is averaged per window, a length read from each
MIN_TIME = 40.0          # s before a window may count (the bubble grows for ~100 H/U from rest at 4/H)
SETTLED_WINDOWS = 4      # converged when this many consecutive windows' lengths agree ...
SETTLED_SPREAD = 0.02    # ... to this fraction of their mean; the length is read from their joint mean
CUBE_T_MAX = {4: 200.0, 8: 100.0}   # s: the cap (8/H: 100 H/U cost ~20 min on the shared 2 cores, 200 ~45)
# a run that hits the cap without settling (vortex shedding) reads its length from the mean over the second
# half of its windows, marked not settled, with the spread of the window lengths
PUBLISHED_LENGTH = 1.6   # recirculation length behind the cube, in H (Martinuzzi & Tropea 1993)
PUBLISHED = "Martinuzzi & Tropea 1993, J. Fluids Eng. 115:85-92 (Re = 40 000, channel 2 H high)"


@ti.kernel
def _fringe(u: ti.template(), a: ti.template(), h: float, x0: float, x1: float, target: float, keep: float):
    """Relax the faces of u[a] whose x lies in [x0, x1) toward target: u <- target + (u - target) keep."""
    for I in ti.grouped(u):
        x = (I[0] + ti.static(0.0 if a == 0 else 0.5)) * h
        if x0 <= x < x1:
            u[I] = target + (u[I] - target) * keep


def crossing(u, h):
    """Distance (in H) from the start of u to where u, negative first, turns positive, linearly
    interpolated between its samples h apart; 0 if u never runs backward, inf if it never turns back."""
    back = np.nonzero(u < 0.0)[0]
    if back.size == 0:
        return 0.0
    up = np.nonzero(u[back[0]:] > 0.0)[0]
    if up.size == 0:
        return float("inf")
    k = back[0] + up[0]                    # u[k-1] <= 0 < u[k]
    return float((k - 1 + (-u[k - 1]) / (u[k] - u[k - 1])) * h / H)


def reattachment(mean_u, i_lee, h):
    """Distance (in H) from the lee face (u-face i_lee) to the primary reattachment: where mean_u,
    negative in the bubble behind the cube, turns positive again (a corner vortex's positive flow
    right at the lee face, before the reversed flow begins, is skipped). 0 if it never reverses."""
    x = crossing(mean_u[i_lee + 1:], h)
    return x + h / H if x > 0 else 0.0


def settled(lengths, windows=SETTLED_WINDOWS, spread=SETTLED_SPREAD):
    """Whether the last `windows` window lengths agree to `spread` of their mean."""
    last = np.asarray(lengths[-windows:], dtype=float)
    return (len(last) == windows and bool(np.all(np.isfinite(last)))
            and float(last.max() - last.min()) <= spread * abs(float(last.mean())))


def cube(n_per_h, advection="semi-lagrangian", slip="no-slip", t_max=None, say=None):
    """Time-mean recirculation length behind a cube of n_per_h cells per side, in H: the floor flow is
    averaged over windows of WINDOW; after MIN_TIME, once SETTLED_WINDOWS windows agree (or at t_max)
    the length is read from the mean over those last windows."""
    t_max = CUBE_T_MAX.get(n_per_h, max(CUBE_T_MAX.values())) if t_max is None else t_max
    h = H / n_per_h
    shape = tuple(int(round(s / h)) for s in CHANNEL)
    fluid = _fluid(shape, CHANNEL, (True, False, False), viscosity=WIND * H / CUBE_RE, advection=advection,
                   tolerance=1e-3 * WIND / H, max_iterations=1000, slip=slip)
    i0, k0 = int(round(CUBE_X / h)), int(round((CHANNEL[2] - H) / 2 / h))
    solid = np.zeros(shape, np.int32)
    solid[i0:i0 + n_per_h, :n_per_h, k0:k0 + n_per_h] = 1
    fluid.solid.from_numpy(solid)
    fluid.u[0].fill(WIND)
    dt = CUBE_CFL * h / WIND
    keep = float(np.exp(-FRINGE_RATE * dt))
    per = int(round(WINDOW / dt))
    centre = [k0 + n_per_h // 2 - 1, k0 + n_per_h // 2] if n_per_h % 2 == 0 else [k0 + n_per_h // 2]
    means, lengths, times = [], [], []
    total = np.zeros(shape[0])
    t0 = time.perf_counter()
    steps = 0
    while steps * dt < t_max - 1e-9:
        for a in range(3):
            _fringe(fluid.u[a], a, h, FRINGE[0], FRINGE[1], WIND if a == 0 else 0.0, keep)
        fluid.step(dt)
        steps += 1
        total += fluid.u[0].to_numpy()[:, 0, centre].astype(np.float64).mean(axis=1)
        if steps % per:
            continue
        means.append(total / per)
        total = np.zeros(shape[0])
        lengths.append(reattachment(means[-1], i0 + n_per_h, h))
        times.append(steps * dt)
        if say:
            say(f"cube {n_per_h}/H {advection}: t = {steps * dt:.0f} H/U, window length {lengths[-1]:.2f} H")
        if steps * dt >= MIN_TIME + SETTLED_WINDOWS * WINDOW - 1e-9 and settled(lengths):
            break
    seconds = time.perf_counter() - t0
    ok = settled(lengths)
    used = SETTLED_WINDOWS if ok else max(1, len(means) // 2)
    mean_u = np.mean(means[-used:], axis=0)
    length = reattachment(mean_u, i0 + n_per_h, h)
    div_max, _ = fluid.divergence()
    out = {"case": "cube", "n_per_h": n_per_h, "advection": advection, "slip": slip, "shape": list(shape),
           "dt": dt, "steps": steps, "averaged_steps": per * used, "averaged_windows": used,
           "seconds": seconds, "reattachment_h": length, "converged": ok, "t": steps * dt,
           "window_times": times, "window_lengths": lengths, "published_h": PUBLISHED_LENGTH,
           "published": PUBLISHED, "divergence_max": div_max, "iterations_mean": fluid.iterations_mean(),
           "floor_u": mean_u.tolist(), "floor_y": 0.5 * h, "x": (np.arange(shape[0]) * h).tolist()}
    _close(fluid)
    return out


# -- the bench --------------------------------------------------------------------------------------
SCHEMES = ADVECTIONS
SL, MC = SCHEMES
# in the order they run: the cheapest answer to each question first
QUICK = {"cavity": [(100, 32, SL), (1000, 32, MC), (100, 32, MC), (1000, 64, MC)], "cube": [(4, SL), (4, MC)]}
FULL = {"cavity": QUICK["cavity"] + [(100, 16, SL), (100, 16, MC), (1000, 64, SL), (1000, 128, MC)],
        "cube": QUICK["cube"] + [(8, SL), (8, MC)]}


def rows(out):
    """The table's rows: case, resolution, scheme, result, published, steps, seconds."""
    r = []
    for c in sorted(out["cavity"], key=lambda c: (c["re"], c["n"], c["advection"])):
        ok = "" if c["target"] is None else (" (target <= %.2f%s)" % (c["target"], "" if c["error"] <= c["target"]
                                                                      else ", missed"))
        r.append((f"cavity Re = {c['re']}", f"{c['n']} x {c['n']}", c["advection"],
                  f"max err {c['error']:.3f} U (u {c['error_u']:.3f}, v {c['error_v']:.3f}){ok}",
                  f"Ghia et al. 1982; {'steady' if c['steady'] else 'NOT steady'} at t = {c['t']:.0f} s "
                  f"(max \\|du/dt\\| {c['rate']:.1e} U^2/L)", c["steps"], c["seconds"]))
    for f in out["free_stream"]:
        r.append(("free stream", "x".join(map(str, f["shape"])), f["advection"],
                  f"largest face deviation / wind speed = {f['relative_deviation']:.1e}", f"<= {f['limit']:.0e}",
                  f["steps"], f["seconds"]))
    d = out["divergence"]
    r.extend([] if d is None else [("divergence after projection", "x".join(map(str, d["shape"])), "-",
              f"largest div u {d['before']:.2f} -> {d['after']:.1e} 1/s ({d['iterations']} iterations)",
              f"<= tolerance {d['tolerance']:.0e} 1/s", 1, d["ms"] / 1000.0)])
    for c in sorted(out["cube"], key=lambda c: (c["n_per_h"], c["advection"])):
        last = c.get("window_lengths", [])[-c.get("averaged_windows", SETTLED_WINDOWS):]
        state = "" if not last else (f" ({'settled' if c.get('converged') else 'NOT settled'} at t = "
                                     f"{c['t']:.0f} H/U; mean of the last {len(last) * WINDOW:.0f} H/U, "
                                     f"{WINDOW:.0f} H/U windows {min(last):.2f}-{max(last):.2f} H)")
        r.append(("cube recirculation", f"{c['n_per_h']} cells / H", c["advection"],
                  f"{c['reattachment_h']:.2f} H{state}", f"{c['published_h']} H (Martinuzzi & Tropea 1993)",
                  c["steps"], c["seconds"]))
    return r


def table(out):
    head = ("| case | resolution | scheme | error or length | published | steps | seconds (wall, compile included) |\n"
            "|---|---|---|---|---|---|---|\n")
    body = "".join(f"| {a} | {b} | {c} | {d} | {e} | {f} | {g:.1f} |\n" for a, b, c, d, e, f, g in rows(out))
    only = tuple(out.get("only", KINDS))
    flags = (" --quick" if out["quick"] else "") + ("".join(" --only " + k for k in only) if only != KINDS else "")
    command = out.get("command") or f"`python -m taichi_snow.bench.validation{flags}`"
    return (f"Grid air validation ({out['machine']}, {out['threads']} thread(s), {out['precision']}; "
            f"{command})\n\n" + head + body)


def lee_x(n_per_h):
    """x (m) of the cube's lee face on a grid of n_per_h cells per H (the faces cube() makes solid)."""
    h = H / n_per_h
    return (int(round(CUBE_X / h)) + n_per_h) * h


def plot(out, path):
    """The cavity centrelines against Ghia's points (a row per Re) and the cube's mean floor flow."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    res = sorted({c["re"] for c in out["cavity"]})
    n_rows = len(res) + (1 if out["cube"] else 0)
    if not n_rows:
        return
    fig, axes = plt.subplots(n_rows, 2, figsize=(10, 4.6 * n_rows), squeeze=False)
    for row, re in zip(axes, res):
        for c in (c for c in out["cavity"] if c["re"] == re):
            label = f"{c['n']}x{c['n']} {c['advection']} (err {c['error']:.3f})"
            row[0].plot(c["u_line"][1], c["u_line"][0], "-", lw=1.2, label=label)
            row[1].plot(c["v_line"][0], c["v_line"][1], "-", lw=1.2, label=label)
        row[0].plot(ghia.U[re], ghia.Y, "ko", ms=4, mfc="none", label="Ghia et al. 1982")
        row[1].plot(ghia.X, ghia.V[re], "ko", ms=4, mfc="none", label="Ghia et al. 1982")
        row[0].set(xlabel="u / U", ylabel="y / L", title=f"Re = {re}: u on the vertical centreline")
        row[1].set(xlabel="x / L", ylabel="v / U", title=f"Re = {re}: v on the horizontal centreline")
    if out["cube"]:
        ax, ax2 = axes[-1]
        for c in out["cube"]:
            x = (np.array(c["x"]) - lee_x(c["n_per_h"])) / H
            ax.plot(x, np.array(c["floor_u"]) / WIND, "-", lw=1.2,
                    label=f"{c['n_per_h']} cells/H {c['advection']} ({c['reattachment_h']:.2f} H)")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.axvline(PUBLISHED_LENGTH, color="k", ls="--", lw=1.0, label="Martinuzzi & Tropea 1993 (1.6 H)")
        ax.axvspan(-H / H, 0.0, color="0.85", label="cube")
        ax.set(xlabel="(x - lee face) / H", ylabel="time-mean u / U, lowest face row",
               title="cube: floor flow on the centreline", xlim=(-3, 7))
        n = [c["n_per_h"] for c in out["cube"]]
        ls = [c["reattachment_h"] for c in out["cube"]]
        for adv, mk in zip(SCHEMES, "os"):
            pts = [(a, b) for a, b, c in zip(n, ls, out["cube"]) if c["advection"] == adv]
            if pts:
                ax2.plot(*zip(*sorted(pts)), mk + "-", label=adv)
        ax2.axhline(PUBLISHED_LENGTH, color="k", ls="--", lw=1.0, label="Martinuzzi & Tropea 1993")
        ax2.set(xlabel="cells per H", ylabel="recirculation length / H", title="cube: length against resolution",
                ylim=(0, None))
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


KINDS = ("cavity", "exact", "cube")    # --only: the cavities; free stream and divergence; the cubes
KEYS = {"cavity": ("cavity",), "exact": ("free_stream", "divergence"), "cube": ("cube",)}


def _key(c):
    return (c["case"], c.get("re"), c.get("n"), c.get("n_per_h"), c["advection"])


def merge(out, keep):
    """Carry the cases of `keep` that `out` did not run over into `out` (the kinds out["only"] leaves
    out, and the cavities and cubes of other resolutions or schemes; out's own cases win)."""
    if keep is None:
        return out
    only = out.get("only", KINDS)
    for kind in KINDS:
        if kind not in only:
            out.update({k: keep[k] for k in KEYS[kind]})
    for k in ("cavity", "cube"):
        mine = {_key(c) for c in out[k]}
        out[k] = [c for c in keep[k] if _key(c) not in mine] + out[k]
    out["command"] = f"{keep.get('command') or 'earlier results'}, then {out.get('command')}"
    out["only"] = list(KINDS)
    return out


def run(json_path=None, md_path=None, plot_path=None, quick=False, threads=None, say=print, only=KINDS,
        keep=None, command=None, cubes=None):
    """Every case of the kinds in `only`; returns (results, Markdown table). quick: fewer resolutions.
    keep: an earlier results dict whose cases of the other kinds are carried into these results.
    command: how the results were made, for the table's title (default: the flags of this call).
    cubes: run only these (n_per_h, advection) cubes of the plan.
    threads: CPU threads (results do not depend on it; 1 is fastest for these small grids on a busy machine)."""
    from .. import runtime
    runtime.ensure("cpu", "f32", threads=threads)
    plan = QUICK if quick else FULL
    out = {"machine": machine(), "precision": "f32", "quick": quick, "threads": runtime.threads(),
           "only": list(only), "command": command, "cavity": [], "free_stream": [], "cube": [], "divergence": None}
    merge(out, keep)
    save = lambda: write_outputs(out, table(out), json_path, md_path, plot_path, plot)   # noqa: E731
    jobs = ([("cavity", c) for c in plan["cavity"][:1]] + [("free", s) for s in SCHEMES] + [("divergence", None)]
            + [("cube", c) for c in plan["cube"][:1]] + [("cavity", c) for c in plan["cavity"][1:]]
            + [("cube", c) for c in plan["cube"][1:]])
    jobs = [(k, a) for k, a in jobs if (k if k == "cube" or k == "cavity" else "exact") in only
            and (cubes is None or k != "cube" or a in cubes)]
    text = save()
    for kind, arg in jobs:       # the tables are rewritten after every case, so a cut-short run still reports
        if kind == "cavity":
            out["cavity"].append(cavity(*arg, say=say))
            say(f"cavity Re={arg[0]} {arg[1]}x{arg[1]} {arg[2]}: error {out['cavity'][-1]['error']:.4f} U")
        elif kind == "free":
            out["free_stream"].append(free_stream(arg))
        elif kind == "divergence":
            out["divergence"] = divergence()
        else:
            out["cube"].append(cube(*arg, say=say))
            say(f"cube {arg[0]}/H {arg[1]}: {out['cube'][-1]['reattachment_h']:.2f} H")
        text = save()
    return out, text


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m taichi_snow.bench.validation", description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="fewer resolutions (16 and 32 cells; 4 cells per H)")
    p.add_argument("--json", default="docs/results/validation.json")
    p.add_argument("--md", default="docs/results/validation.md")
    p.add_argument("--plot", default="docs/results/validation.png")
    p.add_argument("--threads", type=int, help="CPU threads for Taichi (the results do not depend on it)")
    p.add_argument("--only", action="append", choices=KINDS,
                   help="run only these kinds (repeatable); with --keep the others come from a results file")
    p.add_argument("--keep", metavar="JSON", help="carry the cases not run here over from this results file")
    p.add_argument("--cube", action="append", metavar="N:SCHEME", help="run only these cubes, e.g. 8:maccormack")
    p.add_argument("--render", metavar="JSON", help="no run: rewrite --md and --plot from this results file "
                   "(with --keep: merged with that file's other kinds, and --json written)")
    a = p.parse_args(argv)
    import json
    keep = None
    if a.keep:
        with open(a.keep) as f:
            keep = json.load(f)
    if a.render:
        with open(a.render) as f:
            out = merge(json.load(f), keep)
        print(write_outputs(out, table(out), a.json if keep else None, a.md, a.plot, plot))
        return 0
    command = "`python -m taichi_snow.bench.validation" + "".join(" " + x for x in (argv or sys.argv[1:])) + "`"
    _, text = run(a.json, a.md, a.plot, quick=a.quick, threads=a.threads, say=lambda m: print(m, flush=True),
                  only=tuple(a.only or KINDS), keep=keep, command=command,
                  cubes=None if not a.cube else [(int(c.split(":")[0]), c.split(":")[1]) for c in a.cube])
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
