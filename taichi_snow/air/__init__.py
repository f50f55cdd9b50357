"""The air models behind one interface (base.py), and their registry.

An air model is chosen by the scene's `air.model`; `MODELS` maps each name to the module and class
that implement it, and `build` makes the one a scene asks for. Adding a model is its own package
plus one line here (or a call to `register`): nothing else in the project asks which model runs.

  particles  the seed's particle air, kept roughly incompressible by pairwise repulsion (particles/)
  grid       an incompressible fluid on a MAC grid (grid/)
  none       no air: the flakes drag against a seeded jitter about still air (still.py)

This module imports no Taichi, so that the scene schema can list the models.
"""
import importlib

MODELS = {
    "particles": ("taichi_snow.particles.particle_air", "ParticleAir"),
    "grid": ("taichi_snow.grid.grid_air", "GridAir"),
    "none": ("taichi_snow.air.still", "StillAir"),
}


def names() -> tuple:
    return tuple(MODELS)


def register(name: str, module: str, cls: str):
    """Add an air model `name`, implemented by class `cls` of `module` (made as `cls.build(...)`)."""
    MODELS[name] = (module, cls)


def model_class(name: str):
    module, cls = MODELS[name]
    return getattr(importlib.import_module(module), cls)


def resolve(scene, layout) -> str:
    """The model that runs `scene`: its `air.model`, except that a particle scene whose lattice holds
    no air particle gets the still air."""
    name = scene.air.model
    if name == "particles" and len(layout.air_pos) == 0:
        name = "none"
    return name


def build(scene, layout, cfg, wind, solids=None):
    """The air of `scene` (after runtime.ensure, inside the Simulation's arena), by the model's
    classmethod `build`; its step flags came from the model's classmethod `configure` (config.py)."""
    return model_class(resolve(scene, layout)).build(scene, layout, cfg, wind, solids)
