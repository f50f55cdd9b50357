"""Drawing a Simulation with GGUI (Vulkan): snow, air, vectors, buildings, movers, ground, frame.

Shared by the interactive window (app.py) and the headless renderer (render.py). GGUI wants f32
fields, so the drawer keeps its own f32 copies, filled by kernels each frame.
"""
import numpy as np
import taichi as ti

from .lattice import BUILDING, FREE, MOVER
from .runtime import fill

SKY = (0.55, 0.66, 0.80)
SNOW = (1.0, 1.0, 1.0)
FREE_AIR = (0.85, 0.15, 0.12)
FIXED_AIR = (0.55, 0.25, 0.70)
BUILDING_COLOR = (0.62, 0.36, 0.26)
MOVER_COLOR = (0.95, 0.55, 0.10)
GROUND = (0.42, 0.47, 0.44)
FRAME = (0.92, 0.94, 0.98)
VECTOR = (0.10, 0.16, 0.45)

_BOX_FACES = [  # (normal axis, sign) -> 4 corners as (x, y, z) picks of min(0)/max(1)
    ((0, 0, 0), (0, 1, 0), (0, 1, 1), (0, 0, 1)), ((1, 0, 0), (1, 0, 1), (1, 1, 1), (1, 1, 0)),
    ((0, 0, 0), (0, 0, 1), (1, 0, 1), (1, 0, 0)), ((0, 1, 0), (1, 1, 0), (1, 1, 1), (0, 1, 1)),
    ((0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)), ((0, 0, 1), (0, 1, 1), (1, 1, 1), (1, 0, 1)),
]
_NORMALS = [(-1, 0, 0), (1, 0, 0), (0, -1, 0), (0, 1, 0), (0, 0, -1), (0, 0, 1)]


def box_mesh(boxes):
    """Flat-shaded triangles for axis-aligned boxes: vertices, normals, indices (NumPy)."""
    verts, norms, idx = [], [], []
    for lo, hi in boxes:
        lohi = np.stack([lo, hi])
        for face, n in zip(_BOX_FACES, _NORMALS):
            base = len(verts)
            for c in face:
                verts.append([lohi[c[0], 0], lohi[c[1], 1], lohi[c[2], 2]])
                norms.append(n)
            idx += [base, base + 1, base + 2, base, base + 2, base + 3]
    return np.array(verts, np.float32), np.array(norms, np.float32), np.array(idx, np.int32)


def mesh_fields(mesh):
    """GGUI fields (vertices, normals, indices) holding a NumPy mesh."""
    v, n, i = mesh
    fv, fn, fi = ti.Vector.field(3, ti.f32, len(v)), ti.Vector.field(3, ti.f32, len(n)), ti.field(ti.i32, len(i))
    for f, a in ((fv, v), (fn, n), (fi, i)):
        fill(f, a)
    return fv, fn, fi


def frame_lines(size):
    """The 12 edges of the domain box as 24 line vertices."""
    sx, sy, sz = size
    c = np.array([[x, y, z] for x in (0, sx) for y in (0, sy) for z in (0, sz)], np.float32)
    edges = [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7)]
    return np.array([c[k] for e in edges for k in e], np.float32)


@ti.data_oriented
class GGUIDrawer:
    def __init__(self, sim):
        self.sim = sim
        scene = sim.scene
        self.size = np.asarray(scene.domain.size, float)
        self.n_snow = sim.snow.count
        self.snow = ti.Vector.field(3, ti.f32, max(1, self.n_snow))
        self.vec = ti.Vector.field(3, ti.f32, 2 * max(1, self.n_snow))
        self.n_air = sim.air.count if sim.air is not None else 0
        self.air = ti.Vector.field(3, ti.f32, max(1, self.n_air))
        self.air_color = ti.Vector.field(3, ti.f32, max(1, self.n_air))
        self.first_mover = int(np.searchsorted(sim.layout.air_kind, MOVER)) if self.n_air else 0
        self.n_free = sim.air.n_free if sim.air is not None else 0
        self.mover_radius = float(scene.snow.reach * scene.domain.spacing)
        boxes = [(b.box.min, b.box.max) for b in scene.buildings]
        self.n_box_idx = 0
        if boxes:
            self.box_v, self.box_n, self.box_i = mesh_fields(box_mesh(boxes))
            self.n_box_idx = self.box_i.shape[0]
        g, m = self.size, 0.25 * max(self.size[0], self.size[2])
        self.ground_v, self.ground_n, self.ground_i = mesh_fields(
            box_mesh([(np.array([-m, -0.05, -m]), np.array([g[0] + m, 0.0, g[2] + m]))]))
        fl = frame_lines(self.size)
        self.frame = ti.Vector.field(3, ti.f32, len(fl))
        fill(self.frame, fl)
        if self.n_air:
            self.paint_air()

    @ti.kernel
    def paint_air(self):
        for i in range(self.n_air):
            k = self.sim.air.kind[i]
            c = ti.Vector(FIXED_AIR)
            if k == FREE:
                c = ti.Vector(FREE_AIR)
            elif k == BUILDING:
                c = ti.Vector(BUILDING_COLOR)
            elif k == MOVER:
                c = ti.Vector(MOVER_COLOR)
            self.air_color[i] = c

    @ti.kernel
    def copy_state(self, vector_scale: ti.f32):
        for i in range(self.n_snow):
            p = ti.cast(self.sim.snow.pos[i], ti.f32)
            self.snow[i] = p
            self.vec[2 * i] = p
            self.vec[2 * i + 1] = p + ti.cast(self.sim.snow.vel[i], ti.f32) * vector_scale
        if ti.static(self.n_air > 0):
            for i in range(self.n_air):
                self.air[i] = ti.cast(self.sim.air.pos[i], ti.f32)

    def draw(self, scene, camera, options):
        """Add this frame's geometry to a ti.ui.Scene."""
        scene.set_camera(camera)
        scene.ambient_light((0.45, 0.45, 0.50))
        c = self.size
        scene.point_light(pos=(c[0] * 1.6, c[1] * 4.0, c[2] * 2.2), color=(0.9, 0.9, 0.85))
        self.copy_state(options.vector_scale)
        scene.mesh(self.ground_v, self.ground_i, self.ground_n, color=GROUND)
        scene.lines(self.frame, width=1.5, color=FRAME)
        if self.n_box_idx and options.show_buildings:
            scene.mesh(self.box_v, self.box_i, self.box_n, color=BUILDING_COLOR)
        if self.n_air and self.first_mover < self.n_air:
            scene.particles(self.air, radius=self.mover_radius, color=MOVER_COLOR,
                            index_offset=self.first_mover, index_count=self.n_air - self.first_mover)
        if self.n_air and options.show_air:
            scene.particles(self.air, radius=0.35, per_vertex_color=self.air_color,
                            index_offset=0, index_count=self.first_mover)
        if self.n_snow:
            scene.particles(self.snow, radius=options.snow_size, color=SNOW, index_count=self.n_snow)
            if options.show_vectors:
                scene.lines(self.vec, width=1.0, color=VECTOR, vertex_count=2 * self.n_snow)


def make_ti_camera(cam):
    c = ti.ui.Camera()
    c.position(*map(float, cam.position))
    c.lookat(*map(float, cam.lookat))
    c.up(0.0, 1.0, 0.0)
    c.fov(float(cam.fov))
    return c


class HeadlessGGUI:
    """An offscreen GGUI window that renders frames to (H, W, 3) uint8 arrays."""

    def __init__(self, width, height):
        self.window = ti.ui.Window("taichi-snow", (width, height), show_window=False, vsync=False)
        self.canvas = self.window.get_canvas()
        self.scene = self.window.get_scene()
        self.drawer = None

    def render(self, sim, camera, options):
        if self.drawer is None or self.drawer.sim is not sim:
            self.drawer = GGUIDrawer(sim)
        self.canvas.set_background_color(SKY)
        self.drawer.draw(self.scene, make_ti_camera(camera), options)
        self.canvas.scene(self.scene)
        img = self.window.get_image_buffer_as_numpy()     # [W, H, 4], y up; consumes the frame
        return (np.clip(img[:, ::-1, :3].transpose(1, 0, 2), 0, 1) * 255 + 0.5).astype(np.uint8)

    def close(self):
        self.window.destroy()
