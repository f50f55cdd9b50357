"""The lee of the building scene, measured the same way for particle and grid air (bench trade).

Time means over snapshots, binned on boxes: the snow's and the air's velocity on a coarse grid just
behind the block (the lee errors), and the air's on a vertical slice through it (docs/results/lee_slice.png).
The air is metrics.free_air: the free particles, or the fluid cells' centres of a grid.
"""
import numpy as np

from .. import data, metrics
from ..presets import air_model
from ..scene import Scene

LEE_BINS = (4, 3, 4)                # the coarse lee grid (x, y, z) the lee errors compare
SLICE_BIN = 2.0                     # m: the lee slice's bins (x, y)
SLICE_SLAB = 8.0                    # m: the slab about the block's mid z that the slice averages


def binned_mean(samples, lo, hi, shape):
    """Mean of the (position, value) pairs of every snapshot in the bins of the box [lo, hi]; nan where empty."""
    lo, hi, shape = np.asarray(lo, float), np.asarray(hi, float), np.asarray(shape)
    dim = None
    total = count = None
    for p, v in samples:
        if total is None:
            dim = v.shape[1]
            total, count = np.zeros(tuple(shape) + (dim,)), np.zeros(tuple(shape))
        m = metrics.in_box(p, lo, hi)
        idx = np.minimum(((p[m] - lo) / (hi - lo) * shape).astype(int), shape - 1)
        np.add.at(total, tuple(idx.T), v[m])
        np.add.at(count, tuple(idx.T), 1)
    with np.errstate(invalid="ignore"):
        return total / count[..., None]


def lee_box(box):
    """The region just behind the block (wind toward -x) that the lee errors compare."""
    return (np.array([box.min[0] - 16.0, 0.0, box.min[2] - 4.0]), np.array([box.min[0], box.max[1], box.max[2] + 4.0]))


def lee_field(snaps, box, shape=LEE_BINS):
    """Time-mean snow velocity on a coarse grid just behind the block (wind toward -x); 0 where no flake came."""
    lo, hi = lee_box(box)
    return np.nan_to_num(binned_mean(((s["snow_pos"], s["snow_vel"]) for s in snaps), lo, hi, shape))


def lee_air_field(snaps, box, shape=LEE_BINS):
    """Time-mean air velocity on the same coarse grid: the free particles, or the grid's fluid cell centres."""
    lo, hi = lee_box(box)
    return np.nan_to_num(binned_mean((metrics.free_air(s) for s in snaps), lo, hi, shape))


def lee_slice(snaps, box, size):
    """Time-mean (u_x, u_y) of the air on a vertical x-y slice through the block's mid z (a slab
    SLICE_SLAB thick), in SLICE_BIN bins over the whole x-y extent; nan where no air was."""
    zmid = 0.5 * (box.min[2] + box.max[2])
    lo = np.array([0.0, 0.0, zmid - 0.5 * SLICE_SLAB])
    hi = np.array([size[0], size[1], zmid + 0.5 * SLICE_SLAB])
    shape = (int(round(size[0] / SLICE_BIN)), int(round(size[1] / SLICE_BIN)), 1)
    pairs = ((p, v[:, :2]) for p, v in (metrics.free_air(s) for s in snaps))
    return binned_mean(pairs, lo, hi, shape)[:, :, 0, :]


def relative_error(field, ref):
    return float(np.linalg.norm(np.asarray(field) - np.asarray(ref)) / np.linalg.norm(ref))


def plot_slice(out, path):
    """The time-mean along-wind velocity u_x on the vertical slice through the block's mid z, for
    the points that kept their slice, on one colour scale, the block outlined, (u_x, u_y) arrows."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = [r for r in out["points"] if "lee_slice" in r]
    bld = Scene.load(data.scene_path("building"))
    box, size = bld.buildings[0].box, bld.domain.size
    sl = [np.asarray(r["lee_slice"], float) for r in rows]
    lim = max(float(np.nanmax(np.abs(a[..., 0]))) for a in sl)
    cols = 2
    fig, axes = plt.subplots((len(rows) + cols - 1) // cols, cols, figsize=(12, 3.9 * ((len(rows) + 1) // cols)),
                             squeeze=False)
    for ax, r, a in zip(axes.flat, rows, sl):
        im = ax.imshow(a[..., 0].T, origin="lower", extent=(0, size[0], 0, size[1]), cmap="RdBu_r",
                       vmin=-lim, vmax=lim, interpolation="nearest")
        nx, ny = a.shape[:2]
        X, Y = np.meshgrid((np.arange(nx) + 0.5) * size[0] / nx, (np.arange(ny) + 0.5) * size[1] / ny, indexing="ij")
        ax.quiver(X[::2, ::2], Y[::2, ::2], a[::2, ::2, 0], a[::2, ::2, 1], scale=60, width=0.003)
        ax.add_patch(plt.Rectangle((box.min[0], box.min[1]), box.max[0] - box.min[0], box.max[1] - box.min[1],
                                   fill=False, ec="k", lw=1.5))
        kind = "grid air" if air_model(r["knobs"]) == "grid" else "particle air"
        ax.set_title(f"{kind}: {r['name']}", fontsize=9)
        ax.set_xlabel("x, m (wind toward -x)")
        ax.set_ylabel("y, m")
        fig.colorbar(im, ax=ax, label="mean u_x, m/s")
    for ax in list(axes.flat)[len(rows):]:
        ax.axis("off")
    fig.suptitle(f"Time-mean wind on the x-y slice through the block's mid z (slab {SLICE_SLAB:g} m, "
                 f"{out['seconds_sampled']:g} s sampled), building scene", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
