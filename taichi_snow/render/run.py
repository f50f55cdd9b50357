"""Headless rendering: PNG stills, GIF and MP4 videos, with GGUI (Vulkan) or the canvas.

`auto` picks GGUI when a Vulkan device answers, else the canvas, and says which.
"""
import os
import subprocess
import sys

import imageio.v2 as imageio
from tqdm import tqdm

from .options import check_size

VIDEO_EXTS = (".gif", ".mp4")

_PROBE = ("import os; os.environ['ENABLE_TAICHI_HEADER_PRINT']='0'; import taichi as ti; "
          "ti.init(arch=ti.cpu, log_level=ti.ERROR); w = ti.ui.Window('probe', (16, 16), show_window=False); "
          "w.get_canvas(); w.destroy(); print('ok')")
_vulkan = None


def vulkan_available() -> bool:
    """Whether GGUI can open a (headless) Vulkan window here; probed once, in a subprocess,
    because a missing driver can abort the process instead of raising."""
    global _vulkan
    if _vulkan is None:
        try:
            r = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=120)
            _vulkan = r.returncode == 0 and r.stdout.strip().endswith("ok")
        except (OSError, subprocess.TimeoutExpired):
            _vulkan = False
    return _vulkan


def make_renderer(kind, sim, width, height, say=print):
    """An object with render(sim, camera, options) -> (height, width, 3) uint8 image and close(),
    and the name of the renderer chosen. Sizes beyond options.MAX_SIDE / MAX_PIXELS raise ValueError."""
    check_size(width, height)
    if kind not in ("auto", "ggui", "canvas"):
        raise ValueError(f"unknown renderer {kind!r}; choose auto, ggui or canvas")
    if kind == "auto":
        kind = "ggui" if vulkan_available() else "canvas"
        say(f"renderer: {kind}" + ("" if kind == "ggui" else " (no Vulkan device; using the Taichi canvas)"))
    if kind == "ggui":
        if not vulkan_available():
            raise RuntimeError("the ggui renderer needs Vulkan (on Debian: apt-get install mesa-vulkan-drivers)")
        from .ggui import HeadlessGGUI
        return HeadlessGGUI(width, height), "ggui"
    return _CanvasAdapter(sim, width, height), "canvas"


class _CanvasAdapter:
    """The canvas behind make_renderer's interface: one CanvasRenderer per Simulation, closed when
    the Simulation changes and on close()."""

    def __init__(self, sim, width, height):
        from .canvas import CanvasRenderer
        self._make = CanvasRenderer
        self.width, self.height = width, height
        self.canvas = CanvasRenderer(sim, width, height)

    def render(self, sim, camera, options):
        if self.canvas.sim is not sim:
            self.canvas.close()
            self.canvas = self._make(sim, self.width, self.height)
        return self.canvas.render(camera, options)

    def close(self):
        self.canvas.close()


def check_video(path) -> str:
    """The video's suffix, lower case; ValueError unless it is one of VIDEO_EXTS."""
    ext = os.path.splitext(str(path))[1].lower()
    if ext not in VIDEO_EXTS:
        raise ValueError(f"{path}: a video must end in {' or '.join(VIDEO_EXTS)}, not {ext or 'no suffix'!r}")
    return ext


def video_writer(path, fps):
    """An imageio writer for a .gif or .mp4 (VIDEO_EXTS); any other suffix raises ValueError."""
    ext = check_video(path)
    if ext == ".gif":
        return imageio.get_writer(path, mode="I", duration=1000.0 / fps, loop=0)
    return imageio.get_writer(path, fps=fps, codec="libx264", quality=8, macro_block_size=2,
                              ffmpeg_log_level="error")


def render_run(sim, camera, options, frames, out_png=None, video=None, every=1, renderer="auto",
               size=(1280, 720), fps=24, say=print, progress=True):
    """Step the simulation `frames` times, adding a video frame after every `every` steps
    (frames // every in all), and save the final state as a PNG.

    Time runs on fixed steps, not on the clock: each video frame is `every` steps of dt, so the
    video shows every x dt seconds of simulated time per 1/fps seconds of video; at the seed's
    dt = 1/24 s, every = 1 and fps = 24 it plays in real time. The video's suffix and the size are
    checked before anything is stepped (ValueError). Returns the renderer's name and the number of
    video frames."""
    if video:
        check_video(video)
    check_size(*size)
    r, name = make_renderer(renderer, sim, size[0], size[1], say=say)
    writer = None
    n_video = 0
    img = None
    try:
        writer = video_writer(video, fps) if video else None
        for k in tqdm(range(frames), disable=not progress or frames < 30, desc="render", unit="frame"):
            sim.step(1)
            if writer is not None and (k + 1) % every == 0:
                img = r.render(sim, camera, options)
                writer.append_data(img)
                n_video += 1
        if img is None or frames % every != 0 or writer is None:
            img = r.render(sim, camera, options)
        if out_png:
            os.makedirs(os.path.dirname(os.path.abspath(out_png)), exist_ok=True)
            imageio.imwrite(out_png, img)
    finally:
        if writer is not None:
            writer.close()
        r.close()
    return name, n_video
