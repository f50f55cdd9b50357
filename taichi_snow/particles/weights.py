"""The seed's two weight functions (docs/model.md, eqs 2.1 and 2.3)."""
import taichi as ti


@ti.func
def w1(r, re):
    """(2.1) air-air repulsion weight: re/r - 1 inside re. Infinite at r = 0, on purpose."""
    w = 0.0
    if r <= re:
        w = re / r - 1.0
    return w


@ti.func
def w2(r, re):
    """(2.3) snow-air drag weight: (re - r)/re inside re, 1 at r = 0."""
    w = 0.0
    if r <= re:
        w = (re - r) / re
    return w
