"""The domain's periodic geometry in NumPy: which axes wrap, wrapping points and displacements.

The kernels' twins are bins.wrap and bins.min_image.
"""
import numpy as np

def periodic_axes(scene):
    p = scene.domain.sides == "periodic"
    return (p, False, p)


def wrap(pos, size, periodic):
    pos = pos.copy()
    for a in range(3):
        if periodic[a]:
            pos[:, a] %= size[a]
    return pos


def min_image(d, size, periodic):
    """Displacements d (..., 3) to their nearest periodic image (NumPy; in place)."""
    for a in range(3):
        if periodic[a]:
            d[..., a] -= size[a] * np.round(d[..., a] / size[a])
    return d
