"""Real geometry: mesh buildings and terrain, read with trimesh and imageio, in plain NumPy.

- mesh.py: a building's mesh file, loaded once (cached), checked (readable, not empty,
  watertight), placed (scale, a turn about y, a position) and voxelized;
- terrain.py: the ground's height over the footprint, from a greyscale heightmap or a mesh;
- solids.py: what the simulation needs of them: a signed distance grid of the meshes at the
  snow's collision resolution, the terrain's height grid, and the questions the lattice, the
  grid air and the cover ask (is a point solid? how high is each column's top surface?);
- surfaces.py: the terrain's and the meshes' top surfaces as height grids and meshes (for the cover and export);
- field.py: the same distance and heights as Taichi fields, and the flakes' collision with them.

Validation (scene/validate.py) calls these checks, so a bad file is a one-line SceneError that
names the scene file, the line and the key, before anything reaches Taichi.
"""
