"""The air models behind one interface (base.py), and their registry.

An air model is a package, chosen by the scene's `air.model`. `MODELS` maps each name to it; the
package's own `__init__` holds its Taichi-free side (`configure`: the step's flags; `feature_tags`;
`speed_scales`: the speeds it sets, for the watchdog's bound; `estimate` and `counts`: its memory
and 32-bit counts, for the scene's limits; `summary` and `LAYERS_NOTE`: its lines of `taichi-snow
check`; `LATTICE`: whether it starts on the air lattice) and names its implementation, an
`AirModel` (base.py) made by `build`. Adding a model is its own package plus one line here (or a
call to `register`): nothing else in the project asks which model runs.

  particles  the seed's particle air, kept roughly incompressible by pairwise repulsion (particles/)
  grid       an incompressible fluid on a MAC grid (grid/)
  none       no air: the flakes drag against a seeded jitter about still air (still/)

This package's `__init__` imports no Taichi, so that the scene schema can list the models and the
command line can check a scene without starting Taichi.

- base.py: AirModel, the interface, and the Sample that a flake reads.
"""
import importlib

MODELS = {
    "particles": "taichi_snow.particles",
    "grid": "taichi_snow.grid",
    "none": "taichi_snow.still",
}


def names() -> tuple:
    return tuple(MODELS)


def register(name: str, package: str):
    """Add an air model `name`, given by `package` (a module with IMPLEMENTATION, configure,
    feature_tags and speed_scales, as the shipped models' packages have)."""
    MODELS[name] = package


def spec(name: str):
    """The Taichi-free side of model `name`: its package (configure, feature_tags, speed_scales)."""
    return importlib.import_module(MODELS[name])


def model_class(name: str):
    """The AirModel class of model `name` (imports Taichi)."""
    module, _, cls = spec(name).IMPLEMENTATION.partition(":")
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
    classmethod `build`; its step flags came from the model's `configure` (config.build)."""
    return model_class(resolve(scene, layout)).build(scene, layout, cfg, wind, solids)
