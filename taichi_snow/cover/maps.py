"""The cover as files: a height map (16-bit PNG in millimetres, or NumPy metres) and a top-down plot of
the depth over the open-ground mean, h/h0, the form of the wind-tunnel and field papers on snowdrift.

Arrays are (m_x, m_z) as in the snapshot; an image's rows run along z and its columns along x.
"""
from pathlib import Path

import numpy as np

HEIGHT_EXTS = (".png", ".npy")
MM_MAX = 65535            # a 16-bit PNG holds 0-65.535 m in millimetres


def write_height(path, depth) -> Path:
    """Write the metres of snow of each column: .npy as float64 metres, .png as 16-bit millimetres
    (rows along z, columns along x; deeper than 65.535 m is clipped there)."""
    import imageio.v3 as iio
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    depth = np.asarray(depth, np.float64)
    if path.suffix.lower() == ".npy":
        np.save(path, depth)
    else:
        mm = np.clip(np.rint(depth * 1000.0), 0, MM_MAX).astype(np.uint16)
        iio.imwrite(path, mm.T[::-1])     # z up the image, as the plot shows it
    return path


def mesh_outlines(scene) -> list:
    """The footprint of each mesh building seen from above: the convex hull of its placed vertices
    in x-z, (k, 2) each (scipy)."""
    if not scene.has_meshes:
        return []
    from scipy.spatial import ConvexHull

    from ..geometry.solids import placed_meshes
    out = []
    for _, m in placed_meshes(scene):
        xz = m.vertices[:, [0, 2]]
        out.append(xz[ConvexHull(xz).vertices])
    return out


def open_mean(snap, open_columns) -> float:
    """h0: the mean depth over open ground (columns with nothing built above)."""
    top = snap["cover_depth"]
    return float(top[open_columns].mean()) if np.any(open_columns) else float(top.mean())


def plot_depth(path, snap, scene, open_columns, title=None) -> Path:
    """A top-down map of the snow on each column's topmost surface (the ground, or a roof) over the
    open-ground mean (h/h0), with a colour bar and the buildings' outlines; `title` before h0's value
    (default: the scene's name and what the map is)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon, Rectangle
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    size = scene.domain.size
    h0 = open_mean(snap, open_columns)
    ratio = snap["cover_depth"] / h0 if h0 > 0 else np.zeros_like(snap["cover_depth"])
    fig, ax = plt.subplots(figsize=(6.4, 5.4), dpi=120)
    im = ax.imshow(ratio.T, origin="lower", extent=(0, size[0], 0, size[2]), cmap="viridis",
                   vmin=0.0, vmax=max(2.0, float(np.percentile(ratio, 99))), interpolation="nearest")
    for lo, hi in scene.boxes():
        ax.add_patch(Rectangle((lo[0], lo[2]), hi[0] - lo[0], hi[2] - lo[2], fill=False, ec="white", lw=1.5))
    for outline in mesh_outlines(scene):
        ax.add_patch(Polygon(outline, closed=True, fill=False, ec="white", lw=1.5))
    fig.colorbar(im, ax=ax, label="h / h0 (snow depth over the open-ground mean)")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    title = title or f"{scene.name}: snow on the ground and the roofs"
    ax.set_title(f"{title}, h0 = {100 * h0:.1f} cm", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
