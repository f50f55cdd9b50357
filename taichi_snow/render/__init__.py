"""Rendering a Simulation: the offscreen canvas (Taichi kernels, any backend), GGUI (Vulkan) and the window.

Both renderers draw the same things the same way:
- drawables.py: what is drawn (boxes, the domain frame, the ground, the air shown, the mover spheres);
- palette.py: colours and light; options.py: what a frame shows, and the largest frame; camera.py: the view;
- wind_arrows.py: the grid air's wind as arrows on a slice;
- cover_shape.py: the snow cover as both draw it;
- shapes.py: mesh buildings and terrain as both draw them; bvh.py: the canvas's hierarchy of their triangles;
- canvas.py (CanvasRenderer) with its parts canvas_solids.py, canvas_cover.py and canvas_overlays.py;
- ggui.py (GGUIDrawer, HeadlessGGUI);
- run.py: the headless driver (stills and videos);
- window.py: the interactive demo (GGUI window, sliders, keys).
"""
from .camera import Camera
from .options import MAX_PIXELS, MAX_SIDE, RenderOptions, check_size
from .run import VIDEO_EXTS, check_video, make_renderer, render_run, video_writer, vulkan_available

__all__ = ["Camera", "RenderOptions", "MAX_SIDE", "MAX_PIXELS", "check_size", "VIDEO_EXTS", "check_video",
           "make_renderer", "render_run", "video_writer", "vulkan_available"]
