"""The drift pattern round a box building, zone by zone, in the terms of the field test (Oikawa et al.
1999, Sapporo; the pattern Tominaga et al. 2011 reproduce): a windward deposit, erosion round the
windward corners and along the sides nearly surrounding the cube, drifts at the sides beyond that
erosion, and a lee drift.

    python -m taichi_snow.bench.drift_pattern SCENE DEPTH.npy      (DEPTH from simulate --cover-out)

The zones, for a box from (x0, z0) to (x1, z1) of height H with the wind along +x (Taichi-free):
- windward: the strip 0-H/4 in front of the windward face, over its width;
- corners: the squares of side H/2 outside each windward corner (the horseshoe's scour);
- sides: the strips 0-H/2 outside each side face, along it;
- beyond the sides: the strips H/2-3H/2 outside each side, from the windward face to H behind the lee;
- lee: the strip H/4-3H/2 behind the lee face, over the width;
- open ground: the columns farther than 2H from the box (and not in its wake, within 6H behind it
  and H/2 to either side), whose scatter of h/h0 column to column is the map's noise (measured
  where the columns are that far from every box).
Each zone gives its mean h/h0 (h0 the open-ground mean, as the map's) and the mean over each
zone's two sides where it has two.
"""
import argparse
import json

import numpy as np


def zones(box, cover_shape, cell):
    """{zone: bool mask (m_x, m_z)} round box ((x0, y0, z0), (x1, y1, z1)), wind along +x."""
    (x0, _, z0), (x1, H, z1) = box
    x = (np.arange(cover_shape[0]) + 0.5) * cell[0]
    z = (np.arange(cover_shape[1]) + 0.5) * cell[1]
    X, Z = np.meshgrid(x, z, indexing="ij")
    across = (Z >= z0) & (Z <= z1)

    def band(lo, hi, v):
        return (v >= lo) & (v < hi)

    out = {
        "windward": band(x0 - H / 4, x0, X) & across,
        "corners": band(x0 - H / 2, x0, X) & (band(z0 - H / 2, z0, Z) | band(z1, z1 + H / 2, Z)),
        "sides": band(x0, x1, X) & (band(z0 - H / 2, z0, Z) | band(z1, z1 + H / 2, Z)),
        "beyond the sides": band(x0, x1 + H, X) & (band(z0 - 1.5 * H, z0 - H / 2, Z) | band(z1 + H / 2, z1 + 1.5 * H, Z)),
        "lee": band(x1 + H / 4, x1 + 1.5 * H, X) & across,
    }
    dist = np.maximum(np.maximum(x0 - X, X - x1), np.maximum(z0 - Z, Z - z1))
    wake = band(x1, x1 + 6 * H, X) & band(z0 - H / 2, z1 + H / 2, Z)
    out["open ground"] = (dist > 2 * H) & ~wake
    return out


def footprints(scene, shape, cell):
    """Columns (m_x, m_z) whose centre is under a box building."""
    x = (np.arange(shape[0]) + 0.5) * cell[0]
    z = (np.arange(shape[1]) + 0.5) * cell[1]
    on = np.zeros(shape, bool)
    for lo, hi in scene.boxes():
        on |= ((x[:, None] >= lo[0]) & (x[:, None] <= hi[0])) & ((z[None, :] >= lo[2]) & (z[None, :] <= hi[2]))
    return on


def h_over_h0(scene, depth):
    """(h/h0, h0, the cover's column size): the map over its mean off the boxes' footprints."""
    from ..cover.budget import columns
    depth = np.asarray(depth, np.float64)
    shape, cell = columns(scene.domain.size, scene.cover.cell)
    assert depth.shape == tuple(shape), (depth.shape, shape)
    h0 = float(depth[~footprints(scene, shape, cell)].mean())
    return depth / h0, h0, cell


def pattern(scene, depth) -> dict:
    """Each zone's mean h/h0 round the scene's first box building, and the open ground's scatter."""
    ratio, h0, cell = h_over_h0(scene, depth)
    shape = ratio.shape
    box = [np.asarray(b, float) for b in scene.boxes()[0]]
    out = {"h0_m": h0, "zones": {}}
    for name, m in zones(box, shape, cell).items():
        out["zones"][name] = {"mean": float(ratio[m].mean()), "min": float(ratio[m].min()),
                              "max": float(ratio[m].max()), "columns": int(m.sum())}
    op = np.ones(shape, bool)                 # 2 H clear of every box (and of its wake)
    for lo, hi in scene.boxes():
        op &= zones((lo, hi), shape, cell)["open ground"]
    out["open_scatter"] = float(ratio[op].std())
    out["open_columns"] = int(op.sum())
    return out


def step_drift(scene, depth) -> dict:
    """The drift on a low roof against a taller building downwind of it (the wind along +x): the
    scene's box with the lower top whose downwind face meets the taller box. Over the middle half of
    the roof's width, per column of x: the surcharge over the roof's balanced depth (the mean over its
    upwind half); the drift's height h_d (the largest surcharge), its length (from the step to where
    the surcharge first falls under h_d / 10 going upwind) against EN 1991-1-3's l_s = 2 h (5-15 m)
    and ASCE 7's triangle of width 4 h_d; and the high roof's windward edge (its first 2 m) over the
    high roof's mean."""
    from ..cover.budget import columns
    depth = np.asarray(depth, np.float64)
    shape, cell = columns(scene.domain.size, scene.cover.cell)
    boxes = [(np.asarray(lo, float), np.asarray(hi, float)) for lo, hi in scene.boxes()]
    low, high = sorted(boxes, key=lambda b: b[1][1])[:2]
    step = float(high[1][1] - low[1][1])
    x = (np.arange(shape[0]) + 0.5) * cell[0]
    z = (np.arange(shape[1]) + 0.5) * cell[1]
    w0, w1 = low[0][2], low[1][2]
    mid = (z >= w0 + 0.25 * (w1 - w0)) & (z <= w1 - 0.25 * (w1 - w0))
    on = (x >= low[0][0]) & (x <= low[1][0])
    prof = depth[np.ix_(on, mid)].mean(axis=1)            # along the roof, upwind to the step
    xs = x[on]
    balanced = float(prof[xs < 0.5 * (low[0][0] + low[1][0])].mean())
    sur = prof - balanced
    h_d = float(sur.max())
    toe = len(sur) - 1
    while toe > 0 and sur[toe - 1] >= 0.1 * h_d:
        toe -= 1
    length = float(low[1][0] - xs[toe] + 0.5 * cell[0])
    hi_on = (x >= high[0][0]) & (x <= high[1][0])
    hi_prof = depth[np.ix_(hi_on, mid)].mean(axis=1)
    edge = x[hi_on] < high[0][0] + 2.0
    return {"step_m": step, "balanced_m": balanced, "drift_height_m": h_d, "drift_length_m": length,
            "en_length_m": float(min(max(2.0 * step, 5.0), 15.0)), "asce_width_m": 4.0 * h_d,
            "high_edge_over_mean": float(hi_prof[edge].mean() / hi_prof.mean()),
            "profile_m": prof.tolist(), "x_m": xs.tolist()}


def markdown(p) -> str:
    lines = [f"h0 = {p['h0_m'] * 100:.1f} cm; open ground's scatter column to column: {p['open_scatter']:.2f} in h/h0", "",
             "| zone | mean h/h0 | min | max | columns |", "|---|---|---|---|---|"]
    for name, z in p["zones"].items():
        lines.append(f"| {name} | {z['mean']:.2f} | {z['min']:.2f} | {z['max']:.2f} | {z['columns']} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m taichi_snow.bench.drift_pattern", description=__doc__.split("\n")[0])
    ap.add_argument("scene")
    ap.add_argument("depth", help="the cover's depth, m (simulate --cover-out F.npy)")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    from ..scene import Scene
    scene = Scene.load(a.scene)
    depth = np.load(a.depth)
    p = pattern(scene, depth)
    if len(scene.boxes()) >= 2:
        p["step"] = step_drift(scene, depth)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(p, f, indent=1)
    print(markdown(p))
    if "step" in p:
        s = p["step"]
        print(f"low roof against a {s['step_m']:g} m step: balanced {s['balanced_m'] * 100:.1f} cm, drift "
              f"{s['drift_height_m'] * 100:.1f} cm high and {s['drift_length_m']:.1f} m long (EN 1991-1-3 l_s "
              f"{s['en_length_m']:g} m; ASCE 7's triangle 4 h_d = {s['asce_width_m']:.2f} m); the high roof's "
              f"windward 2 m at {s['high_edge_over_mean']:.2f} of its mean")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
