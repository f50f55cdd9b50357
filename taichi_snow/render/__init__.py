"""Rendering a Simulation: the offscreen canvas (Taichi kernels, any backend) and GGUI (Vulkan).

Both draw the same things the same way: `geometry` decides what is drawn (boxes, the domain frame,
the ground, the air shown, the mover spheres), `palette` its colours and light, `options` what a
frame shows and the largest frame, `camera` the view, `wind` the grid air's arrows on a slice,
`cover` the snow cover (scenes with a cover: section) as both draw it, `shapes` a scene's mesh
buildings and terrain as both draw them (`bvh`: the canvas's hierarchy of their triangles).
`run` holds the headless driver (stills and videos). The submodules `canvas` (CanvasRenderer) and `ggui` (GGUIDrawer, HeadlessGGUI) hold the
renderers.
"""
from .camera import Camera
from .options import MAX_PIXELS, MAX_SIDE, RenderOptions, check_size
from .run import VIDEO_EXTS, check_video, make_renderer, render_run, video_writer, vulkan_available

__all__ = ["Camera", "RenderOptions", "MAX_SIDE", "MAX_PIXELS", "check_size", "VIDEO_EXTS", "check_video",
           "make_renderer", "render_run", "video_writer", "vulkan_available"]
