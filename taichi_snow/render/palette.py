"""The one palette of both renderers (the canvas and GGUI): RGB in 0..1, and the light.

The canvas shades a box face AMBIENT + (1 - AMBIENT) max(n . SUN, 0) and keeps the open ground at
its colour in the sun; GGUI gets the same ambient and a far point light along SUN of strength
1 - AMBIENT, so a box face has the same shade in both.
"""
import numpy as np

SKY_TOP = (0.24, 0.30, 0.40)
SKY_HORIZON = (0.63, 0.69, 0.75)
SKY_FLAT = tuple(0.5 * (a + b) for a, b in zip(SKY_TOP, SKY_HORIZON))   # GGUI's one background colour

GROUND = (0.33, 0.38, 0.39)          # inside the domain's footprint (blue-grey, a touch of green)
GROUND_GRID = (0.47, 0.53, 0.55)     # the lines every lattice spacing on it
GRID_OPACITY = 0.8                   # ... blended over GROUND at most this much
GROUND_LINE = tuple(g * GRID_OPACITY + c * (1.0 - GRID_OPACITY) for g, c in zip(GROUND_GRID, GROUND))
GROUND_OUTSIDE = (0.19, 0.21, 0.23)  # beyond the footprint
BUILDING = (0.74, 0.37, 0.25)        # warm brick
MOVER = (1.00, 0.52, 0.08)           # orange

FRAME = (0.86, 0.90, 0.96)           # the domain's 12 edges: thin light lines
FIXED_AIR = (0.58, 0.22, 0.78)       # fixed air (layers, walls): purple, as in the seed
FREE_AIR = (0.92, 0.12, 0.10)        # free air: red, as in the seed
SNOW = (1.00, 1.00, 1.00)
COVER = (0.93, 0.95, 0.99)           # the snow cover on the ground and the roofs (a touch blue)
COVER_AMBIENT = 0.52                 # snow scatters: its shade is COVER_AMBIENT + (1 - COVER_AMBIENT) max(n . SUN, 0)
VECTOR = (0.06, 0.12, 0.42)          # velocity vectors: dark blue
WIND_SLOW = (0.30, 0.95, 0.95)       # the grid wind's arrows: cyan at rest ...
WIND_FAST = (1.00, 0.93, 0.10)       # ... to yellow at the slice's fastest

_SUN = np.array([0.55, 0.75, 0.22])  # towards the sun: the top, +z and +x faces all differ
SUN = tuple(float(x) for x in _SUN / np.linalg.norm(_SUN))
AMBIENT = 0.34
FOG_SIDES = 3.0                      # fog: 1/e at this many times the sum of the domain's sides
HAZE_SIDES = 1.6                     # ... in the snowfall look (not --vectors): falling snow hazes the view
SHADOW = 0.45                        # the sun's share left in a shadow (canvas only: GGUI has no shadows)


def lit_up_face() -> float:
    """The shade of an upward face in the sun, AMBIENT + (1 - AMBIENT) SUN_y."""
    return AMBIENT + (1.0 - AMBIENT) * SUN[1]


def fogged(colour, distance, size, sides=FOG_SIDES):
    """Colours (n, 3) seen from `distance` metres (n,) away, faded towards the horizon's colour as
    the canvas's kernels do it per pixel (1/e at `sides` x the sum of the domain's sides)."""
    fog = 1.0 - np.exp(-np.asarray(distance, float) / (sides * float(np.sum(size))))
    return np.asarray(colour, float) * (1.0 - fog[:, None]) + np.asarray(SKY_HORIZON) * fog[:, None]
