"""The canvas's rays against the meshes and the terrain (render/shapes.py): the triangles sit in a
bounding volume hierarchy (render/bvh.py) that `_walk` descends nearer child first, for the nearest
hit and, with `any_hit`, for the sun's shadow rays. A mixin of CanvasRenderer (render/canvas.py),
whose fields (node_*, tri_*) it reads; compiled in only for scenes with meshes or terrain.
"""
import taichi as ti

from . import bvh
from .camera import FAR
from .shapes import MESH

TRI_EPS = 1e-5                  # barycentric slack: neighbouring triangles overlap, no pinholes on edges
STACK = bvh.MAX_DEPTH           # the triangle hierarchy's walk keeps at most this many nodes


class SolidRays:
    @ti.func
    def _tri_hit(self, o, d, q, tmin, tmax):
        """(t, u, v) where the ray o + t d crosses triangle q (Moller-Trumbore, both sides, TRI_EPS of
        slack at the edges); t = FAR unless tmin < t < tmax."""
        e1, e2 = self.tri_e1[q], self.tri_e2[q]
        pv = d.cross(e2)
        det = e1.dot(pv)
        t, u, v = FAR, 0.0, 0.0
        if ti.abs(det) > 1e-12:
            inv = 1.0 / det
            tv = o - self.tri_p0[q]
            u = tv.dot(pv) * inv
            if -TRI_EPS <= u <= 1.0 + TRI_EPS:
                qv = tv.cross(e1)
                v = d.dot(qv) * inv
                if v >= -TRI_EPS and u + v <= 1.0 + TRI_EPS:
                    tt = e2.dot(qv) * inv
                    if tmin < tt < tmax:
                        t = tt
        return t, u, v

    @ti.func
    def _node_span(self, o, inv, k):
        """Entry and exit t of the ray (o, 1 / d = inv) through node k's box."""
        t0 = (self.node_lo[k] - o) * inv
        t1 = (self.node_hi[k] - o) * inv
        tn = ti.max(ti.max(ti.min(t0[0], t1[0]), ti.min(t0[1], t1[1])), ti.min(t0[2], t1[2]))
        tf = ti.min(ti.min(ti.max(t0[0], t1[0]), ti.max(t0[1], t1[1])), ti.max(t0[2], t1[2]))
        return tn, tf

    @ti.func
    def _walk(self, o, d, tmin, tmax, boxes, any_hit: ti.template()):
        """The nearest triangle the ray o + t d meets with tmin < t < tmax (with any_hit: the first
        found), the mesh buildings only while `boxes` (the buildings) are drawn: (t, triangle or -1,
        u, v). The hierarchy (bvh.py) is walked nearer child first; a node is skipped once its entry
        lies beyond the nearest hit so far."""
        inv = ti.Vector([1.0 / (d[a] if ti.abs(d[a]) > 1e-12 else 1e-12) for a in ti.static(range(3))])
        best, hit, bu, bv = tmax, -1, 0.0, 0.0
        stack = ti.Vector([0] * STACK)
        entry = ti.Vector([0.0] * STACK)
        sp = 0
        node = -1
        tn, tf = self._node_span(o, inv, 0)
        if tn <= tf and tf > tmin and tn < best:
            node = 0
        while node >= 0:
            nxt = -1
            count = self.node_n[node]
            if count > 0:
                first = self.node_a[node]
                for q in range(first, first + count):
                    if boxes != 0 or self.tri_kind[q] != MESH:
                        t, u, v = self._tri_hit(o, d, q, tmin, best)
                        if t < best:
                            best, hit, bu, bv = t, q, u, v
            else:
                left, right = node + 1, self.node_a[node]
                ln, lf = self._node_span(o, inv, left)
                rn, rf = self._node_span(o, inv, right)
                go_l = ln <= lf and lf > tmin and ln < best
                go_r = rn <= rf and rf > tmin and rn < best
                if go_l and go_r:
                    near, far, t_far = left, right, rn
                    if rn < ln:
                        near, far, t_far = right, left, ln
                    stack[sp] = far
                    entry[sp] = t_far
                    sp += 1
                    nxt = near
                elif go_l:
                    nxt = left
                elif go_r:
                    nxt = right
            if ti.static(any_hit):
                if hit >= 0:
                    nxt, sp = -1, 0
            while nxt < 0 and sp > 0:
                sp -= 1
                if entry[sp] < best:
                    nxt = stack[sp]
            node = nxt
        return best, hit, bu, bv
