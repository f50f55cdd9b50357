"""The movers' paths: polylines followed at a set speed, looping or stopping at the end.

`Paths.path_at` (a ti.func) gives a mover's point and velocity at a time; layout.path_point is its
NumPy twin. Both airs move their movers with it: the particle air's mover particles
(particles/movers.py) and the grid air's solid spheres (grid/grid_air.py).
"""
import numpy as np
import taichi as ti

from . import runtime
from .runtime import fill


@ti.data_oriented
class Paths:
    """The movers' polylines, speeds and loop flags, for `path_at` (no particles)."""

    def __init__(self, movers):
        pts = [np.asarray(m.path, float) for m in movers]
        starts = np.cumsum([0] + [len(p) for p in pts])
        self.n_movers = len(movers)
        self.points = runtime.vector(3, float, int(starts[-1]))
        self.start = runtime.field(ti.i32, self.n_movers + 1)
        self.speed = runtime.field(float, self.n_movers)
        self.loop = runtime.field(ti.i32, self.n_movers)
        self.total = runtime.field(float, self.n_movers)
        fill(self.points, np.concatenate(pts))
        fill(self.start, starts.astype(np.int32))
        fill(self.speed, np.array([m.speed for m in movers], float))
        fill(self.loop, np.array([int(m.loop) for m in movers], np.int32))
        fill(self.total, np.array([np.linalg.norm(np.diff(p, axis=0), axis=1).sum() for p in pts]))

    @ti.func
    def path_at(self, m, t):
        """Point and velocity of mover m at time t; it loops or stops at the end."""
        s = self.speed[m] * t
        total = self.total[m]
        moving = True
        if self.loop[m] != 0:
            if total > 0:
                s = s - total * ti.floor(s / total)
            else:
                s = 0.0
        elif s >= total:
            s = total
            moving = False
        a, b = self.start[m], self.start[m + 1]
        p = self.points[b - 1]
        v = ti.Vector([0.0, 0.0, 0.0])
        acc = 0.0
        found = False
        for k in range(a, b - 1):
            if not found:
                seg = self.points[k + 1] - self.points[k]
                L = seg.norm()
                if s <= acc + L or k == b - 2:
                    u = 0.0
                    if L > 0:
                        u = ti.min(ti.max((s - acc) / L, 0.0), 1.0)
                        if moving:
                            v = seg / L * self.speed[m]
                    p = self.points[k] + u * seg
                    found = True
                acc += L
        return p, v

