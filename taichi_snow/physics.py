"""The physical constants and the formulas that several modules share, declared once (no Taichi).

Kernels read these as compile-time constants; scene validation, the cover's budget, the watchdog's
speed bound and the NumPy reference read them as plain floats.
"""
import math

GRAVITY = 9.81        # m/s^2
RHO_AIR = 1.25        # kg/m^3
KAPPA = 0.41          # von Karman's constant
Z0_SNOW = 1e-4        # m: the aerodynamic roughness of a snow surface
NEIGHBOURS = 26       # lattice neighbours of an air particle within the repulsion's reach (3 x 3 x 3 - 1)


def still_air_sigma(reach: float, spacing: float) -> float:
    """The mean of sum_j w2 around a random point of the air lattice, n pi r_e^3 / 3 with
    n = 1 / spacing^3 and r_e = reach x spacing (docs/model.md, Scale)."""
    re = reach * spacing
    return math.pi * re ** 3 / (3.0 * spacing ** 3)


def drag_from_fall_speed(fall_speed: float, reach: float, spacing: float) -> float:
    """The drag coefficient b that gives `fall_speed` in still air: g = b sigma v (2.11 at rest)."""
    return GRAVITY / (fall_speed * still_air_sigma(reach, spacing))


def fall_speed(b: float, reach: float, spacing: float) -> float:
    """The still-air fall speed g / (b sigma) of drag coefficient b (infinite with no drag)."""
    return GRAVITY / (b * still_air_sigma(reach, spacing)) if b > 0 else math.inf


def scene_sigma(scene) -> float:
    return still_air_sigma(scene.snow.reach, scene.domain.spacing)


def scene_drag(scene) -> float:
    """b from the scene's `snow.drag`, or from its `snow.fall_speed`."""
    if scene.snow.drag is not None:
        return float(scene.snow.drag)
    return drag_from_fall_speed(scene.snow.fall_speed, scene.snow.reach, scene.domain.spacing)


def log_law(y, height, roughness):
    """The surface layer's log law as a share of its speed at `height`: U(y) / U(height) =
    ln((y + z0) / z0) / ln((height + z0) / z0), 0 at and under the ground (y NumPy or a float)."""
    import numpy as np
    y = np.maximum(np.asarray(y, float), 0.0)
    return np.log((y + roughness) / roughness) / math.log((height + roughness) / roughness)


def friction_velocity(speed, height, roughness) -> float:
    """u* = KAPPA speed / ln((height + z0) / z0), m/s: the log law's, for `speed` at `height`."""
    return KAPPA * speed / math.log((height + roughness) / roughness)


def wall_drag(distance, roughness) -> float:
    """C_d = (KAPPA / ln((distance + z0) / z0))^2: the log law's wall stress u*^2 = C_d U^2, U read at
    `distance` from the wall."""
    return (KAPPA / math.log((distance + roughness) / roughness)) ** 2
