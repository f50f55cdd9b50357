"""What a frame shows (RenderOptions) and the largest frame either renderer accepts."""
from dataclasses import dataclass

# The largest frame: 8192 pixels a side (a common Vulkan image limit) and 8K UHD's pixel count. The
# canvas keeps about 44 bytes a pixel (colour, depth, surface id, 5 coverage layers, the uint8
# image), so the biggest frame takes ~1.5 GB; a frame of 100000 x 100000 would want 440 GB.
MAX_SIDE = 8192
MAX_PIXELS = 7680 * 4320


@dataclass
class RenderOptions:
    show_air: bool = False        # free air red, fixed air (layers, walls) purple
    show_vectors: bool = False    # the seed's view: hard snow dots and velocity vectors (length = vel * vector_scale
                                  # seconds), the light fog; off: soft flakes with streaks, and haze (the snowfall look)
    show_buildings: bool = True
    vector_scale: float = 0.5
    snow_size: float = 0.35       # flake radius in metres (projected; at least 1 pixel)
    show_cover: bool = True       # scenes with a cover: the snow lying on the ground and the roofs
    show_wind: bool = True        # grid air only: the wind as arrows on a horizontal slice (render/wind_arrows.py)
    slice_height: float = None    # metres; None: half the tallest building, or a quarter of the domain


def check_size(width, height) -> None:
    """Raise ValueError unless width x height is a frame both renderers can draw."""
    w, h = int(width), int(height)
    if w < 1 or h < 1:
        raise ValueError(f"frame size {w}x{h}: width and height must be positive")
    if w > MAX_SIDE or h > MAX_SIDE:
        raise ValueError(f"frame size {w}x{h}: at most {MAX_SIDE} pixels a side")
    if w * h > MAX_PIXELS:
        raise ValueError(f"frame size {w}x{h}: at most {MAX_PIXELS} pixels ({w * h} asked)")
