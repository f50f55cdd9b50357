"""The ground's height over the x-z footprint: from a greyscale heightmap or from a mesh.

A heightmap is an 8- or 16-bit greyscale image laid over the whole footprint as the cover's maps
show it (cover/maps.py): x to the right, z up the image. Black is height 0, white is `height`
metres; pixel centres carry the heights and the ground between them is bilinear. Whatever its
aspect ratio, it is stretched over the footprint, each axis on its own (as Unity's and Unreal's
square 2^n+1 maps are stretched over a terrain's size): a pixel is size_x / n_x by size_z / n_z m.
`taichi-snow check` reports both and warns where one is over MAX_STRETCH times the other.

A terrain mesh (any format trimesh reads, open surfaces allowed) is sampled by casting rays down
at the centres of a grid over the footprint; where no ray hits, the ground is at 0.

Heights: (n_x, n_z) float64 at the centres of n_x x n_z cells that tile the footprint.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

MIN_PIXELS = 2
MAX_PIXELS = 4096          # along each axis
MAX_STRETCH = 2.0          # a pixel longer than this many times its width is worth a warning
MESH_SAMPLES = 512         # rays along each axis at most, for a terrain mesh


def read_heightmap(path, height):
    """(heights (n_x, n_z), None) or (None, reason) for a greyscale PNG/TIFF/... of 8 or 16 bits."""
    path = Path(path)
    if not path.is_file():
        return None, f"no such file: {path}"
    import imageio.v3 as iio
    try:
        img = np.asarray(iio.imread(path))
    except Exception as e:
        return None, f"cannot read {path} as an image ({type(e).__name__}: {' '.join(str(e).split())[:120]})"
    if img.ndim == 3 and img.shape[2] in (2, 4) and np.all(img[..., -1] == img[..., -1].flat[0]):
        img = img[..., 0] if img.shape[2] == 2 else img[..., :3]     # a constant alpha channel: dropped
    if img.ndim == 3 and img.shape[2] == 3 and np.all(img[..., 0] == img[..., 1]) and np.all(img[..., 1] == img[..., 2]):
        img = img[..., 0]                                           # grey stored as RGB
    if img.ndim != 2:
        return None, (f"{path} is not a greyscale image (shape {tuple(img.shape)}): a heightmap needs one "
                      "channel")
    if img.dtype not in (np.uint8, np.uint16):
        return None, f"{path} has {img.dtype} pixels: a heightmap needs 8- or 16-bit integers"
    if min(img.shape) < MIN_PIXELS or max(img.shape) > MAX_PIXELS:
        return None, (f"{path} is {img.shape[1]} x {img.shape[0]} pixels: a heightmap needs {MIN_PIXELS} to "
                      f"{MAX_PIXELS} along each side")
    top = 255.0 if img.dtype == np.uint8 else 65535.0
    return (img[::-1].T.astype(np.float64) / top) * float(height), None


def pixel_metres(shape, size):
    """(metres per pixel along x, along z) of a heightmap of `shape` (n_x, n_z) stretched over the
    footprint of a domain of `size`."""
    nx, nz = shape
    return float(size[0]) / nx, float(size[2]) / nz


def describe(shape, size) -> list:
    """`check`'s lines on a heightmap: its pixels' size on each axis, and a warning where one is more
    than MAX_STRETCH times the other."""
    (nx, nz), (mx, mz) = shape, pixel_metres(shape, size)
    lines = [f"  {nx} x {nz} pixels (x by z) over {float(size[0]):g} x {float(size[2]):g} m: "
             f"{mx:.4g} m per pixel along x, {mz:.4g} m along z"]
    ratio = max(mx, mz) / min(mx, mz)
    if ratio > MAX_STRETCH:
        long, short = ("x", "z") if mx > mz else ("z", "x")
        lines.append(f"  warning: a pixel is {ratio:.3g} times longer along {long} than along {short} (more than "
                     f"{MAX_STRETCH:g}): the heightmap's shapes are stretched {ratio:.3g}x along {long}; an image "
                     "of the footprint's aspect ratio keeps them as drawn")
    return lines


def sample_mesh(mesh, size, cell):
    """Heights (n_x, n_z) of a terrain mesh: rays cast down at the centres of cells of about
    `cell` metres (at most MESH_SAMPLES along an axis); 0 where a ray misses."""
    n = [int(min(MESH_SAMPLES, max(2, round(float(size[a]) / cell)))) for a in (0, 2)]
    x = (np.arange(n[0]) + 0.5) * float(size[0]) / n[0]
    z = (np.arange(n[1]) + 0.5) * float(size[2]) / n[1]
    X, Z = np.meshgrid(x, z, indexing="ij")
    top = float(mesh.bounds[1][1]) + 1.0
    origins = np.stack([X.ravel(), np.full(X.size, top), Z.ravel()], axis=1)
    dirs = np.tile([0.0, -1.0, 0.0], (X.size, 1))
    locs, rays, _ = mesh.ray.intersects_location(origins, dirs, multiple_hits=False)
    h = np.zeros(X.size)
    h[rays] = locs[:, 1]
    return np.maximum(h, 0.0).reshape(n)


def height_at(heights, size, x, z):
    """The ground's height at points (x, z) (arrays): bilinear between the cell centres, the edge
    cells' heights held beyond them (the NumPy twin of field.py's ground())."""
    nx, nz = heights.shape
    fx = np.clip(np.asarray(x, float) / float(size[0]) * nx - 0.5, 0.0, nx - 1.0)
    fz = np.clip(np.asarray(z, float) / float(size[2]) * nz - 0.5, 0.0, nz - 1.0)
    i0 = np.minimum(np.floor(fx).astype(int), max(nx - 2, 0))
    k0 = np.minimum(np.floor(fz).astype(int), max(nz - 2, 0))
    i1, k1 = np.minimum(i0 + 1, nx - 1), np.minimum(k0 + 1, nz - 1)
    tx, tz = fx - i0, fz - k0
    return ((heights[i0, k0] * (1 - tx) + heights[i1, k0] * tx) * (1 - tz)
            + (heights[i0, k1] * (1 - tx) + heights[i1, k1] * tx) * tz)
