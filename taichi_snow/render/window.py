"""`taichi-snow run`: the interactive GGUI demo.

Mouse: right-drag orbits, WASD/QE move (GGUI's camera controls); left-drag pushes the air under
the cursor along the drag (the seed's local wind, by hand). Keys: space pause, `.` step,
`r` reset, 1-9 switch scene, Esc quit. A panel shows readouts, toggles and sliders; its air buttons
rebuild the current scene on another air model (particles, grid, none), kept through resets until
another scene is loaded, and on grid air a slider sets the height of the slice the wind is drawn on.

Time runs with the clock: each frame advances the simulation by the frame's wall time x `speed`
(as many whole steps of dt as that owes, possibly none; the remainder carries to the next frame),
at most MAX_FRAME_WALL seconds of wall time and MAX_STEPS_PER_FRAME steps a frame, so a machine too
slow for real time falls behind (the panel says so) instead of spiralling.

The window is a thin shell over DemoState, which holds everything else (the scenes, the one
precision of the session, the live Simulation and drawer, the clock, the panel as data), so that
its lifecycle can be driven and tested without a window.
"""
import math
import os
import time
from pathlib import Path

import numpy as np
import taichi as ti

from .. import air as air_models, runtime
from . import Camera, RenderOptions, check_size
from ..scene import Scene, SceneError

MAX_FRAME_WALL = 0.25      # s: a frame is credited at most this much wall time (a stall is dropped)
MAX_STEPS_PER_FRAME = 16   # steps: beyond this a frame drops what it owes rather than spiral
RATIO_WINDOW = 1.0         # s of wall time over which the panel's sim/real ratio is measured
BEHIND = 0.9               # the panel says "behind" when sim/real is under this share of the speed
GUST_CLIP = 20.0           # m/s: the hand gust's push, per axis, at most
GUST_SECONDS = 0.5         # the drag's length is pushed into the air over this long
GUST_RADIUS = 2.0          # spacings: the hand gust's reach
AIR_MODELS = air_models.MODELS.keys()   # the registered air models (air/__init__.py), live


def display_available() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class RealTime:
    """How many steps each frame takes so that simulated time follows the wall clock x speed."""

    def __init__(self, speed=1.0, clock=time.perf_counter):
        self.speed, self.clock = float(speed), clock
        self.ratio = None          # simulated / wall seconds over the last RATIO_WINDOW (None: not yet)
        self.capped = False        # whether a cap dropped owed time in that window
        self.reset()

    def reset(self):
        """Start afresh (a new scene, or after a pause): nothing owed, a new measuring window."""
        self._last = self.clock()
        self._owed = 0.0
        self._win_wall = self._win_sim = 0.0
        self._win_capped = False

    @property
    def behind(self) -> bool:
        return self.ratio is not None and self.ratio < BEHIND * self.speed

    def steps(self, dt, paused=False) -> int:
        """The steps of `dt` seconds this frame owes (0 while paused)."""
        now = self.clock()
        wall, self._last = now - self._last, now
        if paused or not dt > 0:
            self._owed = 0.0
            return 0
        credited = min(wall, MAX_FRAME_WALL)
        self._owed += credited * self.speed
        n = int(math.floor(self._owed / dt + 1e-9))
        capped = credited < wall
        if n > MAX_STEPS_PER_FRAME:
            n, capped = MAX_STEPS_PER_FRAME, True
        self._owed = 0.0 if capped else max(self._owed - n * dt, 0.0)
        self._win_wall += wall
        self._win_sim += n * dt
        self._win_capped |= capped
        if self._win_wall >= RATIO_WINDOW:
            self.ratio, self.capped = self._win_sim / self._win_wall, self._win_capped
            self._win_wall = self._win_sim = 0.0
            self._win_capped = False
        return n

    def describe(self) -> str:
        if self.ratio is None:
            return f"time: sim/real -- (speed {self.speed:.2f}x)"
        if self.behind:
            why = (f", capped at {MAX_STEPS_PER_FRAME} steps or {MAX_FRAME_WALL:g} s a frame" if self.capped
                   else "")
            return f"time: BEHIND real time: sim/real {self.ratio:.2f}x of {self.speed:.2f}x asked{why}"
        return f"time: sim/real {self.ratio:.2f}x (speed {self.speed:.2f}x)"


def _off(what, why):
    return ("text", f"{what}: off in this scene ({why})")


class FrameTimes:
    """Where a frame's time goes, as moving averages (ms): sim (the steps it takes), draw (the scene's
    geometry handed to GGUI, and the panel), present (window.show(): GGUI rasterises and presents the
    frame; on lavapipe, a CPU rasteriser, most of it) and the rest (events, input). They add up to the
    frame's time."""
    PARTS = ("sim", "draw", "present", "other")

    def __init__(self):
        self.ms = dict.fromkeys(self.PARTS, 0.0)

    def add(self, part, seconds):
        self.ms[part] = 0.9 * self.ms[part] + 0.1 * 1000.0 * seconds

    def describe(self) -> str:
        m = self.ms
        return (f"frame {sum(m.values()):5.0f} ms = sim {m['sim']:.0f} + draw {m['draw']:.0f} "
                f"+ present {m['present']:.0f} + other {m['other']:.0f}")


class DemoState:
    """The demo without a window: the scenes of the first one's folder, the session's one precision
    (the first scene's: Taichi is initialised once, before any window, and never again), the live
    Simulation and its drawer (closed before the next is made), the clock, and the panel as data.

    make_drawer(sim) -> an object with close(), or None; clock: a function returning seconds;
    options: the first RenderOptions (the view flags), changed by the panel after."""

    def __init__(self, scene_path, arch="cpu", first=None, precision="f32", speed=1.0, make_drawer=None,
                 clock=time.perf_counter, options=None):
        runtime.ensure(arch, precision)
        self.arch, self.precision, self.make_drawer = arch, precision, make_drawer
        path = Path(scene_path)
        if not path.is_file() and first is not None and Path(first.source).is_file():
            path = Path(first.source)
        self.first, self.first_path = first, path.resolve()
        self.paths = sorted(path.parent.glob("*.yaml"))[:9] or [path]
        self.options = RenderOptions() if options is None else options
        self.clock = RealTime(speed, clock)
        self.paused = False
        self.sim = self.drawer = self.scene = self.path = None
        self.loads = 0             # Simulations built so far (scene loads, resets and air switches)
        self.views = 0             # scene loads and resets (the window resets its camera on a new one)
        self.air_model = None      # the air model chosen in the panel for the current scene (None: the file's)
        self.message = ""
        self.sim_ms = 0.0
        self.load(path)

    # -- lifecycle -----------------------------------------------------------------------------
    def load(self, path) -> bool:
        """Switch to the scene at `path` (or reset to it). A scene that fails to load leaves the
        current one running and says why in the panel."""
        path = Path(path)
        try:
            scene = self.first if self.first is not None and path.resolve() == self.first_path else Scene.load(path)
        except SceneError as e:
            if self.sim is None:
                raise
            self.message = str(e)
            return False
        if self.path is None or path.resolve() != Path(self.path).resolve():
            self.air_model = None                  # another scene: its own air model
        elif self.air_model is not None and self.air_model != scene.air.model:
            scene = scene.replace(**{"air.model": self.air_model})   # a reset keeps the panel's choice
        self._build(scene)
        self.path = path
        self.views += 1
        return True

    def set_air(self, model) -> bool:
        """Rebuild the current scene on air model `model` (one of AIR_MODELS), from its start; a
        scene too big to build on that model keeps the current one and says why in the panel."""
        from ..limits import check_scene
        if model not in AIR_MODELS:
            raise ValueError(f"unknown air model {model!r}; choose {', '.join(AIR_MODELS)}")
        if model == self.scene.air.model:
            return False
        scene = self.scene.replace(**{"air.model": model})
        problem = check_scene(scene)
        if problem:
            self.message = f"air: {model}: {problem[0]}: {problem[1]}"
            return False
        self._build(scene)
        self.air_model = model
        return True

    def _build(self, scene):
        """Close the live Simulation and drawer, then make the scene's (the session's precision)."""
        from ..simulation import Simulation
        self.close()
        self.sim = Simulation(scene, arch=self.arch, precision=self.precision)
        self.drawer = self.make_drawer(self.sim) if self.make_drawer is not None else None
        self.scene, self.message = scene, ""
        self.wind_strength, self.wind_turn = 1.0, 0.0
        if self.options.slice_height is not None:
            self.options.slice_height = min(self.options.slice_height, float(scene.domain.size[1]))
        self.clock.reset()
        self.loads += 1

    def close(self):
        """Free the drawer's and the Simulation's fields."""
        if self.drawer is not None:
            self.drawer.close()
            self.drawer = None
        if self.sim is not None:
            self.sim.close()
            self.sim = None

    # -- time ------------------------------------------------------------------------------------
    def advance(self) -> int:
        """Step as the clock says (see RealTime); returns the steps taken."""
        n = self.clock.steps(self.sim.dt, self.paused)
        if n:
            t0 = time.perf_counter()
            self.sim.step(n)
            self.sim_ms = 0.9 * self.sim_ms + 0.1 * 1000 * (time.perf_counter() - t0) / n
        return n

    def toggle_pause(self):
        self.paused = not self.paused
        self.clock.reset()

    def key(self, key) -> None:
        """A key press (Esc is the window's)."""
        if key == " ":
            self.toggle_pause()
        elif key == ".":
            self.sim.step(1)
        elif key == "r":
            self.load(self.path)
        elif len(key) == 1 and key in "123456789" and int(key) <= len(self.paths):
            self.load(self.paths[int(key) - 1])

    # -- the panel, as data ------------------------------------------------------------------------
    def set_wind(self, strength=None, turn=None):
        self.wind_strength = self.wind_strength if strength is None else strength
        self.wind_turn = self.wind_turn if turn is None else turn
        self.sim.set_wind(self.wind_strength, self.wind_turn)

    def set_speed(self, v):
        self.clock.speed = float(v)

    def slice_height(self) -> float:
        """Metres: the height of the slice the grid wind is drawn on (RenderOptions.slice_height, or
        the scene's default, render.wind_arrows.default_slice_height)."""
        from .wind_arrows import default_slice_height
        h = self.options.slice_height
        return default_slice_height(self.scene) if h is None else float(h)

    def set_slice_height(self, v):
        self.options.slice_height = float(v)

    def _air_rows(self):
        """The air model now, a button for each other model, and the slice's controls."""
        now = self.scene.air.model
        rows = [("text", f"air model: {now}" + ("  (panel)" if self.air_model is not None else ""))]
        rows += [("button", f"air: {m}", lambda m=m: self.set_air(m)) for m in AIR_MODELS if m != now]
        if self.sim.air.has_wind_field:
            rows += [("checkbox", "grid wind", "show_wind"),
                     ("slider", "slice height (m)", "float", self.slice_height(), 0.0,
                      float(self.scene.domain.size[1]), self.set_slice_height)]
        else:
            rows.append(_off("wind slice", "no grid air"))
        return rows

    def panel_rows(self, fps=0.0, frame=None):
        """The panel, top to bottom: ("text", line), ("button", label, action), ("checkbox", label,
        option name), ("slider", label, "float"|"int", value, lo, hi, setter). A control for a
        feature the scene compiled out is a text line saying so, not a slider that does nothing."""
        from .drawables import air_particles
        sim = self.sim
        air = air_particles(sim)
        ground, coll, left = (int(x) for x in sim.snow.respawned.to_numpy())
        rows = [("text", f"scene: {self.scene.name}  (1-9 switch)"),
                ("text", f"fps {fps:5.1f}   sim {self.sim_ms:6.2f} ms/step"),
                ("text", (frame or FrameTimes()).describe()),
                ("text", self.clock.describe())]
        if sim.air.particles() is not None or sim.air.has_wind_field:
            rows.append(("text", sim.air.readout()))
        rows += [("text", f"snow: {sim.snow.count}"),
                ("text", f"respawned: ground {ground}  collision {coll}"
                         + (f"  left {left}" if sim.scene.domain.sides == "open" else "") + f"   t = {sim.t:.1f} s")]
        if getattr(sim, "cover", None) is not None:
            rows.append(("text", self._cover_line()))
        if self.message:
            rows.append(("text", f"not loaded: {self.message}"))
        rows += [("button", "resume" if self.paused else "pause", self.toggle_pause),
                 ("button", "step", lambda: sim.step(1)),
                 ("button", "reset", lambda: self.load(self.path))]
        rows += self._air_rows()
        rows += [("checkbox", "air particles", "show_air") if air is not None else _off("air particles", "none"),
                 ("checkbox", "snow vectors (the seed's dots)", "show_vectors"),
                 ("checkbox", "snow cover", "show_cover") if getattr(sim, "cover", None) is not None
                 else _off("snow cover", "no cover: section"),
                 ("checkbox", "buildings", "show_buildings"),
                 ("slider", "speed (x real time)", "float", self.clock.speed, 0.1, max(4.0, self.clock.speed),
                  self.set_speed)]
        if sim.wind is not None and sim.wind.n > 0:
            rows += [("slider", "wind strength", "float", self.wind_strength, 0.0, 3.0,
                      lambda v: self.set_wind(strength=v)),
                     ("slider", "wind turn (deg)", "float", self.wind_turn, -180.0, 180.0,
                      lambda v: self.set_wind(turn=v))]
        else:
            rows.append(_off("wind", "compiled out"))
        if air is not None:
            rows.append(("slider", "repulsion alpha", "float", float(air.alpha[None]), 0.0, 10.0,
                         lambda v: air.alpha.__setitem__(None, v)))
        else:
            rows.append(_off("repulsion alpha", "no air particles"))
        if "reaction" in sim.features:
            rows.append(("slider", "reaction", "float", float(sim.snow.alpha_b[None]), 0.0, 0.2,
                         lambda v: sim.snow.alpha_b.__setitem__(None, v)))
        else:
            rows.append(_off("reaction", "compiled out"))
        if sim.snow.count:
            rows.append(("slider", "drag b (1/s)", "float", float(sim.snow.b[None]), 0.5, 40.0,
                         lambda v: sim.snow.b.__setitem__(None, v)))
        else:
            rows.append(_off("drag b", "no snow"))
        rows += [("slider", "dt (s)", "float", float(sim.dt), 0.005, 0.1, lambda v: setattr(sim, "dt", float(v))),
                 ("slider", "substeps", "int", int(sim.substeps), 1, 8, lambda v: setattr(sim, "substeps", int(v))),
                 ("text", "space pause  . step  r reset  Esc quit"),
                 ("text", "right-drag orbit, WASD move, left-drag: gust")]
        return rows


    def _cover_line(self) -> str:
        """The cover's readout: its mean and max depth, read from its fields (as stats() gives them,
        without the snapshot stats() takes)."""
        from .cover_shape import depth_readout
        mean, top = depth_readout(self.sim.cover)
        return f"cover: mean {100 * mean:.1f} cm  max {100 * top:.1f} cm"


class Demo:
    """The GGUI window around a DemoState."""

    def __init__(self, scene_path, arch="cpu", size=(1280, 720), first=None, precision="f32", speed=1.0,
                 options=None):
        from .ggui import GGUIDrawer
        check_size(*size)
        self.size = tuple(size)
        # Taichi is initialised (once) by the state, before the window: never re-initialised under it.
        self.state = DemoState(scene_path, arch=arch, first=first, precision=precision, speed=speed,
                               make_drawer=GGUIDrawer, options=options)
        self.window = ti.ui.Window("taichi-snow", self.size, vsync=True)
        self.canvas = self.window.get_canvas()
        self.scene3d = self.window.get_scene()
        self.gui = self.window.get_gui()
        self.drag = None
        self.fps = 0.0
        self.times = FrameTimes()
        self._camera_for = None

    @property
    def sim(self):
        return self.state.sim

    def _camera(self):
        """The GGUI camera, reset to the scene's view whenever a scene is (re)loaded."""
        from .drawables import GROUND_REACH
        from .ggui import make_ti_camera
        if self._camera_for != self.state.views:
            self._camera_for = self.state.views
            self.cam_model = Camera.for_scene(self.state.scene)
            far = 4.0 * GROUND_REACH * float(np.max(self.state.scene.domain.size))
            self.camera = make_ti_camera(self.cam_model, far)
        return self.camera

    # -- input ------------------------------------------------------------------------------
    def handle_keys(self):
        for e in self.window.get_events(ti.ui.PRESS):
            if e.key == ti.ui.ESCAPE:
                self.window.running = False
            elif isinstance(e.key, str):
                self.state.key(e.key)

    def gust_by_hand(self):
        """Left-drag: push the free air near the point under the cursor, along the drag."""
        from .drawables import air_particles
        air = air_particles(self.sim)
        if air is None:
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
            dist = np.linalg.norm(np.asarray(self.state.scene.domain.size) * 0.5 - pos)
            half_h = np.tan(np.radians(cam.fov) / 2) * dist
            aspect = self.size[0] / self.size[1]
            point = pos + f * dist + r * (2 * x - 1) * half_h * aspect + u * (2 * y - 1) * half_h
            dx, dy = x - self.drag[0], y - self.drag[1]
            push = (r * dx * aspect + u * dy) * half_h * 2 / GUST_SECONDS   # metres of drag over GUST_SECONDS
            reach = GUST_RADIUS * self.state.scene.domain.spacing
            air.push(point, np.clip(push, -GUST_CLIP, GUST_CLIP), reach)
        self.drag = (x, y)

    # -- panel ------------------------------------------------------------------------------
    def panel(self):
        opts = self.state.options
        loads = self.state.loads
        with self.gui.sub_window("taichi-snow", 0.01, 0.01, 0.34, 0.85) as g:
            for row in self.state.panel_rows(self.fps, self.times):
                kind = row[0]
                if kind == "text":
                    g.text(row[1])
                elif kind == "button":
                    if g.button(row[1]):
                        row[2]()
                        if self.state.loads != loads:     # reset: the rows are of the old scene
                            return
                elif kind == "checkbox":
                    setattr(opts, row[2], g.checkbox(row[1], getattr(opts, row[2])))
                else:
                    _, label, typ, value, lo, hi, setter = row
                    v = (g.slider_float if typ == "float" else g.slider_int)(label, value, lo, hi)
                    if np.float32(v) != np.float32(value):     # the slider holds f32: moved, not rounded
                        setter(v)

    # -- loop -------------------------------------------------------------------------------
    def frame(self):
        from . import palette
        t0 = time.perf_counter()
        self.state.advance()
        t1 = time.perf_counter()
        camera = self._camera()
        camera.track_user_inputs(self.window, movement_speed=0.5, hold_key=ti.ui.RMB)
        t2 = time.perf_counter()
        self.canvas.set_background_color(palette.SKY_FLAT)
        self.state.drawer.draw(self.scene3d, camera, self.state.options, self.size[0] / self.size[1])
        self.canvas.scene(self.scene3d)
        self.panel()
        t3 = time.perf_counter()
        self.times.add("sim", t1 - t0)
        self.times.add("draw", t3 - t2)
        return t2 - t1          # the camera's input: part of "other"

    def run(self, max_frames=None, screenshot=None):
        n = 0
        last = time.perf_counter()
        try:
            while self.window.running:
                t0 = time.perf_counter()
                self.handle_keys()
                if not self.window.running:
                    break
                self.gust_by_hand()
                t1 = time.perf_counter()
                camera_s = self.frame()
                t2 = time.perf_counter()
                n += 1
                if max_frames is not None and n >= max_frames:
                    if screenshot:
                        Path(screenshot).parent.mkdir(parents=True, exist_ok=True)
                        self.window.save_image(str(screenshot))
                    break
                self.window.show()
                now = time.perf_counter()
                self.times.add("present", now - t2)
                self.times.add("other", (t1 - t0) + camera_s + (t0 - last))   # events, input, the loop
                self.fps = 0.9 * self.fps + 0.1 / max(now - last, 1e-6)
                last = now
        finally:
            self.window.destroy()
            self.state.close()
        return n
