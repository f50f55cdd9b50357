"""Drawing a Simulation with GGUI (Vulkan), the same things as the canvas draws, the same way.

What is drawn comes from `geometry` and the colours from `palette`: the ground (the domain's
footprint with its grid every spacing, a darker plane around it), the domain frame, the building
boxes, the mover spheres (same list and radii as the canvas), free air red and fixed air purple
(AIR_RADIUS spacings, the same ranges), snow (RenderOptions.snow_size: soft layered flakes with a tail,
faded toward the sky far away, or with show_vectors the seed's balls and velocity vectors), the snow
cover (render/cover_shape.py's mesh, rebuilt as it changes; it hides the ground's grid) and, on grid
air, the wind's arrows on a slice (wind.wind_slice, the same segments and colours). A scene with
mesh buildings or a terrain (render/shapes.py) adds the meshes to the boxes' mesh (flat shaded, in
BUILDING), puts the terrain (smooth normals, fogged per vertex like the ground; its skirt down to
the plane) in the footprint's place with the grid lines following it, stands the cover's quads on
it, and draws the snow on mesh roofs on the roofs' own faces (cover.roof_mesh). The
light is the canvas's: ambient AMBIENT and a far point light along SUN of strength 1 - AMBIENT.
GGUI has no sky gradient, fog or shadows: the sky is one colour, SKY_FLAT. GGUI 1.7.4 draws a
particle of radius r as a ball of r x width / height; the drawer passes r x height / width.

Shared by the interactive window (render/window.py) and the headless renderer (HeadlessGGUI). GGUI wants f32
fields, so the drawer keeps its own f32 copies, filled by kernels each frame, in one SNode tree
(runtime.arena) that close() frees.
"""
import numpy as np
import taichi as ti

from .. import runtime
from ..runtime import fill
from . import palette
from .cover_shape import (COVER_UP, corner_floor, cover_colours, cover_mesh, cover_of, on_meshes, render_base,
                    roof_mesh)
from .drawables import (AIR_RADIUS, GROUND_REACH, MoverSpheres, air_particles, air_ranges, box_mesh, building_boxes,
                       flake_scale, frame_edges, ground_grid, ground_mesh)
from .options import check_size
from .shapes import Shapes
from .wind_arrows import capacity, default_slice_height, grid_wind, level_colour, wind_slice

LIGHT_DISTANCE = 100.0      # the point light sits this many domain sides away along SUN: nearly parallel
LINE_WIDTH, VECTOR_WIDTH, WIND_WIDTH = 1.5, 1.0, 2.0     # line widths (ground grid and frame; vectors;
                                                          # the grid wind's arrows), pixels
# The snowfall look's flakes (not --vectors): GGUI draws a particle as a lit ball, but blends a
# per-vertex RGBA colour, and colour / AMBIENT saturates the lighting (a flat disc). Each flake is
# FLAKE_LAYERS such discs, drawn in this order (so each blends over the last): a core, a wider
# fainter disc and a faint halo round it (radius x snow_size, opacity), and a faint tail at
# p - v EXPOSURE where the flake moves fast (opacity x min(1, (speed - STREAK_FROM) / STREAK_OVER)).
FLAKE_DISCS = ((0.22, 0.7), (0.38, 0.3), (0.6, 0.12))
TAIL = (0.25, 0.22)
FLAKE_LAYERS = len(FLAKE_DISCS) + 1
EXPOSURE = 0.05                  # s
STREAK_FROM, STREAK_OVER = 1.5, 3.0     # m/s


def _mesh_fields(mesh):
    """GGUI fields (vertices, normals, indices) holding a NumPy mesh, in the current arena."""
    v, n, i = mesh
    fv, fn, fi = runtime.vector(3, ti.f32, len(v)), runtime.vector(3, ti.f32, len(n)), runtime.field(ti.i32, len(i))
    for f, a in ((fv, v), (fn, n), (fi, i)):
        fill(f, a)
    return fv, fn, fi


def _lines_field(vertices):
    f = runtime.vector(3, ti.f32, len(vertices))
    fill(f, np.asarray(vertices, np.float32).reshape(-1, 3))
    return f


@ti.data_oriented
class GGUIDrawer:
    """`wind`: as CanvasRenderer's, a function giving the grid's {"grid_vel", "grid_solid"} or None."""

    def __init__(self, sim, wind=None):
        self.sim = sim
        self._wind_source = wind if wind is not None else (lambda: grid_wind(sim))
        grid = self._wind_source()
        self.wind_capacity = capacity(np.shape(grid["grid_vel"])) if grid is not None else 0
        self.default_slice = default_slice_height(sim.scene)
        self.last_slice = None
        scene = sim.scene
        self.size = np.asarray(scene.domain.size, float)
        self.spacing = float(scene.domain.spacing)
        self.n_snow = int(sim.snow.count)
        self.cover = cover_of(sim)
        self.flake_scale = flake_scale(sim)
        self._cover_for = None                     # the (cover, eye, look) the cover's mesh was made for
        self.air_particles = air_particles(sim)
        self.n_air = int(self.air_particles.count) if self.air_particles is not None else 0
        self._air_shown = {b: air_ranges(sim.layout, b) for b in (False, True)} if self.n_air else {}
        boxes = building_boxes(scene)
        self.shapes = Shapes.of(sim)             # mesh buildings and terrain, or None (render/shapes.py)
        gv, gn, gi, on_footprint = ground_mesh(self.size, self.shapes)
        self._cover_base = self._cover_floor = self._cover_clear = self._cover_hide = self._roof = None
        if self.cover is not None:             # the surfaces the cover's mesh stands on
            self._cover_base = render_base(self.cover, self.shapes)
            if self.shapes is not None:
                self._cover_floor, self._cover_clear = corner_floor(self.shapes, self.cover.shape, self.cover.cell)
            if self.shapes is not None and self.shapes.has_meshes:
                # the snow on mesh roofs on the roofs' own faces (a column's quad would stick out past
                # a roof's edge that the columns do not follow)
                self._cover_hide = on_meshes(self.shapes, self._cover_base, self.cover.cell, self.cover.same)
                self._roof = self.shapes.roofs(0.5 * min(self.cover.cell), COVER_UP)
                if not len(self._roof[2]):
                    self._roof = None
        self._ground_v = gv
        self._ground_base = np.where(on_footprint[:, None] > 0, palette.GROUND, palette.GROUND_OUTSIDE)
        self._fogged_from = None                   # the camera position the ground's fog was made for
        self._aspect, self._radius_scale = None, 1.0
        with runtime.arena() as self._arena:
            self.snow = runtime.vector(3, ti.f32, max(1, self.n_snow))
            self.vec = runtime.vector(3, ti.f32, 2 * max(1, self.n_snow))
            self.air = runtime.vector(3, ti.f32, max(1, self.n_air))
            self.spheres = MoverSpheres(sim, ti.f32)
            self.sphere_radius = runtime.field(ti.f32, max(1, self.spheres.n))   # as GGUI wants them
            self.n_box_idx = 0
            # the buildings, one mesh: the boxes' quads, then the mesh buildings' faces (flat shaded)
            v, n, i = box_mesh(boxes) if boxes else (np.zeros((0, 3), np.float32),) * 2 + (np.zeros(0, np.int32),)
            if self.shapes is not None and self.shapes.has_meshes:
                mv, mn, mi = self.shapes.building_soup()
                v, n, i = np.concatenate([v, mv]), np.concatenate([n, mn]), np.concatenate([i, len(v) + mi])
            if len(i):
                self.box_v, self.box_n, self.box_i = _mesh_fields((v, n, i.astype(np.int32)))
                self.n_box_idx = len(i)
            self.ground_v, self.ground_n, self.ground_i = _mesh_fields((gv, gn, gi))
            self.ground_colour = runtime.vector(3, ti.f32, len(gv))
            # the ground's grid and the domain frame, in one lines call (thin and thick lines alike)
            grid, frame = ground_grid(self.size, self.spacing, self.shapes), frame_edges(self.size).reshape(-1, 3)
            self.lines = _lines_field(np.concatenate([grid, frame]))
            self.n_grid_lines, self.n_frame_lines = len(grid), len(frame)
            self.line_colour = runtime.vector(3, ti.f32, len(grid) + len(frame))
            fill(self.line_colour, np.float32([palette.GROUND_LINE] * len(grid) + [palette.FRAME] * len(frame)))
            nf = FLAKE_LAYERS * max(1, self.n_snow)
            self.flake_p = runtime.vector(3, ti.f32, nf)
            self.flake_c = runtime.vector(4, ti.f32, nf)
            self.flake_r = runtime.field(ti.f32, nf)
            if self.cover is not None:
                m, n = self.cover.shape
                self.cover_v = runtime.vector(3, ti.f32, 4 * m * n)
                self.cover_n = runtime.vector(3, ti.f32, 4 * m * n)
                self.cover_c = runtime.vector(4, ti.f32, 4 * m * n)
                self.cover_i = runtime.field(ti.i32, 6 * m * n)
                fill(self.cover_i, (4 * np.arange(m * n, dtype=np.int32)[:, None]
                                    + np.array([0, 1, 2, 0, 2, 3], np.int32)).ravel())
                if self._roof is not None:
                    nv = len(self._roof[0])
                    self.roof_v = runtime.vector(3, ti.f32, nv)
                    self.roof_n = runtime.vector(3, ti.f32, nv)
                    self.roof_c = runtime.vector(4, ti.f32, nv)
                    self.roof_i = runtime.field(ti.i32, 3 * len(self._roof[2]))
                    fill(self.roof_i, self._roof[2].ravel().astype(np.int32))
            self.wind_v = runtime.vector(3, ti.f32, 2 * max(1, self.wind_capacity))
            self.wind_c = runtime.vector(3, ti.f32, 2 * max(1, self.wind_capacity))

    def close(self):
        """Free the drawer's fields; it is unusable after."""
        self._arena.destroy()

    @ti.kernel
    def copy_state(self, vector_scale: ti.f32):
        for i in range(self.n_snow):
            p = ti.cast(self.sim.snow.pos[i], ti.f32)
            self.snow[i] = p
            self.vec[2 * i] = p
            self.vec[2 * i + 1] = p + ti.cast(self.sim.snow.vel[i], ti.f32) * vector_scale
        if ti.static(self.n_air > 0):
            for i in range(self.n_air):
                self.air[i] = ti.cast(self.air_particles.pos[i], ti.f32)

    @ti.kernel
    def copy_flakes(self, eye: ti.math.vec3, radius: ti.f32, haze: ti.f32):
        """The snowfall look's flakes: FLAKE_LAYERS discs each (see FLAKE_DISCS), layer-major, faded
        toward the sky with the distance from the eye (1/e at `haze` metres)."""
        n = self.n_snow
        for i in range(n):
            p = ti.cast(self.sim.snow.pos[i], ti.f32)
            v = ti.cast(self.sim.snow.vel[i], ti.f32)
            keep = ti.exp(-(p - eye).norm() / haze)
            rgb = (ti.Vector(palette.SNOW) * keep + ti.Vector(palette.SKY_FLAT) * (1.0 - keep)) / palette.AMBIENT
            for k in ti.static(range(FLAKE_LAYERS - 1)):
                r, a = ti.static(FLAKE_DISCS[k])
                self.flake_p[k * n + i] = p
                self.flake_r[k * n + i] = r * radius
                self.flake_c[k * n + i] = ti.Vector([rgb[0], rgb[1], rgb[2], a * keep])
            fast = ti.min(ti.max((v.norm() - STREAK_FROM) / STREAK_OVER, 0.0), 1.0)
            j = (FLAKE_LAYERS - 1) * n + i
            self.flake_p[j] = p - v * EXPOSURE
            self.flake_r[j] = TAIL[0] * radius
            self.flake_c[j] = ti.Vector([rgb[0], rgb[1], rgb[2], TAIL[1] * keep * fast])

    def _draw_cover(self, scene, eye, sides, shown=True):
        """The cover's mesh (render/cover_shape.py), rebuilt when the cover, the eye or the fog changes;
        not `shown`, drawn empty (see draw)."""
        c = self.cover
        top = c.top.to_numpy() if shown else None
        key = self._cover_for
        if shown and (key is None or not (np.array_equal(top, key[0]) and np.array_equal(eye, key[1])
                                          and sides == key[2])):
            v, nrm, alpha, _ = cover_mesh(self._cover_base, top * c.dq, c.cell, c.same, self._cover_floor,
                                          self._cover_hide, self._cover_clear)
            self.cover_v.from_numpy(v)
            self.cover_n.from_numpy(nrm)
            self.cover_c.from_numpy(cover_colours(v, alpha, eye, self.size, sides))
            if self._roof is not None:
                v, nrm, alpha = roof_mesh(self._roof, self._cover_base, top * c.dq, c.cell, c.same)
                self.roof_v.from_numpy(v)
                self.roof_n.from_numpy(nrm)
                self.roof_c.from_numpy(cover_colours(v, alpha, eye, self.size, sides))
            self._cover_for = (top, eye, sides)
        scene.mesh(self.cover_v, self.cover_i, self.cover_n, per_vertex_color=self.cover_c,
                   index_count=None if shown else 0)
        if self._roof is not None:
            scene.mesh(self.roof_v, self.roof_i, self.roof_n, per_vertex_color=self.roof_c,
                       index_count=None if shown else 0)

    def _fog_ground(self, eye, sides=palette.FOG_SIDES):
        """The ground's vertex colours, fogged by their distance from the eye as the canvas does, and
        divided by the shade GGUI's light gives an upward face (the canvas keeps the ground's colour)."""
        if self._fogged_from is not None and np.array_equal(eye, self._fogged_from[0]) and sides == self._fogged_from[1]:
            return
        self._fogged_from = (eye, sides)
        col = palette.fogged(self._ground_base, np.linalg.norm(self._ground_v - eye, axis=1), self.size, sides)
        self.ground_colour.from_numpy(np.minimum(col / palette.lit_up_face(), 1.0).astype(np.float32))

    def _upload_wind(self, options) -> int:
        """This frame's slice (wind.wind_slice) into the line fields; returns its vertices."""
        height = self.default_slice if options.slice_height is None else float(options.slice_height)
        ws = self.last_slice = wind_slice(self._wind_source(), self.size, height)
        n = 2 * len(ws["segments"])
        v = np.zeros((2 * self.wind_capacity, 3), np.float32)
        c = np.zeros((2 * self.wind_capacity, 3), np.float32)
        v[:n] = ws["segments"].reshape(-1, 3)
        c[:n] = np.repeat(level_colour(ws["level"]), 2, axis=0)
        self.wind_v.from_numpy(v)
        self.wind_c.from_numpy(c)
        return n

    def draw(self, scene, camera, options, aspect):
        """Add this frame's geometry to a ti.ui.Scene drawn into a window `aspect` = width / height."""
        if aspect != self._aspect:                 # GGUI draws a ball `aspect` times its radius
            self._aspect, self._radius_scale = aspect, 1.0 / aspect
            if self.spheres.n:
                self.sphere_radius.from_numpy(self.spheres.rad.to_numpy().astype(np.float32) / aspect)
        scene.set_camera(camera)
        scene.ambient_light((palette.AMBIENT,) * 3)
        light = 0.5 * self.size + np.asarray(palette.SUN) * LIGHT_DISTANCE * float(self.size.max())
        scene.point_light(pos=tuple(map(float, light)), color=(1.0 - palette.AMBIENT,) * 3)
        classic = bool(options.show_vectors)          # the seed's view; else the snowfall look
        sides = palette.FOG_SIDES if classic else palette.HAZE_SIDES
        eye = np.array(camera.curr_position, float)
        self.copy_state(options.vector_scale)
        self.spheres.place()
        self._fog_ground(eye, sides)
        scene.mesh(self.ground_v, self.ground_i, self.ground_n, per_vertex_color=self.ground_colour, two_sided=True)
        covered = self.cover is not None and options.show_cover
        if covered:            # the cover hides the ground's grid (the canvas draws it under the snow)
            scene.lines(self.lines, width=LINE_WIDTH, per_vertex_color=self.line_colour,
                        vertex_offset=self.n_grid_lines, vertex_count=self.n_frame_lines)
        else:
            scene.lines(self.lines, width=LINE_WIDTH, per_vertex_color=self.line_colour)
        # GGUI reuses its buffers by the order of the calls (1.7.4): a mesh left out for a frame
        # shifts the ones after it into other buffers, and lavapipe then drew frames without the
        # ground now and then. So the buildings and the cover are drawn every frame, empty
        # (index_count 0) while hidden.
        if self.n_box_idx:
            scene.mesh(self.box_v, self.box_i, self.box_n, color=palette.BUILDING,
                       index_count=self.n_box_idx if options.show_buildings else 0)
        if self.cover is not None:
            self._draw_cover(scene, eye, sides, covered)
        if self.spheres.n:
            scene.particles(self.spheres.c, radius=self.spheres.max_radius * self._radius_scale,
                            per_vertex_radius=self.sphere_radius, color=palette.MOVER, index_count=self.spheres.n)
        if self.n_air and options.show_air:
            r = AIR_RADIUS * self.spacing * self._radius_scale
            for (lo, hi), colour in zip(self._air_shown[bool(options.show_buildings)],
                                        (palette.FREE_AIR, palette.FIXED_AIR)):
                if hi > lo:
                    scene.particles(self.air, radius=r, color=colour, index_offset=lo, index_count=hi - lo)
        if self.n_snow and not classic:
            r = float(options.snow_size) * self.flake_scale * self._radius_scale
            self.copy_flakes(ti.Vector(list(map(float, eye))), r, sides * float(np.sum(self.size)))
            # the tails are the last layer: where no flake is fast enough to streak, every tail is
            # transparent, and lavapipe still rasterises them (the village's 30k: 55 of 290 ms a frame)
            layers = FLAKE_LAYERS if self.sim.snow_speed() > STREAK_FROM else FLAKE_LAYERS - 1
            scene.particles(self.flake_p, radius=r, per_vertex_color=self.flake_c, per_vertex_radius=self.flake_r,
                            index_count=layers * self.n_snow)
        elif self.n_snow:
            scene.particles(self.snow, radius=options.snow_size * self._radius_scale, color=palette.SNOW, index_count=self.n_snow)
            if options.show_vectors:
                scene.lines(self.vec, width=VECTOR_WIDTH, color=palette.VECTOR, vertex_count=2 * self.n_snow)
        if self.wind_capacity and options.show_wind:
            n = self._upload_wind(options)
            scene.lines(self.wind_v, width=WIND_WIDTH, per_vertex_color=self.wind_c, vertex_count=n)


def make_ti_camera(cam, far=1e4):
    """A GGUI camera for a Camera; `far` (metres) must reach the ground's edge (GROUND_REACH sides)."""
    c = ti.ui.Camera()
    c.position(*map(float, cam.position))
    c.lookat(*map(float, cam.lookat))
    c.up(0.0, 1.0, 0.0)
    c.fov(float(cam.fov))
    c.z_far(float(far))
    return c


class HeadlessGGUI:
    """An offscreen GGUI window that renders frames to (H, W, 3) uint8 arrays."""

    def __init__(self, width, height):
        check_size(width, height)
        self.width, self.height = int(width), int(height)
        self.window = ti.ui.Window("taichi-snow", (width, height), show_window=False, vsync=False)
        self.canvas = self.window.get_canvas()
        self.scene = self.window.get_scene()
        self.drawer = None

    def render(self, sim, camera, options):
        if self.drawer is None or self.drawer.sim is not sim:
            if self.drawer is not None:
                self.drawer.close()
            self.drawer = GGUIDrawer(sim)
        self.canvas.set_background_color(palette.SKY_FLAT)
        far = 4.0 * GROUND_REACH * float(np.max(sim.scene.domain.size))
        self.drawer.draw(self.scene, make_ti_camera(camera, far), options, self.width / self.height)
        self.canvas.scene(self.scene)
        img = self.window.get_image_buffer_as_numpy()     # [W, H, 4], y up; consumes the frame
        return (np.clip(img[:, ::-1, :3].transpose(1, 0, 2), 0, 1) * 255 + 0.5).astype(np.uint8)

    def close(self):
        if self.drawer is not None:
            self.drawer.close()
            self.drawer = None
        self.window.destroy()
