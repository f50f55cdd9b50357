"""Grid air: an incompressible fluid on a staggered (MAC) grid (`air.model: grid`), one implementation
of the air interface (air/base.py).

- grid_air.py: GridAir, a scene on the fluid (wind, buildings, terrain, movers as solid spheres)
  and the interface's members (the wind at a flake, the deposit of its reaction, solids);
- fluid.py: the solver's step (advection, viscosity, walls, pressure projection);
- mac.py: the staggered layout, interpolation stencils, divergence and gradients;
- advect.py: semi-Lagrangian and MacCormack advection;
- pressure.py and pressure_small.py: the MGPCG pressure solve (many launches, and one launch for small grids);
- coupling.py: the snow's reaction onto the faces (the transposed interpolation);
- turbulence.py: the Smagorinsky eddy diffusivity and the flakes' random walk in it.
"""
