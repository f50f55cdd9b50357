"""Headless rendering: PNG stills, GIF and MP4 videos, with GGUI (Vulkan) or the canvas.

`auto` picks GGUI when a Vulkan device answers, else the canvas, and says which.
"""
import os
import subprocess
import sys

import imageio.v2 as imageio
import numpy as np
from tqdm import tqdm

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
    """A callable (sim, camera, options) -> uint8 image, and the name of the renderer chosen."""
    if kind == "auto":
        kind = "ggui" if vulkan_available() else "canvas"
        say(f"renderer: {kind}" + ("" if kind == "ggui" else " (no Vulkan device; using the Taichi canvas)"))
    if kind == "ggui":
        if not vulkan_available():
            raise RuntimeError("the ggui renderer needs Vulkan (on Debian: apt-get install mesa-vulkan-drivers)")
        from .ggui_view import HeadlessGGUI
        r = HeadlessGGUI(width, height)
        return r, "ggui"
    from .canvas import CanvasRenderer
    c = CanvasRenderer(sim, width, height)
    return _CanvasAdapter(c), "canvas"


class _CanvasAdapter:
    def __init__(self, canvas):
        self.canvas = canvas

    def render(self, sim, camera, options):
        if self.canvas.sim is not sim:
            from .canvas import CanvasRenderer
            self.canvas = CanvasRenderer(sim, self.canvas.width, self.canvas.height)
        return self.canvas.render(camera, options)

    def close(self):
        pass


def video_writer(path, fps):
    ext = os.path.splitext(path)[1].lower()
    if ext == ".gif":
        return imageio.get_writer(path, mode="I", duration=1000.0 / fps, loop=0)
    if ext == ".mp4":
        return imageio.get_writer(path, fps=fps, codec="libx264", quality=8, macro_block_size=2,
                                  ffmpeg_log_level="error")
    raise ValueError(f"{path}: video must end in .gif or .mp4")


def render_run(sim, camera, options, frames, out_png=None, video=None, every=1, renderer="auto",
               size=(1280, 720), fps=24, say=print, progress=True):
    """Step the simulation `frames` times, adding a video frame after every `every` steps
    (frames // every in all), and save the final state as a PNG.
    Returns the name of the renderer used and the number of video frames."""
    r, name = make_renderer(renderer, sim, size[0], size[1], say=say)
    writer = video_writer(video, fps) if video else None
    n_video = 0
    img = None
    try:
        for k in tqdm(range(frames), disable=not progress or frames < 30, desc="render", unit="frame"):
            sim.step(1)
            if writer is not None and (k + 1) % every == 0:
                img = r.render(sim, camera, options)
                writer.append_data(img)
                n_video += 1
        if img is None or frames % every != 0 or writer is None:
            img = r.render(sim, camera, options)
        if not np.isfinite(img).all():
            raise RuntimeError("rendered image is not finite")
        if out_png:
            os.makedirs(os.path.dirname(os.path.abspath(out_png)), exist_ok=True)
            imageio.imwrite(out_png, img)
    finally:
        if writer is not None:
            writer.close()
        r.close()
    return name, n_video
