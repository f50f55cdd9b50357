"""The canvas's snow cover (render/cover_shape.py's data): on box scenes, `_cover_hit` marches a ray through
the thin slab above each surface level and finds where it enters the height field (the bilinear blend
of the column centres on that surface only); on scenes with meshes or terrain, `_decal` gives the snow
on whatever upward surface a ray met. A mixin of CanvasRenderer (render/canvas.py).
"""
import numpy as np
import taichi as ti

from ..runtime import fill
from .camera import FAR, NEAR
from .cover_shape import slabs

COVER_STEP = 0.35               # the cover's slabs are marched in steps of this many columns ...
MAX_COVER_STEPS = 96            # ... at most this many per slab and ray,
COVER_REDRAW = 2e-3             # m: the background is redrawn once a column's depth has changed this much
COVER_BISECT = 6                # and the crossing refined by this many bisections


class CoverRays:
    @ti.func
    def _decal_depth(self, x, z, level):
        """Metres of snow at (x, z) on a surface at height `level`: the bilinear blend of the four
        nearest column centres over those whose surface (cover_rbase) lies within the cover's `same`
        of it (renormalised); -1 where none does or off the footprint."""
        cv = self.cover
        depth = -1.0
        if 0.0 <= x <= self.size[0] and 0.0 <= z <= self.size[2]:
            acc, wsum = self._blend(x, z, level, self.cover_rbase)
            if wsum > 1e-6:
                depth = acc / wsum * ti.static(cv.dq)
        return depth

    @ti.func
    def _decal(self, p, n):
        """The snow on the surface point p (normal n, upward): its depth (<= 0: none) and the normal
        of its top, the surface's slope plus the depth's gradient over half a column either side
        (each sample on the surface's tangent plane)."""
        depth = self._decal_depth(p[0], p[2], p[1])
        ns = n
        if depth > 0.0:
            hx, hz = -n[0] / n[1], -n[2] / n[1]             # the surface's slope
            e = ti.static(self.decal_step)
            gx, gz = 0.0, 0.0
            for q in ti.static(range(4)):                   # +x, -x, +z, -z
                sgn = 1.0 - 2.0 * (q % 2)
                ox = e * sgn if q < 2 else 0.0
                oz = e * sgn if q >= 2 else 0.0
                dq = self._decal_depth(p[0] + ox, p[2] + oz, p[1] + hx * ox + hz * oz)
                v = dq if dq >= 0.0 else depth
                if q < 2:
                    gx += sgn * v
                else:
                    gz += sgn * v
            ns = ti.Vector([-(hx + gx / (2.0 * e)), 1.0, -(hz + gz / (2.0 * e))]).normalized()
        return depth, ns

    # ---------------------------------------------------------------- the snow cover (render/cover_shape.py)
    @ti.func
    def _blend(self, x, z, level, bases: ti.template()):
        """(acc, wsum): the bilinear weights of the four column centres nearest (x, z) whose surface
        (`bases`) lies within the cover's `same` of `level`, summed, and their quanta so weighted."""
        cv = self.cover
        fx = x / ti.static(cv.cell[0]) - 0.5
        fz = z / ti.static(cv.cell[1]) - 0.5
        i0 = ti.cast(ti.floor(fx), ti.i32)
        k0 = ti.cast(ti.floor(fz), ti.i32)
        tx, tz = fx - i0, fz - k0
        acc, wsum = 0.0, 0.0
        for di, dk in ti.static(((0, 0), (1, 0), (0, 1), (1, 1))):
            i = ti.min(ti.max(i0 + di, 0), ti.static(cv.shape[0] - 1))
            k = ti.min(ti.max(k0 + dk, 0), ti.static(cv.shape[1] - 1))
            w = (tx if di else 1.0 - tx) * (tz if dk else 1.0 - tz)
            if ti.abs(ti.cast(bases[i, k], float) - level) <= ti.static(cv.same):
                acc += w * ti.cast(cv.top[i, k], float)
                wsum += w
        return acc, wsum

    @ti.func
    def _cover_depth(self, x, z, level):
        """Metres of snow at (x, z) on the surface at height `level`: the bilinear blend of the four
        nearest column centres, over those on that surface only (renormalised); -1 where (x, z)'s
        column is on another surface or outside the footprint."""
        cv = self.cover
        depth = -1.0
        if 0.0 <= x <= self.size[0] and 0.0 <= z <= self.size[2]:
            c = cv.column(ti.Vector([x, 0.0, z]))
            if ti.abs(ti.cast(cv.base[c], float) - level) <= ti.static(cv.same):
                acc, wsum = self._blend(x, z, level, cv.base)
                depth = acc / ti.max(wsum, 1e-6) * ti.static(cv.dq)
        return depth

    @ti.func
    def _cover_gap(self, p, level):
        """How far p stands above the snow on the surface at `level` (<= 0: in it); 1 off that surface
        or where it holds no snow."""
        dep = self._cover_depth(p[0], p[2], level)
        f = 1.0
        if dep > 0.0:
            f = p[1] - (level + dep)
        return f, dep

    @ti.func
    def _cover_hit(self, cam, d, t_max, boxes):
        """The first point of cam + t d, t < t_max, inside the snow: each surface's slab (its level
        `slab_level` up to its deepest column's top, `slab_top`) is marched in steps of COVER_STEP
        columns and the crossing refined by COVER_BISECT bisections (one loop: one copy of the code).
        Returns t (FAR: none), the depth there, the slab and the normal (the height field's
        gradient over half a column either side). The slabs of roofs only while boxes are drawn."""
        tc, depth, which, hit_level = FAR, 0.0, 0, 0.0
        n = ti.Vector([0.0, 1.0, 0.0])
        step = ti.static(self.cover_step)
        for s in range(ti.static(len(self.cover_levels))):
            level = self.slab_level[s]
            hi = self.slab_top[s]
            if hi > level and (boxes != 0 or level <= ti.static(self.cover.same)):
                t0, t1 = NEAR, ti.min(t_max, tc)
                if ti.abs(d[1]) > 1e-12:
                    ta, tb = (level - cam[1]) / d[1], (hi - cam[1]) / d[1]
                    t0, t1 = ti.max(t0, ti.min(ta, tb)), ti.min(t1, ti.max(ta, tb))
                elif not (level <= cam[1] <= hi):
                    t1 = -1.0
                for a in ti.static((0, 2)):                  # and over the footprint
                    if ti.abs(d[a]) > 1e-12:
                        ta, tb = -cam[a] / d[a], (self.size[a] - cam[a]) / d[a]
                        t0, t1 = ti.max(t0, ti.min(ta, tb)), ti.min(t1, ti.max(ta, tb))
                    elif not (0.0 <= cam[a] <= self.size[a]):
                        t1 = -1.0
                if t0 <= t1:
                    reach = (t1 - t0) * ti.sqrt(d[0] * d[0] + d[2] * d[2])
                    m = ti.max(ti.min(ti.cast(ti.ceil(reach / step), ti.i32), MAX_COVER_STEPS), 1)
                    found = False
                    lo_t, hi_t = t0, t0
                    halvings = 0
                    for k in range(m + 1 + COVER_BISECT):
                        t = t0 + (t1 - t0) * (k / m)
                        if found:
                            t = 0.5 * (lo_t + hi_t)
                        f, _ = self._cover_gap(cam + t * d, level)
                        if not found:
                            if f <= 0.0:
                                found, hi_t = True, t
                                if k == 0:
                                    break
                            else:
                                lo_t = t
                                if k == m:
                                    break
                        else:
                            if f <= 0.0:
                                hi_t = t
                            else:
                                lo_t = t
                            halvings += 1
                            if halvings == COVER_BISECT:
                                break
                    if found:
                        tc, which, hit_level = hi_t, s, level
        if tc < FAR:
            p = cam + tc * d
            depth = ti.max(self._cover_depth(p[0], p[2], hit_level), 0.0)
            e = ti.static(0.5 * self.cover_step / COVER_STEP)
            gx, gz = 0.0, 0.0
            for q in range(4):                              # +x, -x, +z, -z
                sgn = 1.0 - 2.0 * (q % 2)
                ox = e * sgn if q < 2 else 0.0
                oz = e * sgn if q >= 2 else 0.0
                dq = self._cover_depth(p[0] + ox, p[2] + oz, hit_level)
                v = dq if dq >= 0.0 else depth
                if q < 2:
                    gx += sgn * v
                else:
                    gz += sgn * v
            n = ti.Vector([-gx / (2.0 * e), 1.0, -gz / (2.0 * e)]).normalized()
        return tc, depth, which, n


    def _cover_frame(self):
        """This frame's cover into slab_top; returns a key that changes when the cover has changed
        by COVER_REDRAW somewhere since the background was last drawn (a cover growing a little each
        step would otherwise redraw the whole background every frame, ~2/3 of a frame's time)."""
        top = self.cover.top.to_numpy()
        if not self.solid:                     # (with meshes or terrain no slab is marched)
            slab = slabs(self.cover_levels, self._cover_base, top * self.cover.dq, self.cover.same)
            if self._slab_filled is None or not np.array_equal(slab, self._slab_filled):
                fill(self.slab_top, slab)      # current for any redraw (a moved camera redraws too)
                self._slab_filled = slab
        if self._cover_key is None or np.abs(top.astype(np.int64) - self._cover_key[1]).max() * self.cover.dq \
                >= COVER_REDRAW:
            self._cover_key = (self._cover_key[0] + 1 if self._cover_key else 0, top.astype(np.int64))
        return self._cover_key[0]
