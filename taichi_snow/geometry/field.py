"""The mesh buildings and the terrain (solids.py) as Taichi fields, and what a flake asks of them.

`distance(p)` is the signed distance to the meshes, trilinear on the grid of solids.py (FAR off
it); `normal(p)` its gradient, by central differences half a voxel apart; `ground(x, z)` the
terrain's height, bilinear like terrain.height_at. Each part is compiled in only where the scene
has it (`meshes`, `terrain`: ti.static), so a scene with neither builds nothing of this.
"""
import taichi as ti

from .. import runtime
from ..runtime import fill
from .solids import FAR

FACE_GAP = 1e-3     # m: a flake put back outside a mesh stands this far out of its zero level
PUSHES = 3          # tries at putting it back (a corner may need more than one)


@ti.data_oriented
class SolidField:
    def __init__(self, solids):
        self.solids = solids
        self.meshes = solids.has_meshes
        self.terrain = solids.heights is not None
        self.size = tuple(float(s) for s in solids.size)
        if self.meshes:
            self.shape = tuple(int(n) for n in solids.sdf.shape)
            self.origin = tuple(float(o) for o in solids.origin)
            self.pitch = float(solids.pitch)
            self.sdf = runtime.field(float, self.shape)
            fill(self.sdf, solids.sdf)
        if self.terrain:
            self.hshape = tuple(int(n) for n in solids.heights.shape)
            self.heights = runtime.field(float, self.hshape)
            fill(self.heights, solids.heights)

    @ti.func
    def distance(self, p):
        d = FAR
        if ti.static(self.meshes):
            f = ti.Vector([(p[a] - self.origin[a]) / self.pitch for a in ti.static(range(3))])
            ok = True
            for a in ti.static(range(3)):
                if not (0.0 <= f[a] <= self.shape[a] - 1.0):
                    ok = False
            if ok:
                i = ti.Vector([ti.min(ti.cast(ti.floor(f[a]), ti.i32), self.shape[a] - 2) for a in ti.static(range(3))])
                t = f - ti.cast(i, float)
                d = 0.0
                for di, dj, dk in ti.static(ti.ndrange(2, 2, 2)):
                    w = (t[0] if di else 1.0 - t[0]) * (t[1] if dj else 1.0 - t[1]) * (t[2] if dk else 1.0 - t[2])
                    d += w * self.sdf[i[0] + di, i[1] + dj, i[2] + dk]
        return d

    @ti.func
    def normal(self, p):
        """The distance's gradient at p, normalised (up where it vanishes)."""
        g = ti.Vector([0.0, 0.0, 0.0])
        if ti.static(self.meshes):
            e = ti.static(0.5 * self.pitch)
            for a in ti.static(range(3)):
                o = ti.Vector([e if b == a else 0.0 for b in ti.static(range(3))])
                g[a] = self.distance(p + o) - self.distance(p - o)
        n = ti.Vector([0.0, 1.0, 0.0])
        if g.norm() > 0.0:
            n = g.normalized()
        return n

    @ti.func
    def ground(self, x, z):
        h = 0.0
        if ti.static(self.terrain):
            nx, nz = ti.static(self.hshape)
            fx = ti.min(ti.max(x / self.size[0] * nx - 0.5, 0.0), nx - 1.0)
            fz = ti.min(ti.max(z / self.size[2] * nz - 0.5, 0.0), nz - 1.0)
            i0 = ti.min(ti.cast(ti.floor(fx), ti.i32), ti.max(nx - 2, 0))
            k0 = ti.min(ti.cast(ti.floor(fz), ti.i32), ti.max(nz - 2, 0))
            i1, k1 = ti.min(i0 + 1, nx - 1), ti.min(k0 + 1, nz - 1)
            tx, tz = fx - ti.cast(i0, float), fz - ti.cast(k0, float)
            h = ((self.heights[i0, k0] * (1.0 - tx) + self.heights[i1, k0] * tx) * (1.0 - tz)
                 + (self.heights[i0, k1] * (1.0 - tx) + self.heights[i1, k1] * tx) * tz)
        return h

    @ti.func
    def push_out(self, p, u, d):
        """A point at distance d < 0 inside a mesh: moved along the normal until it stands FACE_GAP
        outside (PUSHES tries), its velocity into the mesh removed. Returns (p, u, n, out): out is
        False where it is still inside (the caller respawns it)."""
        n = ti.Vector([0.0, 1.0, 0.0])
        for _ in ti.static(range(PUSHES)):
            if d < 0.0:
                n = self.normal(p)
                p = p + n * (FACE_GAP - d)
                un = u.dot(n)
                if un < 0.0:
                    u = u - un * n
                d = self.distance(p)
        return p, u, n, d >= 0.0
