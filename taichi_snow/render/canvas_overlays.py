"""The canvas's overlays, rasterised per element, never per pixel over particles: the domain's 12
edges, the air particles, the snow (the snowfall look's soft blobs with a streak along the velocity,
or the seed's hard discs and velocity vectors) and the grid wind's arrows. Each writes *coverage*
into its own integer layer with `atomic_max` (order independent, so a multi-threaded run gives
bit-identical images); `_composite` blends the layers over the opaque background in a fixed order.
A mixin of CanvasRenderer (render/canvas.py), whose buffers (cov, depth, tile_*) it uses.
"""
import numpy as np
import taichi as ti

from ..runtime import fill
from . import palette
from .camera import FAR, NEAR
from .wind_arrows import LEVELS, wind_slice

# Coverage layers, blended in this order over the opaque background.
WIRE, AIR_FIXED, AIR_FREE, SNOW, VECTOR, WIND = range(6)
N_LAYERS = 6
# colour and peak opacity of each layer (the WIND layer's colour comes from its tag)
LAYER_COLOUR = (palette.FRAME, palette.FIXED_AIR, palette.FREE_AIR, palette.SNOW, palette.VECTOR, palette.WIND_FAST)
LAYER_ALPHA = (0.55, 0.95, 0.95, 1.0, 0.85, 1.0)
FULL = 65535                    # coverage quantum: a fully covered pixel
# The WIND layer keeps coverage x TAGS + tag (tag: the speed level 0..LEVELS-1, or OUTLINE), so the
# atomic max keeps the most covering arrow and, on a tie, the fastest: any order gives the same image.
TAGS = 256
OUTLINE = TAGS - 1
WIND_PX = 2.0                   # the wind arrows' width in pixels (other lines: 1), as GGUI's WIND_WIDTH
MAX_DISC_PX = 40.0              # a flake right at the lens is capped to this radius
MAX_LINE_STEPS = 8192
TILE = 8                        # pixels per side of a tile of the coarse depth buffer
# the snowfall look's flakes (not --vectors): a soft blob (1 - s^2)^2 of FLAKE_SOFT x the flake's
# projected radius, at least FLAKE_MIN_PX (a smaller flake is as much fainter as its area is
# smaller), faded by the haze, and drawn along the streak its velocity makes in EXPOSURE seconds
FLAKE_SOFT = 0.5               # x RenderOptions.snow_size: the blob's reach, metres
FLAKE_MIN_PX = 1.25
FLAKE_PEAK = 0.85
EXPOSURE = 0.035                # s
STREAK_FADE = 0.35              # the streak's tail end keeps this share of the head's brightness
MAX_STREAK_PX = 48.0


class Overlays:
    @ti.func
    def _plot(self, layer, x: ti.i32, y: ti.i32, w, tag):
        if 0 <= x < self.width and 0 <= y < self.height and w > 0.0:
            q = ti.cast(ti.min(w, 1.0) * FULL + 0.5, ti.i32)
            if layer == WIND:
                q = q * TAGS + tag
            if self.cov[layer, y, x] < q:                  # a cheap read skips most atomics
                ti.atomic_max(self.cov[layer, y, x], q)

    @ti.func
    def _visible(self, in_front, z, ii, jj):
        """Whether an element at view depth z shows at pixel (ii, jj): in front of the whole area's
        tiles (in_front), or else in front of that pixel's depth."""
        visible = in_front
        if not in_front:
            visible = z < self.depth[ii, jj]
        return visible

    @ti.func
    def _project(self, p, cam, right, up, fwd, focal):
        """World point p seen from the camera: (p - cam, its view z, pixel x, pixel y)."""
        d = p - cam
        z = d.dot(fwd)
        return d, z, 0.5 * self.width + focal * d.dot(right) / z, 0.5 * self.height - focal * d.dot(up) / z

    @ti.func
    def _disc(self, layer, p, radius, cam, right, up, fwd, focal, cull: ti.template()):
        """Splat a soft disc of `radius` metres at world point p, depth tested against the background.

        Per-pixel depth reads are skipped where the flake lies in front of the nearest opaque surface
        of every tile it touches (the common case). With `cull`, tiles whose pixels are all fully
        covered already are counted, and a disc touching only such tiles is skipped: it could not
        change the max, so the image stays the same whatever the order, only cheaper when dense.
        """
        d, z, x, y = self._project(p, cam, right, up, fwd, focal)
        if NEAR < z < FAR:                                # also false for NaN
            W, H = self.width, self.height
            r = ti.min(ti.max(radius * focal / z, 1.0), MAX_DISC_PX)
            soft = 1.0 + 0.12 * r                         # edge width, px: anti-aliased, a little soft
            reach = r + 0.5 * soft
            if x + reach > 0.0 and x - reach < W and y + reach > 0.0 and y - reach < H:
                j0 = ti.max(ti.cast(ti.floor(x - reach), ti.i32), 0)
                j1 = ti.min(ti.cast(ti.floor(x + reach), ti.i32), W - 1)
                i0 = ti.max(ti.cast(ti.floor(y - reach), ti.i32), 0)
                i1 = ti.min(ti.cast(ti.floor(y + reach), ti.i32), H - 1)
                zmin = FAR
                todo = not ti.static(cull)
                for a in range(i0 // TILE, i1 // TILE + 1):
                    for b in range(j0 // TILE, j1 // TILE + 1):
                        zmin = ti.min(zmin, self.tile_depth[a, b])
                        if ti.static(cull):
                            cap = (ti.min(H, (a + 1) * TILE) - a * TILE) * (ti.min(W, (b + 1) * TILE) - b * TILE)
                            if self.tile_full[a, b] < cap:
                                todo = True
                if todo:
                    in_front = z < zmin
                    inv_soft = 1.0 / soft
                    for ii in range(i0, i1 + 1):
                        dy = ii + 0.5 - y
                        for jj in range(j0, j1 + 1):
                            if self._visible(in_front, z, ii, jj):
                                dx = jj + 0.5 - x
                                c = ti.min(ti.max((r - ti.sqrt(dx * dx + dy * dy)) * inv_soft + 0.5, 0.0), 1.0)
                                q = ti.cast(c * FULL + 0.5, ti.i32)
                                if self.cov[layer, ii, jj] < q:       # a cheap read skips most atomics
                                    old = ti.atomic_max(self.cov[layer, ii, jj], q)
                                    if ti.static(cull):
                                        if q == FULL and old < FULL:  # exactly one thread fills a pixel
                                            ti.atomic_add(self.tile_full[ii // TILE, jj // TILE], 1)

    @ti.kernel
    def _tiles(self):
        """The nearest opaque depth of each TILE x TILE block of pixels."""
        for a, b in self.tile_depth:
            m = FAR
            for u in range(TILE):
                for v in range(TILE):
                    i, j = a * TILE + u, b * TILE + v
                    if i < self.height and j < self.width:
                        m = ti.min(m, self.depth[i, j])
            self.tile_depth[a, b] = m
            self.tile_full[a, b] = 0

    @ti.func
    def _line(self, a, b, layer, tag, bias, cam, right, up, fwd, focal, width: ti.template()):
        """Rasterise the world segment a-b (Wu-style DDA, `width` px: each pixel across weighted by its
        overlap with the line's [centre - width / 2, centre + width / 2]; at width 1, two pixels),
        depth tested against the background with a relative `bias`; clipped at the near plane and the
        screen, so a segment costs at most its visible length in pixels."""
        za = (a - cam).dot(fwd)
        zb = (b - cam).dot(fwd)
        finite = ti.abs(za) < FAR and ti.abs(zb) < FAR       # false for NaN and infinities too
        if finite and (za > NEAR or zb > NEAR):
            if za <= NEAR:                                 # clip at the near plane
                a = a + (b - a) * ((NEAR - za) / (zb - za))
                za = NEAR
            elif zb <= NEAR:
                b = b + (a - b) * ((NEAR - zb) / (za - zb))
                zb = NEAR
            W, H = self.width, self.height
            da, db = a - cam, b - cam
            xa = 0.5 * W + focal * da.dot(right) / za
            ya = 0.5 * H - focal * da.dot(up) / za
            xb = 0.5 * W + focal * db.dot(right) / zb
            yb = 0.5 * H - focal * db.dot(up) / zb
            # clip to the screen (Liang-Barsky); 1/z stays linear in screen space
            s0, s1 = 0.0, 1.0
            ex, ey = xb - xa, yb - ya
            ok = True
            for k in ti.static(range(4)):
                pk = -ex if k == 0 else (ex if k == 1 else (-ey if k == 2 else ey))
                qk = (xa + 2.0) if k == 0 else ((W + 2.0 - xa) if k == 1 else ((ya + 2.0) if k == 2 else (H + 2.0 - ya)))
                if ti.abs(pk) < 1e-12:
                    if qk < 0.0:
                        ok = False
                else:
                    r = qk / pk
                    if pk < 0.0:
                        s0 = ti.max(s0, r)
                    else:
                        s1 = ti.min(s1, r)
            if ok and s0 <= s1 and ex * ex + ey * ey >= 0.25:     # shorter than half a pixel: nothing
                ia, ib = 1.0 / za, 1.0 / zb
                x0, y0 = xa + s0 * ex, ya + s0 * ey
                x1, y1 = xa + s1 * ex, ya + s1 * ey
                i0, i1 = ia + s0 * (ib - ia), ia + s1 * (ib - ia)
                lx, ly = x1 - x0, y1 - y0
                steep = ti.abs(ly) > ti.abs(lx)
                n = ti.min(ti.cast(ti.ceil(ti.max(ti.abs(lx), ti.abs(ly))), ti.i32) + 1, MAX_LINE_STEPS)
                for k in range(n):
                    s = 0.0 if n == 1 else k / (n - 1.0)
                    x = x0 + s * lx
                    y = y0 + s * ly
                    z = 1.0 / (i0 + s * (i1 - i0))
                    major = ti.cast(ti.floor(y if steep else x), ti.i32)
                    m = (x if steep else y) - 0.5 * width
                    m0 = ti.floor(m)
                    f = m - m0
                    for side in ti.static(range(int(np.ceil(width)) + 1)):
                        minor = ti.cast(m0, ti.i32) + side
                        w = 0.0
                        if ti.static(width == 1):
                            w = (1.0 - f) if side == 0 else f
                        else:
                            w = ti.min(m + width, m0 + side + 1.0) - ti.max(m, m0 + side)
                        px = minor if steep else major
                        py = major if steep else minor
                        if 0 <= px < W and 0 <= py < H:
                            if z <= self.depth[py, px] * (1.0 + bias):
                                self._plot(layer, px, py, w, tag)

    @ti.kernel
    def _wire(self, cam: ti.math.vec3, right: ti.math.vec3, up: ti.math.vec3, fwd: ti.math.vec3, focal: float):
        for e in range(12):
            self._line(self.edges[e, 0], self.edges[e, 1], WIRE, 0, 0.01, cam, right, up, fwd, focal, 1)

    @ti.kernel
    def _air(self, cam: ti.math.vec3, right: ti.math.vec3, up: ti.math.vec3, fwd: ti.math.vec3, focal: float,
             radius: float, n_free: ti.i32, fixed_hi: ti.i32):
        """Free air [0, n_free) red, fixed air [n_free, fixed_hi) purple (geometry.air_ranges)."""
        for q in range(fixed_hi):
            layer = AIR_FREE if q < n_free else AIR_FIXED
            self._disc(layer, ti.cast(self.air_pos[q], float), radius, cam, right, up, fwd, focal, False)

    @ti.kernel
    def _snow(self, cam: ti.math.vec3, right: ti.math.vec3, up: ti.math.vec3, fwd: ti.math.vec3, focal: float,
              radius: float):
        for q in range(self.n_snow):
            self._disc(SNOW, ti.cast(self.snow_pos[q], float), radius, cam, right, up, fwd, focal, True)

    @ti.func
    def _flake(self, p, v, radius, peak0, exposure, cam, right, up, fwd, focal):
        """A flake in the snowfall look: a soft blob, fainter with the haze and, moving, drawn along
        the streak from p back to p - v EXPOSURE (its tail fading to STREAK_FADE), into SNOW."""
        d, z, x, y = self._project(p, cam, right, up, fwd, focal)
        if NEAR < z < FAR:                                # also false for NaN
            W, H = self.width, self.height
            r = radius * focal / z
            R = ti.min(ti.max(r, FLAKE_MIN_PX), MAX_DISC_PX)
            peak = peak0 * ti.min(r / R, 1.0) ** 2
            peak *= ti.exp(-d.norm() / ti.static(palette.HAZE_SIDES * (self.size[0] + self.size[1] + self.size[2])))
            tail = p - v * exposure
            sx, sy = 0.0, 0.0                             # the streak on the screen, head to tail
            dt_ = tail - cam
            zt = dt_.dot(fwd)
            if zt > NEAR:
                sx = 0.5 * W + focal * dt_.dot(right) / zt - x
                sy = 0.5 * H - focal * dt_.dot(up) / zt - y
            L = ti.sqrt(sx * sx + sy * sy)
            if L > MAX_STREAK_PX:
                sx, sy, L = sx * (MAX_STREAK_PX / L), sy * (MAX_STREAK_PX / L), MAX_STREAK_PX
            peak *= 2.0 * R / (2.0 * R + 0.5 * L)         # the light spread along the streak
            xa, xb = ti.min(x, x + sx) - R, ti.max(x, x + sx) + R
            ya, yb = ti.min(y, y + sy) - R, ti.max(y, y + sy) + R
            if xb > 0.0 and xa < W and yb > 0.0 and ya < H and peak * FULL >= 0.5:
                j0 = ti.max(ti.cast(ti.floor(xa), ti.i32), 0)
                j1 = ti.min(ti.cast(ti.floor(xb), ti.i32), W - 1)
                i0 = ti.max(ti.cast(ti.floor(ya), ti.i32), 0)
                i1 = ti.min(ti.cast(ti.floor(yb), ti.i32), H - 1)
                zmin = FAR
                for a in range(i0 // TILE, i1 // TILE + 1):
                    for b in range(j0 // TILE, j1 // TILE + 1):
                        zmin = ti.min(zmin, self.tile_depth[a, b])
                in_front = z < zmin
                inv_l2 = 1.0 / ti.max(L * L, 1e-12)
                inv_r2 = 1.0 / (R * R)
                for ii in range(i0, i1 + 1):
                    py = ii + 0.5 - y
                    for jj in range(j0, j1 + 1):
                        if self._visible(in_front, z, ii, jj):
                            px = jj + 0.5 - x
                            u = 0.0
                            if L > 1e-6:
                                u = ti.min(ti.max((px * sx + py * sy) * inv_l2, 0.0), 1.0)
                            ex, ey = px - u * sx, py - u * sy
                            s2 = (ex * ex + ey * ey) * inv_r2
                            if s2 < 1.0:
                                c = peak * (1.0 - s2) ** 2 * (1.0 - (1.0 - STREAK_FADE) * u)
                                q = ti.cast(c * FULL + 0.5, ti.i32)
                                if self.cov[SNOW, ii, jj] < q:        # a cheap read skips most atomics
                                    ti.atomic_max(self.cov[SNOW, ii, jj], q)

    @ti.kernel
    def _flakes(self, cam: ti.math.vec3, right: ti.math.vec3, up: ti.math.vec3, fwd: ti.math.vec3, focal: float,
                radius: float, peak: float, exposure: float):
        for q in range(self.n_snow):
            self._flake(ti.cast(self.snow_pos[q], float), ti.cast(self.snow_vel[q], float), radius, peak, exposure,
                        cam, right, up, fwd, focal)

    @ti.kernel
    def _vectors(self, cam: ti.math.vec3, right: ti.math.vec3, up: ti.math.vec3, fwd: ti.math.vec3, focal: float,
                 scale: float):
        for q in range(self.n_snow):
            p = ti.cast(self.snow_pos[q], float)
            v = ti.cast(self.snow_vel[q], float)
            self._line(p, p + v * scale, VECTOR, 0, 0.005, cam, right, up, fwd, focal, 1)

    @ti.kernel
    def _wind(self, cam: ti.math.vec3, right: ti.math.vec3, up: ti.math.vec3, fwd: ti.math.vec3, focal: float,
              n: ti.i32):
        """The grid wind's arrows and the slice's outline (wind.wind_slice), tagged by speed level."""
        for q in range(n):
            self._line(self.wind_seg[q, 0], self.wind_seg[q, 1], WIND, self.wind_tag[q], 0.005,
                       cam, right, up, fwd, focal, WIND_PX)

    # ---------------------------------------------------------------- 3. composite
    @ti.kernel
    def _composite(self, out: ti.types.ndarray(dtype=ti.types.vector(3, ti.u8), ndim=2), layers: ti.i32):
        for i, j in self.colour:
            c = self.colour[i, j]
            for l in ti.static(range(N_LAYERS)):
                if layers & (1 << l):
                    if ti.static(l == WIND):
                        v = self.cov[l, i, j]
                        a = (v // TAGS) * (LAYER_ALPHA[l] / FULL)
                        tag = v % TAGS
                        s = ti.min(tag / (LEVELS - 1.0), 1.0)
                        col = ti.Vector(palette.WIND_SLOW) * (1.0 - s) + ti.Vector(palette.WIND_FAST) * s
                        if tag == OUTLINE:
                            col = ti.Vector(palette.FRAME)
                        c = c * (1.0 - a) + col * a
                    else:
                        a = self.cov[l, i, j] * (LAYER_ALPHA[l] / FULL)
                        c = c * (1.0 - a) + ti.Vector(LAYER_COLOUR[l]) * a
            c = ti.min(ti.max(c, 0.0), 1.0)          # (max, min of NaN give 0 or 1 here, never NaN)
            out[i, j] = ti.cast(c * 255.0 + 0.5, ti.u8)


    def _upload_wind(self, options) -> int:
        """This frame's slice into the wind buffers; returns its segments."""
        height = self.default_slice if options.slice_height is None else float(options.slice_height)
        ws = self.last_slice = wind_slice(self._wind_source(), self.size, height)
        n = len(ws["segments"])
        seg = np.zeros((self.wind_capacity, 2, 3))
        seg[:n] = ws["segments"]
        tag = np.full(self.wind_capacity, OUTLINE, np.int32)
        tag[:n] = np.where(ws["level"] < 0.0, OUTLINE, np.rint(np.clip(ws["level"], 0.0, 1.0) * (LEVELS - 1)))
        fill(self.wind_seg, seg)
        fill(self.wind_tag, tag)
        return n
