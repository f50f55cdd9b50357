"""`air.model: none`: no air to simulate, one implementation of the air interface (air/base.py).

- still_air.py: StillAir, the conventional foil of the thesis (3.1): each flake drags against a
  seeded random jitter about still air, at the lattice's mean density.
"""
# The model's Taichi-free side, read by the registry (air/__init__.py) before anything is built.
IMPLEMENTATION = "taichi_snow.still.still_air:StillAir"
LATTICE = False


def configure(scene, layout, on_cpu):
    """No air: no wind, movers, solids of the air or reaction."""
    from ..config import StepConfig, common
    return StepConfig(moves_air=False, has_movers=False, viscous=False, collides=False, reacts=False,
                      **common(scene, on_cpu))


def feature_tags(scene) -> list:
    return ["conventional_jitter"]


def speed_scales(scene, alpha=None) -> dict:
    return {}


def estimate(**_) -> dict:
    return {}


def counts(**_) -> dict:
    return {}
LAYERS_NOTE = ""


def summary(scene, counts) -> str:
    """The air's line of `taichi-snow check`: no air particles (layout.counts_line of zeros)."""
    from ..layout import counts_line
    return counts_line(counts)
