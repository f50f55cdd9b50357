"""The offscreen renderer: Taichi kernels draw a Simulation into an image, on any backend (no GGUI/Vulkan).

One frame, composed in this order (all in kernels; Python only picks which kernels run). The rays
against the snow cover are in canvas_cover.py, those against meshes and terrain in canvas_solids.py,
the overlays and the composite in canvas_overlays.py: mixins of CanvasRenderer, which holds the
buffers they share.

1. ``_background``: one thread per pixel casts a ray through the pixel centre, finds the nearest
   surface (``_nearest``) and shades it with that surface's function: ``_sky`` (a gradient by the
   ray's elevation), ``_ground`` (the plane y = 0: a subtle grid every lattice spacing over the
   domain footprint, a darker plane beyond, fading into the horizon), ``_box`` (the buildings, slab
   method, Lambert shading with a fixed sun plus ambient) and ``_sphere`` (the movers, analytic, with
   a highlight), with the buildings' and movers' shadows on everything. In a scene with a snow
   cover (render/cover_shape.py), ``_cover_hit`` then marches the ray through the thin slab above each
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
from .camera import FAR, NEAR
from .canvas_cover import COVER_STEP, CoverRays
from .canvas_overlays import (AIR_FIXED, AIR_FREE, EXPOSURE, FLAKE_PEAK, FLAKE_SOFT, N_LAYERS, SNOW, TILE, VECTOR,
                              WIND, WIRE, Overlays)
from .canvas_solids import SolidRays
from .cover_shape import COVER_UP, FULL_DEPTH, cover_of, render_base, surfaces
from .drawables import (AIR_RADIUS, MoverSpheres, air_particles, air_ranges, building_boxes, flake_scale,
                       frame_edges)
from .options import RenderOptions, check_size
from .shapes import MESH, SKIRT, Shapes
from .wind_arrows import capacity, default_slice_height, grid_wind



# What a centre ray hit (the surface id adds which box face, which sphere, and whether in shadow);
# the last three only in scenes with meshes or terrain (render/shapes.py).
SKY_HIT, GROUND_HIT, BOX_HIT, SPHERE_HIT, TERRAIN_HIT, SKIRT_HIT, MESH_HIT = range(7)
MESH_ID = 1 << 21               # a mesh face's surface id: MESH_ID + its plane's id (shapes.triangles)
COVERED_ID = 1 << 23            # added to the surface id where the snow on it is mostly opaque
SKY_ELEVATION = 0.5             # the sky reaches its top colour at this sine of the elevation
GRID_WIDTH = 0.03               # their least width, in spacings
GRID_FADE = 0.35                # they fade out where a pixel covers this many spacings of ground
GROUND_SUN = 0.45               # the open ground's shade is 1 - GROUND_SUN out of the sun, 1 in it
SPECULAR, SPECULAR_POWER = 0.45, 40     # the movers' highlight
SHADOW_BIAS = 1e-3              # shadow rays start this far (relative) off the surface


@ti.data_oriented
class CanvasRenderer(SolidRays, CoverRays, Overlays):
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

    # ---------------------------------------------------------------- the frame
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
