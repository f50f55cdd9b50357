"""The offscreen renderer: Taichi kernels draw a Simulation into an image, on any backend (no GGUI/Vulkan).

One frame, composed in this order (all in kernels; Python only picks which kernels run):

1. ``_background``: one thread per pixel casts a ray through the pixel centre, finds the nearest
   surface (``_nearest``) and shades it with that surface's function: ``_sky`` (a gradient by the
   ray's elevation), ``_ground`` (the plane y = 0: a subtle grid every lattice spacing over the
   domain footprint, a darker plane beyond, fading into the horizon), ``_box`` (the buildings, slab
   method, Lambert shading with a fixed sun plus ambient) and ``_sphere`` (the movers, analytic, with
   a highlight), with the buildings' and movers' shadows on everything. In a scene with a snow
   cover (render/cover.py), ``_cover_hit`` then marches the ray through the thin slab above each
   surface level (the ground, each roof height; as thick as that level's deepest column) up to the
   surface hit, finds where it enters the height field (the bilinear blend of the column centres on
   that surface only) and shades the snow by the field's gradient, with shadows, over the surface's
   colour by the cover's opacity. It writes the opaque colour, the depth (view z: the distance along
   the camera's forward axis) and the surface id.
   ``_antialias`` then shades the pixels on an edge between surfaces with 4 rays.
   In a scene with mesh buildings or a terrain (render/shapes.py) ``_shade_solid`` does this instead:
   the triangles of both (the terrain's with its skirt) sit in a BVH (render/bvh.py) that
   ``_walk`` descends for the nearest hit and for the sun's shadow rays; the terrain is shaded as the
   ground (its grid, by its interpolated normal), a mesh face as a box face, and the cover is drawn
   on the upward surface the ray meets (``_decal``: its depth there and the slope of its top, no
   slab march; the columns' bases lifted onto the terrain by cover.render_base). Compiled in only
   for such scenes (ti.static), so any other scene renders the same bytes as before.
2. Overlays rasterised per element, never per pixel over particles: the domain's 12 edges, air
   particles (red free, purple fixed: ``geometry.air_ranges``), the snow (the snowfall look: soft
   blobs with a streak along the velocity, fading with the haze, ``_flake``; the seed's look,
   ``show_vectors``: hard discs, ``_disc``, and the velocity vectors) and, on
   grid air, the wind's arrows on a slice (``wind.wind_slice``, coloured by speed). Each writes
   *coverage* into its own integer layer with ``atomic_max``; max is order independent, so a
   multi-threaded run gives bit-identical images.
3. ``_composite``: the layers are blended over the opaque colour in a fixed order and converted to
   uint8, row 0 at the top.

The two looks also differ in the fog: the seed's light fog (palette.FOG_SIDES) or the snowfall's haze
(palette.HAZE_SIDES); the background is kept between frames while the camera, the buildings, the
spheres, the look and the cover are unchanged (so a growing cover redraws it every frame).

What is drawn (boxes, frame, mover spheres, which air) comes from ``geometry`` and the colours from
``palette``, which the GGUI renderer shares. The buffers live in one SNode tree that ``close()`` frees.

The depth test everywhere compares view z; the ray cast uses the direction
forward + sx * right + sy * up, whose forward component is 1, so its ray parameter *is* view z.
"""
import numpy as np
import taichi as ti

from .. import runtime
from ..runtime import fill
from . import bvh, palette
from .cover import COVER_UP, FULL_DEPTH, cover_of, render_base, slabs, surfaces
from .geometry import (AIR_RADIUS, MoverSpheres, air_particles, air_ranges, building_boxes, flake_scale,
                       frame_edges)
from .options import RenderOptions, check_size
from .shapes import MESH, SKIRT, TERRAIN, Shapes
from .wind import LEVELS, capacity, default_slice_height, grid_wind, wind_slice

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

NEAR = 0.05                     # metres; nothing nearer the camera than this is drawn
FAR = 1e30
MAX_DISC_PX = 40.0              # a flake right at the lens is capped to this radius
MAX_LINE_STEPS = 8192
TILE = 8                        # pixels per side of a tile of the coarse depth buffer

# What a centre ray hit (the surface id adds which box face, which sphere, and whether in shadow);
# the last three only in scenes with meshes or terrain (render/shapes.py).
SKY_HIT, GROUND_HIT, BOX_HIT, SPHERE_HIT, TERRAIN_HIT, SKIRT_HIT, MESH_HIT = range(7)
MESH_ID = 1 << 21               # a mesh face's surface id: MESH_ID + its plane's id (shapes.triangles)
COVERED_ID = 1 << 23            # added to the surface id where the snow on it is mostly opaque
TRI_EPS = 1e-5                  # barycentric slack: neighbouring triangles overlap, no pinholes on edges
STACK = bvh.MAX_DEPTH           # the triangle hierarchy's walk keeps at most this many nodes
SKY_ELEVATION = 0.5             # the sky reaches its top colour at this sine of the elevation
GRID_WIDTH = 0.03               # their least width, in spacings
GRID_FADE = 0.35                # they fade out where a pixel covers this many spacings of ground
GROUND_SUN = 0.45               # the open ground's shade is 1 - GROUND_SUN out of the sun, 1 in it
SPECULAR, SPECULAR_POWER = 0.45, 40     # the movers' highlight
SHADOW_BIAS = 1e-3              # shadow rays start this far (relative) off the surface
COVER_STEP = 0.35               # the cover's slabs are marched in steps of this many columns ...
MAX_COVER_STEPS = 96            # ... at most this many per slab and ray,
COVER_REDRAW = 2e-3             # m: the background is redrawn once a column's depth has changed this much
COVER_BISECT = 6                # and the crossing refined by this many bisections
# the snowfall look's flakes (not --vectors): a soft blob (1 - s^2)^2 of FLAKE_SOFT x the flake's
# projected radius, at least FLAKE_MIN_PX (a smaller flake is as much fainter as its area is
# smaller), faded by the haze, and drawn along the streak its velocity makes in EXPOSURE seconds
FLAKE_SOFT = 0.5               # x RenderOptions.snow_size: the blob's reach, metres
FLAKE_MIN_PX = 1.25
FLAKE_PEAK = 0.85
EXPOSURE = 0.035                # s
STREAK_FADE = 0.35              # the streak's tail end keeps this share of the head's brightness
MAX_STREAK_PX = 48.0


@ti.data_oriented
class CanvasRenderer:
    """Draws one Simulation. Its buffers live in one SNode tree (runtime.arena) that close() frees.

    `wind`: a function returning the grid's {"grid_vel", "grid_solid"} (wind.grid_wind's form) or
    None; by default the Simulation's own grid, read every frame the wind is shown."""

    def __init__(self, sim, width: int = 1280, height: int = 720, wind=None):
        check_size(width, height)
        self._wind_source = wind if wind is not None else (lambda: grid_wind(sim))
        grid = self._wind_source()
        self.wind_capacity = capacity(np.shape(grid["grid_vel"])) if grid is not None else 0
        self.default_slice = default_slice_height(sim.scene)
        self.last_slice = None               # what the last frame's slice was (wind.wind_slice's dict)
        self.sim = sim
        self.width, self.height = int(width), int(height)
        H, W = self.height, self.width
        scene = sim.scene
        self.size = tuple(float(s) for s in scene.domain.size)
        self.spacing = float(scene.domain.spacing)
        self.light = palette.SUN
        boxes = building_boxes(scene)
        self.n_boxes = len(boxes)
        self.cover = cover_of(sim)
        self.has_cover = self.cover is not None
        self.cover_levels = surfaces(self.cover.base.to_numpy(), self.cover.same) if self.has_cover else []
        self._cover_key = None
        self._slab_filled = None
        self._cover_base = self.cover.base.to_numpy() if self.has_cover else None
        self.cover_step = COVER_STEP * min(self.cover.cell) if self.has_cover else 0.0
        # meshes and terrain (render/shapes.py): only where the scene has them (self.solid) are they,
        # and the cover drawn on whatever surface a ray meets (_shade_solid), compiled in
        self.shapes = Shapes.of(sim)
        self.solid = self.shapes is not None
        self.has_terrain = self.solid and self.shapes.has_terrain
        if self.solid:
            tris, normals, kind, ident = self.shapes.triangles()
            tree = bvh.build(tris)
            o = tree["order"]
            tris, normals, kind, ident = tris[o], normals[o], kind[o], ident[o]
            self.n_tris, self.n_nodes = len(tris), len(tree["a"])
            if self.has_cover:
                self.cover_levels = []       # no slabs: the snow is drawn on the surface each ray meets
                rbase = render_base(self.cover, self.shapes)
                self.decal_step = 0.5 * min(self.cover.cell)      # the snow's gradient: half a column
        with runtime.arena() as self._arena:
            self.slab_level = runtime.field(float, max(1, len(self.cover_levels)))  # each surface's height
            self.slab_top = runtime.field(float, max(1, len(self.cover_levels)))    # ... and its snow's top
            if self.cover_levels:
                fill(self.slab_level, np.array(self.cover_levels))
            self.colour = runtime.vector(3, float, (H, W))      # opaque background
            self.depth = runtime.field(float, (H, W))           # view z of the opaque surface
            self.surface = runtime.field(ti.i32, (H, W))        # which surface the centre ray hit
            self.cov = runtime.field(ti.i32, (N_LAYERS, H, W))  # coverage of each overlay, 0..FULL
            tiles = (-(-H // TILE), -(-W // TILE))
            self.tile_depth = runtime.field(float, tiles)       # nearest opaque z per tile
            self.tile_full = runtime.field(ti.i32, tiles)       # fully snow-covered pixels per tile
            self.box_lo = runtime.vector(3, float, max(1, self.n_boxes))
            self.box_hi = runtime.vector(3, float, max(1, self.n_boxes))
            if self.n_boxes:
                fill(self.box_lo, np.array([lo for lo, _ in boxes]))
                fill(self.box_hi, np.array([hi for _, hi in boxes]))
            self.spheres = MoverSpheres(sim)
            self.edges = runtime.vector(3, float, (12, 2))
            fill(self.edges, frame_edges(self.size))
            self.wind_seg = runtime.vector(3, float, (max(1, self.wind_capacity), 2))
            self.wind_tag = runtime.field(ti.i32, max(1, self.wind_capacity))
            if self.solid:
                self.node_lo = runtime.vector(3, float, self.n_nodes)
                self.node_hi = runtime.vector(3, float, self.n_nodes)
                self.node_a = runtime.field(ti.i32, self.n_nodes)      # second child, or first triangle
                self.node_n = runtime.field(ti.i32, self.n_nodes)      # triangles in a leaf, 0 inside
                for f, v in ((self.node_lo, tree["lo"]), (self.node_hi, tree["hi"]), (self.node_a, tree["a"]),
                             (self.node_n, tree["n"])):
                    fill(f, v)
                self.tri_p0 = runtime.vector(3, float, self.n_tris)
                self.tri_e1 = runtime.vector(3, float, self.n_tris)
                self.tri_e2 = runtime.vector(3, float, self.n_tris)
                self.tri_vn = runtime.vector(3, float, (self.n_tris, 3))  # vertex normals
                self.tri_kind = runtime.field(ti.i32, self.n_tris)     # shapes.TERRAIN, SKIRT, MESH
                self.tri_id = runtime.field(ti.i32, self.n_tris)
                for f, v in ((self.tri_p0, tris[:, 0]), (self.tri_e1, tris[:, 1] - tris[:, 0]),
                             (self.tri_e2, tris[:, 2] - tris[:, 0]), (self.tri_vn, normals), (self.tri_kind, kind),
                             (self.tri_id, ident)):
                    fill(f, v)
                if self.has_cover:          # each column's surface, on the terrain (cover.render_base)
                    self.cover_rbase = runtime.field(float, self.cover.shape)
                    fill(self.cover_rbase, rbase)
        self.n_spheres = self.spheres.n
        self.sphere_c, self.sphere_rad = self.spheres.c, self.spheres.rad

        self._background_key = None          # camera, buildings and spheres of the last background
        self.n_snow = int(sim.snow.count)
        self.flake_scale = flake_scale(sim)
        self.snow_pos, self.snow_vel = sim.snow.pos, sim.snow.vel
        air = air_particles(sim)
        self.n_air = int(air.count) if air is not None else 0
        if air is not None:
            self.air_pos = air.pos
            self._air_shown = {b: air_ranges(sim.layout, b) for b in (False, True)}

    def close(self):
        """Free the renderer's buffers; it is unusable after."""
        self._arena.destroy()

    # ---------------------------------------------------------------- small device helpers
    @ti.func
    def _box_hit(self, o, d, lo, hi, tmin):
        """Entry t and face normal of the ray o + t d into the box [lo, hi]; t = FAR when missed."""
        tn, tf = -FAR, FAR
        axis = 0
        for a in ti.static(range(3)):
            da = d[a]
            if ti.abs(da) < 1e-12:
                if o[a] < lo[a] or o[a] > hi[a]:
                    tf = -FAR                       # parallel to and outside the slab
            else:
                t0 = (lo[a] - o[a]) / da
                t1 = (hi[a] - o[a]) / da
                if t0 > t1:
                    t0, t1 = t1, t0
                if t0 > tn:
                    tn = t0
                    axis = a
                tf = ti.min(tf, t1)
        t = FAR
        n = ti.Vector([0.0, 0.0, 0.0])
        if tn <= tf and tn > tmin:
            t = tn
            for a in ti.static(range(3)):
                if a == axis:
                    n[a] = -1.0 if d[a] > 0 else 1.0
        return t, n

    @ti.func
    def _sphere_hit(self, o, d, c, r, tmin):
        oc = o - c
        a = d.dot(d)
        b = oc.dot(d)
        cc = oc.dot(oc) - r * r
        disc = b * b - a * cc
        t = FAR
        if disc > 0.0:
            t0 = (-b - ti.sqrt(disc)) / a
            if t0 > tmin:
                t = t0
        return t

    @ti.func
    def _occluded(self, p, L, boxes: ti.i32):
        """Whether the ray from p towards the sun meets a building (if drawn) or a mover sphere."""
        hit = False
        if boxes != 0:
            for k in range(self.n_boxes):
                t, _ = self._box_hit(p, L, self.box_lo[k], self.box_hi[k], 0.0)
                if t < FAR:
                    hit = True
        for s in range(self.n_spheres):
            if self._sphere_hit(p, L, self.sphere_c[s], self.sphere_rad[s], 0.0) < FAR:
                hit = True
        if ti.static(self.solid):
            if not hit:
                _, q, _, _ = self._walk(p, L, 0.0, FAR, boxes, True)
                hit = q >= 0
        return hit

    # ---------------------------------------------------------------- meshes and terrain (self.solid)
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

    # ---------------------------------------------------------------- 1. the opaque background
    @ti.func
    def _nearest(self, cam, d, boxes):
        """The nearest surface along cam + t d: its t (FAR for the sky), kind (*_HIT), normal and id."""
        t_best = FAR
        n = ti.Vector([0.0, 1.0, 0.0])
        what = SKY_HIT
        ident = 0
        if ti.abs(d[1]) > 1e-12:
            tg = -cam[1] / d[1]
            if tg > NEAR:
                if ti.static(self.has_terrain):        # the terrain stands in for the plane over the footprint
                    pg = cam + tg * d
                    if not (0.0 <= pg[0] <= self.size[0] and 0.0 <= pg[2] <= self.size[2]):
                        t_best, what = tg, GROUND_HIT
                else:
                    t_best, what = tg, GROUND_HIT
        if boxes != 0:
            for k in range(self.n_boxes):
                t, nb = self._box_hit(cam, d, self.box_lo[k], self.box_hi[k], NEAR)
                if t < t_best:
                    t_best, n, what = t, nb, BOX_HIT
                    ident = 16 + 8 * k + ti.cast(nb.dot(ti.Vector([1.0, 2.0, 3.0])) + 3.0, ti.i32)
        for s in range(self.n_spheres):
            t = self._sphere_hit(cam, d, self.sphere_c[s], self.sphere_rad[s], NEAR)
            if t < t_best:
                t_best, what = t, SPHERE_HIT
                n = ((cam + t * d) - self.sphere_c[s]) / self.sphere_rad[s]
                ident = (1 << 20) + s
        if ti.static(self.solid):
            t, q, u, v = self._walk(cam, d, NEAR, t_best, boxes, False)
            if q >= 0:
                t_best = t
                nq = ((1.0 - u - v) * self.tri_vn[q, 0] + u * self.tri_vn[q, 1] + v * self.tri_vn[q, 2]).normalized()
                # the side the ray sees, by the face (an interpolated normal may lean away at a silhouette)
                n = nq if self.tri_e1[q].cross(self.tri_e2[q]).dot(d) <= 0.0 else -nq
                kind = self.tri_kind[q]
                what, ident = TERRAIN_HIT, 0
                if kind == SKIRT:
                    what, ident = SKIRT_HIT, 3
                elif kind == MESH:
                    what, ident = MESH_HIT, MESH_ID + self.tri_id[q]
        return t_best, what, n, ident

    @ti.func
    def _sunlit(self, p, n, t, boxes):
        """max(n . sun, 0), and whether p is in a shadow (the sun's share then drops to SHADOW)."""
        L = ti.Vector(self.light)
        lam = ti.max(n.dot(L), 0.0)
        shadow = False
        if lam > 0.0 and self._occluded(p + n * SHADOW_BIAS * (1.0 + t * SHADOW_BIAS), L, boxes):
            shadow = True
            lam *= palette.SHADOW
        return lam, shadow

    @ti.func
    def _fogged(self, col, t, dn_norm, look: ti.template()):
        """Faded toward the horizon's colour by the distance t |d|: the seed's light fog (look 0) or
        the snowfall's haze (look 1)."""
        fog = 1.0 - ti.exp(-t * dn_norm / (ti.static(palette.HAZE_SIDES if look else palette.FOG_SIDES)
                                           * (self.size[0] + self.size[1] + self.size[2])))
        return col * (1.0 - fog) + ti.Vector(palette.SKY_HORIZON) * fog

    @ti.func
    def _sky(self, d):
        """A gradient by the ray's elevation, horizon to top."""
        e = d[1] / d.norm()
        t = ti.min(ti.max(e / SKY_ELEVATION, 0.0), 1.0)
        return ti.Vector(palette.SKY_HORIZON) * (1.0 - t) + ti.Vector(palette.SKY_TOP) * t

    @ti.func
    def _grid(self, p, px):
        """The footprint's colour at p: the grid every spacing, anti-aliased by the pixel's footprint
        px (metres) on the ground and fading where it would alias."""
        sp = self.spacing
        width = ti.max(0.5 * px, GRID_WIDTH * sp)
        gx = ti.abs(p[0] / sp - ti.round(p[0] / sp)) * sp
        gz = ti.abs(p[2] / sp - ti.round(p[2] / sp)) * sp
        line = ti.max(ti.max(1.0 - gx / width, 0.0), ti.max(1.0 - gz / width, 0.0))
        fade = ti.min(ti.max(1.0 - px / (GRID_FADE * sp), 0.0), 1.0) * ti.min(GRID_WIDTH * sp / width, 1.0)
        w = ti.min(line * (0.35 + 0.65 * fade), 1.0) * palette.GRID_OPACITY
        return ti.Vector(palette.GROUND) * (1.0 - w) + ti.Vector(palette.GROUND_GRID) * w

    @ti.func
    def _ground(self, cam, d, t, focal, boxes, look: ti.template()):
        """The plane y = 0: a grid every spacing over the domain's footprint, anti-aliased by the
        pixel's footprint on the ground and fading where it would alias; darker beyond the footprint.
        It keeps its colour in the sun and drops by GROUND_SUN in a shadow."""
        dn = d.normalized()
        p = cam + t * d
        n = ti.Vector([0.0, 1.0, 0.0]) if cam[1] >= 0.0 else ti.Vector([0.0, -1.0, 0.0])
        ident = 2
        base = ti.Vector(palette.GROUND_OUTSIDE)
        if 0.0 <= p[0] <= self.size[0] and 0.0 <= p[2] <= self.size[2]:
            ident = 1
            base = self._grid(p, t / focal / ti.max(ti.abs(dn[1]), 0.25))
        lam, shadow = self._sunlit(p, n, t, boxes)
        if shadow:
            ident += 1 << 24
        shade = (1.0 - GROUND_SUN) + GROUND_SUN * lam / ti.max(self.light[1], 1e-6)
        return self._fogged(base * shade, t, dn.norm(), look), ident

    @ti.func
    def _box(self, cam, d, t, n, ident, boxes, look: ti.template()):
        """A building face: Lambert shading with the sun plus ambient, and shadows."""
        p = cam + t * d
        lam, shadow = self._sunlit(p, n, t, boxes)
        if shadow:
            ident += 1 << 24
        shade = palette.AMBIENT + (1.0 - palette.AMBIENT) * lam
        return self._fogged(ti.Vector(palette.BUILDING) * shade, t, d.normalized().norm(), look), ident

    @ti.func
    def _sphere(self, cam, d, t, n, ident, boxes, look: ti.template()):
        """A mover sphere: Lambert shading, shadows and a highlight (none in a shadow)."""
        L = ti.Vector(self.light)
        dn = d.normalized()
        p = cam + t * d
        spec = ti.max(n.dot((L - dn).normalized()), 0.0) ** SPECULAR_POWER * SPECULAR
        lam, shadow = self._sunlit(p, n, t, boxes)
        if shadow:
            ident += 1 << 24
            spec = 0.0
        shade = palette.AMBIENT + (1.0 - palette.AMBIENT) * lam
        return self._fogged(ti.Vector(palette.MOVER) * shade + spec, t, dn.norm(), look), ident

    @ti.func
    def _shade(self, cam, d, focal, boxes, cover, look: ti.template()):
        """Colour, view z and surface id of the ray cam + t d (d's forward component is 1); with
        `cover` (scenes with one), the snow cover over the surface hit."""
        t, what, n, ident = self._nearest(cam, d, boxes)
        col = self._sky(d)
        if what == GROUND_HIT:
            col, ident = self._ground(cam, d, t, focal, boxes, look)
        elif what == BOX_HIT:
            col, ident = self._box(cam, d, t, n, ident, boxes, look)
        elif what == SPHERE_HIT:
            col, ident = self._sphere(cam, d, t, n, ident, boxes, look)
        if ti.static(self.has_cover):
            if cover != 0:
                tc, depth, slab, nc = self._cover_hit(cam, d, t, boxes)
                if tc < FAR:
                    p = cam + tc * d
                    lam, shadow = self._sunlit(p, nc, tc, boxes)
                    shade = palette.COVER_AMBIENT + (1.0 - palette.COVER_AMBIENT) * lam
                    snow = self._fogged(ti.Vector(palette.COVER) * shade, tc, d.norm(), look)
                    a = 1.0 - (1.0 - ti.min(ti.max(depth / FULL_DEPTH, 0.0), 1.0)) ** 2     # cover.opacity
                    col = col * (1.0 - a) + snow * a
                    if tc < t * (1.0 - 1e-5):                  # the snow stands in front of the surface
                        ident = (1 << 22) + slab + (1 << 24) * ti.cast(shadow, ti.i32)
                    t = tc
        return col, t, ident

    @ti.func
    def _shade_solid(self, cam, d, focal, boxes, cover, look: ti.template()):
        """_shade for a scene with meshes or terrain: the nearest of the plane beyond the footprint,
        the terrain (shaded as the ground, by its interpolated normal: a slope to the sun is brighter,
        one away darker), its skirt, the boxes, the mesh buildings (the boxes' shading, per face) and
        the spheres, with one shadow ray, which the snow on the surface shares. With `cover`, the
        snow is drawn on the upward surface the ray meets (_decal): no slabs are marched."""
        t, what, n, ident = self._nearest(cam, d, boxes)
        col = self._sky(d)
        if what != SKY_HIT:
            L = ti.Vector(self.light)
            dn = d.normalized()
            p = cam + t * d
            if what == GROUND_HIT:
                n = ti.Vector([0.0, 1.0, 0.0]) if cam[1] >= 0.0 else ti.Vector([0.0, -1.0, 0.0])
            lam, shadow = self._sunlit(p, n, t, boxes)
            if what == GROUND_HIT or what == TERRAIN_HIT:
                base = ti.Vector(palette.GROUND_OUTSIDE)
                if what == TERRAIN_HIT or (0.0 <= p[0] <= self.size[0] and 0.0 <= p[2] <= self.size[2]):
                    ident = 1
                    base = self._grid(p, t / focal / ti.max(ti.abs(dn.dot(n)), 0.25))
                else:
                    ident = 2
                col = base * ((1.0 - GROUND_SUN) + GROUND_SUN * lam / ti.max(self.light[1], 1e-6))
            elif what == SPHERE_HIT:
                spec = 0.0
                if not shadow:
                    spec = ti.max(n.dot((L - dn).normalized()), 0.0) ** SPECULAR_POWER * SPECULAR
                col = ti.Vector(palette.MOVER) * (palette.AMBIENT + (1.0 - palette.AMBIENT) * lam) + spec
            else:                                   # a box, a mesh building, the terrain's skirt
                paint = ti.Vector(palette.GROUND) if what == SKIRT_HIT else ti.Vector(palette.BUILDING)
                col = paint * (palette.AMBIENT + (1.0 - palette.AMBIENT) * lam)
            if shadow:
                ident += 1 << 24
            col = self._fogged(col, t, dn.norm(), look)
            if ti.static(self.has_cover):
                if cover != 0 and what != SPHERE_HIT and n[1] > COVER_UP and n.dot(d) < 0.0:
                    depth, ns = self._decal(p, n)
                    if depth > 0.0:
                        lam_s = ti.max(ns.dot(L), 0.0)
                        if shadow:
                            lam_s *= palette.SHADOW
                        snow = self._fogged(ti.Vector(palette.COVER) * (palette.COVER_AMBIENT
                                                                        + (1.0 - palette.COVER_AMBIENT) * lam_s),
                                            t, d.norm(), look)
                        a = 1.0 - (1.0 - ti.min(depth / FULL_DEPTH, 1.0)) ** 2     # cover.opacity
                        col = col * (1.0 - a) + snow * a
                        if a > 0.5:
                            ident += COVERED_ID
        return col, t, ident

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

    # ---------------------------------------------------------------- the snow cover (render/cover.py)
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

    @ti.func
    def _shade_any(self, cam, d, focal, boxes, cover, look: ti.template()):
        """_shade, or in a scene with meshes or terrain _shade_solid (ti.static: one is compiled)."""
        col, t, ident = ti.Vector([0.0, 0.0, 0.0]), 0.0, 0
        if ti.static(self.solid):
            col, t, ident = self._shade_solid(cam, d, focal, boxes, cover, look)
        else:
            col, t, ident = self._shade(cam, d, focal, boxes, cover, look)
        return col, t, ident

    @ti.func
    def _ray(self, right, up, fwd, focal, x, y):
        """Direction through pixel coordinates (x right, y down), forward component 1."""
        return fwd + ((x - 0.5 * self.width) / focal) * right + ((0.5 * self.height - y) / focal) * up

    @ti.kernel
    def _background(self, cam: ti.math.vec3, right: ti.math.vec3, up: ti.math.vec3, fwd: ti.math.vec3,
                    focal: float, boxes: ti.i32, cover: ti.i32, look: ti.template()):
        for i, j in self.colour:
            col, t, ident = self._shade_any(cam, self._ray(right, up, fwd, focal, j + 0.5, i + 0.5), focal, boxes,
                                            cover, look)
            self.colour[i, j] = col
            self.depth[i, j] = t
            self.surface[i, j] = ident

    @ti.kernel
    def _clear(self, layers: ti.i32):
        for i, j in self.colour:
            for l in ti.static(range(N_LAYERS)):
                if layers & (1 << l):                 # clear only the layers this frame draws
                    self.cov[l, i, j] = 0

    @ti.kernel
    def _antialias(self, cam: ti.math.vec3, right: ti.math.vec3, up: ti.math.vec3, fwd: ti.math.vec3,
                   focal: float, boxes: ti.i32, cover: ti.i32, look: ti.template()):
        """Pixels on an edge between surfaces (silhouettes, box faces, shadow borders) get 4 rays
        on a rotated grid instead of one; the depth stays the centre ray's."""
        W, H = self.width, self.height
        for i, j in self.colour:
            me = self.surface[i, j]
            edge = False
            if i > 0 and self.surface[i - 1, j] != me:
                edge = True
            if i < H - 1 and self.surface[i + 1, j] != me:
                edge = True
            if j > 0 and self.surface[i, j - 1] != me:
                edge = True
            if j < W - 1 and self.surface[i, j + 1] != me:
                edge = True
            if edge:
                acc = ti.Vector([0.0, 0.0, 0.0])
                for k in range(4):                 # rotated grid: columns 1, 3, 0, 2 of rows 0..3
                    ox = 0.125 + 0.25 * ((k % 2) * 2 + 1 - k // 2)
                    oy = 0.125 + 0.25 * k
                    c, _, _ = self._shade_any(cam, self._ray(right, up, fwd, focal, j + ox, i + oy), focal, boxes,
                                              cover, look)
                    acc += c
                self.colour[i, j] = 0.25 * acc

    # ---------------------------------------------------------------- 2. overlays, by coverage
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
    def _disc(self, layer, p, radius, cam, right, up, fwd, focal, cull: ti.template()):
        """Splat a soft disc of `radius` metres at world point p, depth tested against the background.

        Per-pixel depth reads are skipped where the flake lies in front of the nearest opaque surface
        of every tile it touches (the common case). With `cull`, tiles whose pixels are all fully
        covered already are counted, and a disc touching only such tiles is skipped: it could not
        change the max, so the image stays the same whatever the order, only cheaper when dense.
        """
        d = p - cam
        z = d.dot(fwd)
        if NEAR < z < FAR:                                # also false for NaN
            W, H = self.width, self.height
            x = 0.5 * W + focal * d.dot(right) / z
            y = 0.5 * H - focal * d.dot(up) / z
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
        d = p - cam
        z = d.dot(fwd)
        if NEAR < z < FAR:                                # also false for NaN
            W, H = self.width, self.height
            x = 0.5 * W + focal * d.dot(right) / z
            y = 0.5 * H - focal * d.dot(up) / z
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

    # ---------------------------------------------------------------- the frame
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

    def render(self, camera, options: RenderOptions = None) -> np.ndarray:
        """The frame as a (height, width, 3) uint8 array, row 0 at the top."""
        options = RenderOptions() if options is None else options
        with np.errstate(invalid="ignore", divide="ignore"):
            r, u, f = camera.basis()
        pos = np.asarray(camera.position, float)
        if not all(np.all(np.isfinite(v)) for v in (pos, r, u, f)):
            raise ValueError("degenerate camera: position and lookat must be finite and distinct, "
                             "and the view must not point along the up vector")
        focal = float(camera.focal(self.height))
        view = (ti.Vector(list(pos)), ti.Vector(list(r)), ti.Vector(list(u)), ti.Vector(list(f)), focal)
        boxes = int(bool(options.show_buildings))
        air = bool(options.show_air) and self.n_air > 0
        snow = self.n_snow > 0
        vectors = snow and bool(options.show_vectors)
        wind = self.wind_capacity > 0 and bool(options.show_wind)
        layers = 1 << WIRE
        layers |= (1 << WIND) if wind else 0
        layers |= ((1 << AIR_FREE) | (1 << AIR_FIXED)) if air else 0
        layers |= (1 << SNOW) if snow else 0
        layers |= (1 << VECTOR) if vectors else 0
        look = 0 if options.show_vectors else 1   # the seed's view (--vectors) or the snowfall's
        cover = int(self.has_cover and bool(options.show_cover))
        key = (tuple(pos), tuple(r), tuple(u), tuple(f), focal, boxes, look, cover)
        if cover:
            key += (self._cover_frame(),)
        if self.n_spheres:
            self.spheres.place()
            key += tuple(self.sphere_c.to_numpy()[: self.n_spheres].ravel())
        if key != self._background_key:      # the opaque background is redrawn only when it changes
            self._background(*view, boxes, cover, look)
            self._antialias(*view, boxes, cover, look)
            self._background_key = key
        self._clear(layers)
        self._tiles()
        self._wire(*view)
        if air:
            (_, n_free), (_, fixed_hi) = self._air_shown[bool(boxes)]
            self._air(*view, AIR_RADIUS * self.spacing, n_free, fixed_hi)
        if snow and look == 0:
            self._snow(*view, float(options.snow_size))
        elif snow:
            self._flakes(*view, FLAKE_SOFT * self.flake_scale * float(options.snow_size), FLAKE_PEAK, EXPOSURE)
        if vectors:
            self._vectors(*view, float(options.vector_scale))
        if wind:
            self._wind(*view, self._upload_wind(options))
        image = np.empty((self.height, self.width, 3), np.uint8)
        self._composite(image, layers)
        return image
