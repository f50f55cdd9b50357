"""How heavy the falling snow is, and each flake's share of it: the reaction's alpha_b (eq. 2.13).

The flake count samples the snow; it does not set its mass. The airborne snow's concentration C (kg
of snow in a cubic metre of air) is `snow.concentration` where the scene gives it, else the
snowfall's: C = rho_s * rate / v, from the cover's `rate` (depth per hour of snowfall) and `density`
(their defaults, 2 cm/h at 100 kg/m^3, where the scene has no cover) over the still-air fall speed v.
The `count` flakes share that snow over the volume they fall through, A * fall (the spawn box's
footprint times the mean height a flake falls from it, as the cover's budget counts it), so a flake
weighs m = C A fall / count, and as a share of an air particle's mass, rho_air spacing^3 (the
grid's coupling counts it the same way):

    alpha_b = C A fall / (count rho_air spacing^3)

So 1k and 1M flakes push the air equally hard, and real snowfall (~6e-4 kg/m^3, a mass loading of
5e-4) barely moves the wind. A scene that gives `snow.reaction` keeps the seed's meaning: alpha_b
per flake, whatever the count (the seed's scenes and the `paper` integrator's trade points).

Plain NumPy: `check` and the Simulation resolve the scene with the same numbers.
"""
import math

import numpy as np

from .cover import budget
from .physics import RHO_AIR

# A moderate snowfall: the cover's defaults (scene/schema.py reads them here), and the snowfall of a
# scene without a cover
DEFAULT_RATE_CM_H = 2.0      # cm of depth an hour on open flat ground
DEFAULT_DENSITY = 100.0      # kg/m^3 of the settled snow


def concentration(scene) -> float:
    """C, kg of airborne snow per m^3 of air: `snow.concentration`, else the snowfall's
    density * rate / fall speed (0 where the flakes have no drag: they do not linger in the air)."""
    s = scene.snow
    if s.concentration is not None:
        return float(s.concentration)
    rate, density = ((scene.cover.rate, scene.cover.density) if scene.cover is not None
                     else (DEFAULT_RATE_CM_H, DEFAULT_DENSITY))
    v = budget.fall_speed({"fall_speed": s.fall_speed, "drag": s.drag, "reach": s.reach}, scene.domain.spacing)
    if not math.isfinite(v) or v <= 0:
        return 0.0
    return float(density) * float(rate) / 100.0 / 3600.0 / v


def flight_volume(scene, solids=None) -> float:
    """A * fall (m^3): the spawn box's footprint times the mean height a flake falls from its middle
    onto the surfaces under it (ground, roofs, terrain, mesh tops: `solids`, geometry/solids.py), on
    the cover's columns where the scene has a cover (so the reaction's snow is the cover's), else on
    columns of the spacing. At least one spacing high."""
    d = scene.domain
    cell = scene.cover.cell if scene.cover is not None else d.spacing
    shape, cells = budget.columns(d.size, cell)
    base, _ = budget.roofs([(tuple(lo), tuple(hi)) for lo, hi in scene.boxes()], shape, cells)
    if solids is not None:
        cx, cz = np.meshgrid((np.arange(shape[0]) + 0.5) * cells[0], (np.arange(shape[1]) + 0.5) * cells[1],
                             indexing="ij")
        base = np.maximum(base, np.maximum(solids.ground(cx, cz), solids.tops(cx, cz)))
    area, fall = budget.flight(base, cells, scene.snow.spawn.min, scene.snow.spawn.max)
    return max(area, 0.0) * max(fall, float(d.spacing))


def air_particle_mass(scene) -> float:
    return RHO_AIR * float(scene.domain.spacing) ** 3


def reacts(reaction, concentration) -> bool:
    """Whether the snow pushes on the air at all, from the keys as a scene file gives them (None:
    not given): for the memory estimate, before the scene's volumes are known."""
    return reaction > 0 if reaction is not None else concentration != 0


def alpha_b(scene, solids=None) -> float:
    """Eq. 2.13's alpha_b, a flake's mass over an air particle's: `snow.reaction` where given, else
    the share of the snowfall's mass (the module's docstring); 0 without flakes."""
    s = scene.snow
    if s.reaction is not None:
        return float(s.reaction)
    if s.count <= 0:
        return 0.0
    return concentration(scene) * flight_volume(scene, solids) / (s.count * air_particle_mass(scene))


def loading(scene, solids=None) -> float:
    """The airborne snow's concentration C in kg/m^3 that the scene's alpha_b amounts to (with
    `snow.reaction` given, what that many flakes of that weight make)."""
    if scene.snow.reaction is None:
        return concentration(scene)
    v = flight_volume(scene, solids)
    return float(scene.snow.reaction) * scene.snow.count * air_particle_mass(scene) / v if v > 0 else 0.0


def resolve(scene, solids=None):
    """The scene with `snow.reaction` set to its alpha_b (the scene itself where it gives one)."""
    if scene.snow.reaction is not None:
        return scene
    return scene.replace(**{"snow.reaction": alpha_b(scene, solids)})


def describe(scene, solids=None) -> str:
    """check's line: the snow's mass in the air, and where its alpha_b comes from."""
    c, ab = loading(scene, solids), alpha_b(scene, solids)
    if ab == 0:
        return "snow's mass in the air: no reaction on the air (alpha_b 0)"
    if scene.snow.reaction is not None:
        how = f"snow.reaction {ab:.3g} per flake as given (the seed's meaning: it grows with snow.count)"
    else:
        src = "snow.concentration" if scene.snow.concentration is not None else "the snowfall"
        how = f"alpha_b {ab:.3g} per flake: {src} shared by {scene.snow.count} flakes"
    return (f"snow's mass in the air: {c:.3g} kg/m^3, a mass loading of {c / RHO_AIR:.3g} (heavy snowfall: "
            f"~6e-4 kg/m^3); {how}")
