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
- slab_sums.py: its per-chunk sums, each chunk's row over its slab of faces and a list of the rest;
- boundary_layer.py: the boundary-layer wind's flow rate held (periodic sides) or its inflow and
  outflow (open sides), and the rough walls' stress;
- turbulence.py: the eddy viscosity (Smagorinsky's, or the mixing length's), in the momentum and in
  the flakes' random walk; the wall distance it needs.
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
    return ["grid_air", f"advection_{scene.air.advection}"] + (
        ["eddy_viscosity"] if scene.air.turbulence != "none" else []) + (
        ["mixing_length"] if scene.air.turbulence == "mixing_length" else [])


def speed_scales(scene, alpha=None) -> dict:
    return {}


def estimate(cells, spacing, sides, snow_count, air_cell, reaction, **_) -> dict:
    """Bytes of the grid's fields (limits.estimate): its cells, the reaction's per-chunk sums over the
    faces and their outlier lists, and the flakes' sort bins at the grid's cell."""
    import math

    from ..limits import (CHUNKS, CELL_BYTES, GRID_CELL_BYTES, GRID_REACTION_FACE_BYTES, domain_box, grid_cells,
                          grid_faces, grid_shape, outlier_bytes)
    size, periodic = domain_box(cells, spacing, sides)
    shape = grid_shape(size, air_cell or spacing)
    out = math.prod(shape) * GRID_CELL_BYTES
    if reaction > 0 and snow_count > 0:
        out += grid_faces(shape, periodic) * GRID_REACTION_FACE_BYTES
        out += outlier_bytes(snow_count, CHUNKS)
    if snow_count > 1:   # the flakes are sorted by the grid's cells (bins.Bins at min(h))
        out += grid_cells(size, min(s / n for s, n in zip(size, shape)), periodic) * CELL_BYTES
    return {"air.cell": out}


def counts(cells, spacing, sides, snow_count, air_cell, reaction, **_) -> dict:
    """The counts its kernels index with 32-bit ints (limits.counts): cells per axis, then the faces'
    sums, which index (chunk, face) as one 32-bit number."""
    from ..limits import CHUNKS, MAX_CELLS, MAX_GRID_AXIS, domain_box, grid_faces, grid_shape
    cell = air_cell or spacing
    size, periodic = domain_box(cells, spacing, sides)
    shape = grid_shape(size, cell)
    a = max(range(3), key=lambda i: shape[i])
    if shape[a] > MAX_GRID_AXIS:    # the per-axis bound first: it names the axis
        return {"air.cell": (shape[a], MAX_GRID_AXIS, f"grid cells along {'xyz'[a]} ({cells[a] * spacing:g} m "
                             f"/ {cell:g} m per cell)", f"the {MAX_GRID_AXIS} a grid axis may have")}
    rows = CHUNKS if reaction > 0 and snow_count > 0 else 1
    faces = grid_faces(shape, periodic)
    return {"air.cell": (rows * faces, MAX_CELLS, f"grid {'face sums' if rows > 1 else 'faces'} ("
                         f"{' x '.join(str(n) for n in shape)} cells{f', {rows} rows' if rows > 1 else ''})")}
LAYERS_NOTE = " (unused on the grid: its top and bottom are always walls)"   # what `check` adds


def summary(scene, counts) -> str:
    """The grid air's line of `taichi-snow check`: its shape, cell sizes and solver settings."""
    import math

    from ..limits import grid_shape
    a = scene.air
    size = scene.domain.size
    shape = grid_shape(size, a.cell or scene.domain.spacing)
    h = " x ".join(f"{s / n:.4g}" for s, n in zip(size, shape))
    line = (f"air: grid {shape[0]} x {shape[1]} x {shape[2]} = {math.prod(shape)} cells of {h} m "
            f"(air.cell {a.cell or scene.domain.spacing:g} m{'' if a.cell else ' = domain.spacing'}), "
            f"{a.advection}, {a.slip} slip on solids, kinematic viscosity {a.kinematic_viscosity:g} m^2/s, "
            f"pressure to max |div u| <= {a.tolerance:g} 1/s in at most {a.max_iterations} iterations")
    if a.turbulence == "smagorinsky":
        line += f", Smagorinsky's eddy viscosity (C_s {a.smagorinsky:g})"
    elif a.turbulence == "mixing_length":
        line += (f", the eddy viscosity of the larger of Smagorinsky's length (C_s {a.smagorinsky:g}) and the "
                 f"wall's mixing length (limit {a.mixing_limit:g} m)")
    layer = [w for w in scene.wind if w.type == "boundary_layer"]
    if layer:
        from ..physics import friction_velocity
        w = layer[0]
        line += (f"\n  boundary layer: {w.speed:g} m/s at {w.height:g} m over roughness {w.roughness:g} m "
                 f"(u* {friction_velocity(w.speed, w.height, w.roughness):.3g} m/s): rough walls, its flow rate "
                 "held by a body force" if scene.domain.sides == "periodic" else "in through the open sides it blows into, out through the others")
    flat = [axis for axis, n in zip("xyz", shape) if n == 1]
    if flat:
        line += (f"\n  one cell along {', '.join(flat)}: air.cell is about as coarse as the domain there, so the "
                 f"wind cannot vary along {'that axis' if len(flat) == 1 else 'those axes'}")
    return line
