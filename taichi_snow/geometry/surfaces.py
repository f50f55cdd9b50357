"""A scene's solid surfaces as triangle meshes (vertices (n, 3) float64 metres, faces (m, 3) int),
for the renderers and the exporters: every building (boxes and meshes, placed) and the terrain.
"""
from __future__ import annotations

import numpy as np


def box_mesh(lo, hi):
    import trimesh
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    m = trimesh.creation.box(extents=np.maximum(hi - lo, 1e-9))
    m.apply_translation(0.5 * (lo + hi))
    return m


def buildings(scene, solids=None):
    """[(name, trimesh.Trimesh)] of every building in scene order: 'building_<i>'; mesh buildings
    placed as the simulation places them (solids: a geometry.solids.Solids, reused if given)."""
    from .solids import placed_meshes
    placed = dict(solids.placed if solids is not None else placed_meshes(scene))
    out = []
    for i, b in enumerate(scene.buildings):
        out.append((f"building_{i}", placed[i] if b.mesh is not None else box_mesh(b.box.min, b.box.max)))
    return out


def height_grid_mesh(heights, size, lift=0.0):
    """A triangle mesh of a height grid (n_x, n_z) whose values sit at the centres of cells tiling
    the footprint [0, size_x] x [0, size_z], extended to the footprint's edges (the edge cells'
    heights held, as terrain.height_at does): (vertices, faces), faces wound so their normals
    point up."""
    h = np.asarray(heights, float)
    nx, nz = h.shape
    x = np.concatenate([[0.0], (np.arange(nx) + 0.5) * float(size[0]) / nx, [float(size[0])]])
    z = np.concatenate([[0.0], (np.arange(nz) + 0.5) * float(size[2]) / nz, [float(size[2])]])
    hp = np.pad(h, 1, mode="edge") + lift
    X, Z = np.meshgrid(x, z, indexing="ij")
    v = np.stack([X.ravel(), hp.ravel(), Z.ravel()], axis=1)
    idx = np.arange(v.shape[0]).reshape(nx + 2, nz + 2)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    f = np.concatenate([np.stack([a, d, b], 1), np.stack([b, d, c], 1)])   # (x, z) cells, normals +y
    return v, f.astype(np.int64)


def terrain(scene, solids=None):
    """(vertices, faces) of the ground: the terrain's height grid, or the flat footprint."""
    size = scene.domain.size
    heights = solids.heights if solids is not None else None
    if heights is None and scene.terrain is not None:
        from .solids import terrain_heights
        heights = terrain_heights(scene)
    if heights is None:
        heights = np.zeros((1, 1))
    return height_grid_mesh(heights, size)
