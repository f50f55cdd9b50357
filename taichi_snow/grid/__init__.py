"""Grid air: an incompressible fluid on a staggered (MAC) grid (`air.model: grid`), one implementation
of the air interface (air/base.py).

- grid_air.py: GridAir, a scene on the fluid (wind, buildings, terrain, movers as solid spheres)
  and the interface's members (the wind at a flake, the deposit of its reaction, solids);
- fluid.py: the solver's step (advection, viscosity, walls, pressure projection);
- mac.py: the staggered layout, interpolation stencils, divergence and gradients;
- advect.py: semi-Lagrangian and MacCormack advection;
- pressure.py: the MGPCG pressure solve, written once with two launch strategies (one serial launch
  for small grids on the CPU, host-iterated parallel kernels otherwise);
- levels.py: its multigrid levels in flat arrays (colours, neighbours, parents, children);
- coupling.py: the snow's reaction onto the faces (the transposed interpolation);
- turbulence.py: the Smagorinsky eddy diffusivity and the flakes' random walk in it.
"""

# The model's Taichi-free side, read by the registry (air/__init__.py) before anything is built.
IMPLEMENTATION = "taichi_snow.grid.grid_air:GridAir"
LATTICE = False


def configure(scene, layout, on_cpu):
    """No air particles: the wind, buildings, movers and reaction act on the grid."""
    from ..config import StepConfig, common
    return StepConfig(moves_air=True, has_movers=bool(scene.movers), viscous=scene.air.kinematic_viscosity > 0,
                      collides=bool(scene.buildings) or bool(scene.movers),
                      reacts=scene.snow.reaction > 0 and scene.snow.count > 0, **common(scene, on_cpu))


def feature_tags(scene) -> list:
    return ["grid_air", f"advection_{scene.air.advection}"]


def speed_scales(scene, alpha=None) -> dict:
    return {}
