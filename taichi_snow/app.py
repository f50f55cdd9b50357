"""`taichi-snow run`: the interactive GGUI demo.

Mouse: right-drag orbits, WASD/QE move (GGUI's camera controls); left-drag pushes the air under
the cursor along the drag (the seed's local wind, by hand). Keys: space pause, `.` step,
`r` reset, 1-9 switch scene, Esc quit. A panel shows readouts, toggles and sliders.
"""
import os
import time
from pathlib import Path

import numpy as np
import taichi as ti

from .camera import Camera
from .canvas import RenderOptions
from .ggui_view import SKY, GGUIDrawer, make_ti_camera
from .scene import Scene


def display_available() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class Demo:
    def __init__(self, scene_path, arch="cpu", size=(1280, 720), first=None, precision="f32"):
        self.first, self.first_path, self.precision = first, Path(scene_path), precision
        self.paths = sorted(Path(scene_path).parent.glob("*.yaml"))[:9] or [Path(scene_path)]
        self.arch, self.size = arch, size
        self.window = ti.ui.Window("taichi-snow", size, vsync=True)
        self.canvas = self.window.get_canvas()
        self.scene3d = self.window.get_scene()
        self.gui = self.window.get_gui()
        self.options = RenderOptions()
        self.paused = False
        self.drag = None
        self.fps, self.sim_ms, self.render_ms = 0.0, 0.0, 0.0
        self.load(Path(scene_path))

    def load(self, path):
        from .simulation import Simulation
        self.path = path
        tuned = self.first is not None and path == self.first_path
        self.scene = self.first if tuned else Scene.load(path)
        self.sim = Simulation(self.scene, arch=self.arch, precision=self.precision if tuned else "f32")
        self.drawer = GGUIDrawer(self.sim)
        cam = Camera.for_scene(self.scene)
        self.camera = make_ti_camera(cam)
        self.cam_model = cam
        self.has_wind = self.sim.wind is not None and self.sim.wind.n > 0
        self.wind_strength, self.wind_turn = 1.0, 0.0
        self.substeps = self.sim.substeps

    # -- input ------------------------------------------------------------------------------
    def handle_keys(self):
        for e in self.window.get_events(ti.ui.PRESS):
            if e.key == ti.ui.ESCAPE:
                self.window.running = False
            elif e.key == " ":
                self.paused = not self.paused
            elif e.key == ".":
                self.sim.step(1)
            elif e.key == "r":
                self.load(self.path)
            elif e.key in "123456789" and len(e.key) == 1 and int(e.key) <= len(self.paths):
                self.load(self.paths[int(e.key) - 1])

    def gust_by_hand(self):
        """Left-drag: push the free air near the point under the cursor, along the drag."""
        if self.sim.air is None:
            return
        x, y = self.window.get_cursor_pos()
        if not self.window.is_pressed(ti.ui.LMB):
            self.drag = None
            return
        if self.drag is not None:
            pos = np.array(self.camera.curr_position, float)
            look = np.array(self.camera.curr_lookat, float)
            cam = Camera(pos, look, self.cam_model.fov)
            r, u, f = cam.basis()
            dist = np.linalg.norm(np.asarray(self.scene.domain.size) * 0.5 - pos)
            half_h = np.tan(np.radians(cam.fov) / 2) * dist
            aspect = self.size[0] / self.size[1]
            point = pos + f * dist + r * (2 * x - 1) * half_h * aspect + u * (2 * y - 1) * half_h
            dx, dy = x - self.drag[0], y - self.drag[1]
            push = (r * dx * aspect + u * dy) * half_h * 2 / 0.5   # metres of drag over half a second
            self.sim.air.push(point, np.clip(push, -20, 20), 2.0 * self.scene.domain.spacing)
        self.drag = (x, y)

    # -- panel ------------------------------------------------------------------------------
    def panel(self):
        st_counts = self.sim.layout.counts()
        with self.gui.sub_window("taichi-snow", 0.01, 0.01, 0.32, 0.66) as g:
            g.text(f"scene: {self.scene.name}  (1-9 switch)")
            g.text(f"fps {self.fps:5.1f}   sim {self.sim_ms:6.2f} ms/step   render {self.render_ms:6.2f} ms")
            g.text(f"air: free {st_counts['free']} fixed {st_counts['fixed']} building {st_counts['building']} "
                   f"mover {st_counts['mover']}")
            g.text(f"snow: {self.sim.snow.count}")
            ground, coll = self.sim.snow.respawned.to_numpy()
            g.text(f"respawned: ground {ground}  collision {coll}   t = {self.sim.t:.1f} s")
            if g.button("resume" if self.paused else "pause"):
                self.paused = not self.paused
            if g.button("step"):
                self.sim.step(1)
            if g.button("reset"):
                self.load(self.path)
                return
            self.options.show_air = g.checkbox("air particles", self.options.show_air)
            self.options.show_vectors = g.checkbox("snow vectors", self.options.show_vectors)
            self.options.show_buildings = g.checkbox("buildings", self.options.show_buildings)
            if self.has_wind:
                s = g.slider_float("wind strength", self.wind_strength, 0.0, 3.0)
                t = g.slider_float("wind turn (deg)", self.wind_turn, -180.0, 180.0)
                if (s, t) != (self.wind_strength, self.wind_turn):
                    self.wind_strength, self.wind_turn = s, t
                    self.sim.set_wind(s, t)
            if self.sim.air is not None:
                self.sim.air.alpha[None] = g.slider_float("repulsion alpha", float(self.sim.air.alpha[None]), 0.0, 10.0)
                self.sim.snow.alpha_b[None] = g.slider_float("reaction", float(self.sim.snow.alpha_b[None]), 0.0, 0.2)
            self.sim.snow.b[None] = g.slider_float("drag b (1/s)", float(self.sim.snow.b[None]), 0.5, 40.0)
            self.sim.dt = g.slider_float("dt (s)", float(self.sim.dt), 0.005, 0.1)
            self.sim.substeps = g.slider_int("substeps", int(self.sim.substeps), 1, 8)
            g.text("space pause  . step  r reset  Esc quit")
            g.text("right-drag orbit, WASD move, left-drag: gust")

    # -- loop -------------------------------------------------------------------------------
    def frame(self):
        t0 = time.perf_counter()
        if not self.paused:
            self.sim.step(1)
        t1 = time.perf_counter()
        self.camera.track_user_inputs(self.window, movement_speed=0.5, hold_key=ti.ui.RMB)
        self.canvas.set_background_color(SKY)
        self.drawer.draw(self.scene3d, self.camera, self.options)
        self.canvas.scene(self.scene3d)
        self.panel()
        t2 = time.perf_counter()
        self.sim_ms = 0.9 * self.sim_ms + 0.1 * 1000 * (t1 - t0) if not self.paused else self.sim_ms
        self.render_ms = 0.9 * self.render_ms + 0.1 * 1000 * (t2 - t1)
        return t2 - t0

    def run(self, max_frames=None, screenshot=None):
        n = 0
        last = time.perf_counter()
        while self.window.running:
            self.handle_keys()
            if not self.window.running:
                break
            self.gust_by_hand()
            self.frame()
            n += 1
            now = time.perf_counter()
            self.fps = 0.9 * self.fps + 0.1 / max(now - last, 1e-6)
            last = now
            if max_frames is not None and n >= max_frames:
                if screenshot:
                    Path(screenshot).parent.mkdir(parents=True, exist_ok=True)
                    self.window.save_image(str(screenshot))
                break
            self.window.show()
        self.window.destroy()
        return n
