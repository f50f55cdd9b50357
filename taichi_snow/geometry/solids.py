"""A scene's mesh buildings and terrain as the simulation meets them, in NumPy.

- `sdf`: the signed distance (metres, negative inside) to the union of the mesh buildings, on a
  grid of `pitch` over their bounding box (PAD voxels more on each side). Far from the surface it
  comes from the meshes' voxels by Euclidean distance transforms (scipy); within BAND voxels of
  the surface it is the exact distance to the triangles (trimesh), less MARGIN pitches, so that
  the trilinear distance the flakes meet stays negative a little outside the true surface (a
  trilinear blend of exact distances overshoots near a convex edge by up to half a pitch:
  measured 0.45 at a 90-degree ridge turned 20 degrees to the grid): a flake kept where it is positive is outside the mesh, and the surface it meets is smooth, not
  the voxels' staircase.
- `heights`: the terrain's height grid (terrain.py), or None for flat ground at y = 0.

The pitch is the snow's collision resolution: a quarter of the air's spacing, or the collision
distance where that is finer (but no finer than a sixteenth of the spacing).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import mesh as meshes
from . import terrain as terrains

PAD = 3          # voxels of free space around the meshes' box in the distance grid
BAND = 3         # voxels from the surface where the distance is the exact one
MARGIN = 0.6     # pitches: the exact distance is lowered by this (conservative near convex edges)
FAR = 1e6        # the distance reported outside the grid (m): far from every mesh


def pitch_for(spacing, collision_distance) -> float:
    s = float(spacing)
    cd = float(collision_distance) if collision_distance is not None else 0.5 * s
    return float(min(0.25 * s, max(cd, s / 16.0)))


def placed_meshes(scene):
    """[(index in scene.buildings, placed trimesh)] of the scene's mesh buildings (validated)."""
    out = []
    for i, b in enumerate(scene.buildings):
        if b.mesh is not None:
            m, reason = meshes.load(b.mesh)
            if m is None:
                raise ValueError(f"{scene.source}: buildings[{i}].mesh: {reason}")
            out.append((i, meshes.place(m, b.position, b.scale, b.rotate)))
    return out


def terrain_heights(scene, size=None):
    """The terrain's heights (n_x, n_z), or None when the scene has no terrain."""
    t = scene.terrain
    if t is None:
        return None
    size = scene.domain.size if size is None else size
    if t.heightmap is not None:
        h, reason = terrains.read_heightmap(t.heightmap, t.height)
    else:
        m, reason = meshes.load(t.mesh, watertight=False)
        h = None if m is None else terrains.sample_mesh(m, size, pitch_for(scene.domain.spacing,
                                                                           scene.snow.collision_distance))
    if h is None:
        raise ValueError(f"{scene.source}: terrain: {reason}")
    return h


def union_bounds(placed):
    lo = np.min([m.bounds[0] for _, m in placed], axis=0)
    hi = np.max([m.bounds[1] for _, m in placed], axis=0)
    return lo, hi


def exact_band(sdf, origin, pitch, placed):
    """The voxel distance with its values within BAND voxels of the surface replaced by the exact
    signed distance to the union of the meshes, less MARGIN pitches."""
    import trimesh
    idx = np.argwhere(np.abs(sdf) <= BAND * pitch)
    pts = origin + idx * pitch
    exact = np.full(len(pts), np.inf)
    reach = (BAND + 1) * pitch
    for _, m in placed:
        near = np.flatnonzero(np.all((pts >= m.bounds[0] - reach) & (pts <= m.bounds[1] + reach), axis=1))
        if len(near):   # trimesh: positive inside
            exact[near] = np.minimum(exact[near], -trimesh.proximity.signed_distance(m, pts[near]))
    ok = np.isfinite(exact)
    out = sdf.copy()
    out[tuple(idx[ok].T)] = exact[ok] - MARGIN * pitch
    return out


@dataclass
class Solids:
    size: np.ndarray
    pitch: float
    origin: np.ndarray | None      # the centre of voxel (0, 0, 0) of sdf
    sdf: np.ndarray | None         # (nx, ny, nz) float32, metres
    heights: np.ndarray | None     # the terrain (n_x, n_z), metres
    placed: list                   # [(building index, trimesh)]

    @classmethod
    def build(cls, scene):
        from scipy import ndimage
        size = np.asarray(scene.domain.size, float)
        pitch = pitch_for(scene.domain.spacing, scene.snow.collision_distance)
        placed = placed_meshes(scene)
        origin = sdf = None
        if placed:
            lo, hi = union_bounds(placed)
            base = (np.floor(lo / pitch) - PAD).astype(np.int64)
            top = (np.ceil(hi / pitch) + PAD).astype(np.int64)
            occ = np.zeros(tuple(int(n) for n in top - base + 1), bool)
            for _, m in placed:
                v, o = meshes.voxelize(m, pitch)
                at = np.rint(o / pitch).astype(np.int64) - base
                at = np.maximum(at, 0)
                end = np.minimum(at + v.shape, occ.shape)
                occ[at[0]:end[0], at[1]:end[1], at[2]:end[2]] |= v[:end[0] - at[0], :end[1] - at[1], :end[2] - at[2]]
            out = ndimage.distance_transform_edt(~occ) * pitch
            inn = ndimage.distance_transform_edt(occ) * pitch
            sdf = np.where(occ, -(inn - 0.5 * pitch), out - 0.5 * pitch)
            origin = base.astype(np.float64) * pitch
            sdf = exact_band(sdf, origin, pitch, placed).astype(np.float32)
        return cls(size, pitch, origin, sdf, terrain_heights(scene, size), placed)

    @property
    def has_meshes(self) -> bool:
        return self.sdf is not None

    def distance(self, p) -> np.ndarray:
        """The signed distance to the meshes at points p (n, 3), trilinear (FAR off the grid)."""
        p = np.atleast_2d(np.asarray(p, float))
        if self.sdf is None:
            return np.full(len(p), FAR)
        from scipy import ndimage
        f = ((p - self.origin) / self.pitch).T
        inside = np.all((f >= 0) & (f <= np.array(self.sdf.shape)[:, None] - 1), axis=0)
        out = np.full(len(p), FAR)
        if inside.any():
            out[inside] = ndimage.map_coordinates(self.sdf, f[:, inside], order=1, mode="nearest")
        return out

    def ground(self, x, z) -> np.ndarray:
        if self.heights is None:
            return np.zeros(np.shape(x))
        return terrains.height_at(self.heights, self.size, x, z)

    def solid(self, p) -> np.ndarray:
        """True where points p (n, 3) lie in a mesh building (exactly: trimesh's containment, not the
        conservative distance the snow meets) or under the terrain: the air's fixed particles and
        solid cells."""
        p = np.atleast_2d(np.asarray(p, float))
        out = p[:, 1] < self.ground(p[:, 0], p[:, 2])
        for _, m in self.placed:
            near = np.flatnonzero(np.all((p >= m.bounds[0]) & (p <= m.bounds[1]), axis=1) & ~out)
            if len(near):
                out[near] = m.contains(p[near])
        return out

    def blocked(self, p) -> np.ndarray:
        """True where a flake at p (n, 3) would be in a mesh (the conservative distance it meets) or
        under the terrain."""
        p = np.atleast_2d(np.asarray(p, float))
        return (self.distance(p) < 0.0) | (p[:, 1] < self.ground(p[:, 0], p[:, 2]))

    def tops(self, x, z) -> np.ndarray:
        """The height of the highest mesh surface over each point (x, z): the highest zero crossing
        of the distance (bilinear in x and z, linear in y, as the flakes meet it) along the vertical
        through the point, or -inf where no mesh stands over it."""
        shape = np.shape(x)
        x, z = np.asarray(x, float).ravel(), np.asarray(z, float).ravel()
        out = np.full(x.shape, -np.inf)
        if self.sdf is None:
            return out.reshape(shape)
        nx, ny, nz = self.sdf.shape
        fx, fz = (x - self.origin[0]) / self.pitch, (z - self.origin[2]) / self.pitch
        ok = (fx >= 0) & (fx <= nx - 1) & (fz >= 0) & (fz <= nz - 1)
        fx, fz = fx[ok], fz[ok]
        i, k = np.minimum(np.floor(fx).astype(int), nx - 2), np.minimum(np.floor(fz).astype(int), nz - 2)
        tx, tz = (fx - i)[:, None], (fz - k)[:, None]
        col = ((self.sdf[i, :, k] * (1 - tx) + self.sdf[i + 1, :, k] * tx) * (1 - tz)
               + (self.sdf[i, :, k + 1] * (1 - tx) + self.sdf[i + 1, :, k + 1] * tx) * tz)   # (n, ny)
        solid = col < 0.0
        has = solid.any(axis=1)
        j = ny - 1 - np.argmax(solid[:, ::-1], axis=1)
        n = np.arange(len(j))
        below, above = col[n, j], col[n, np.minimum(j + 1, ny - 1)]      # < 0, >= 0 (PAD free voxels)
        h = self.origin[1] + (j + below / np.minimum(below - above, -1e-12)) * self.pitch
        sel = np.flatnonzero(ok)
        out[sel[has]] = h[has]
        return out.reshape(shape)
