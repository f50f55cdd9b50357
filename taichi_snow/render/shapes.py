"""A scene's mesh buildings and terrain as both renderers draw them (NumPy, made once per renderer).

The geometry is the simulation's (geometry/surfaces.py and solids.py): the Simulation's `solids`
where it has one, else the scene's meshes placed and its heightmap read here (no voxelizing: the
renderers need the surfaces, not the distance grid). A scene with neither has no Shapes (`of`
gives None) and both renderers draw exactly what they drew before meshes existed.

- the terrain: `surfaces.height_grid_mesh`'s triangles over the footprint (the same vertices in
  both renderers: GGUI with smooth vertex normals, the canvas interpolates the same normals), with a
  skirt down to y = 0 along the footprint's edges where the terrain stands above the plane beyond;
- the mesh buildings: their placed triangles, flat (per face normals), so roof planes shade.
"""
from __future__ import annotations

import numpy as np

from ..geometry import surfaces
from ..geometry import terrain as terrains

TERRAIN, SKIRT, MESH = range(3)          # what a triangle of `triangles()` is


class Shapes:
    def __init__(self, scene, solids=None):
        self.size = np.asarray(scene.domain.size, float)
        meshes = [b.mesh is not None for b in scene.buildings]
        self.meshes = [(i, m) for i, (_, m) in enumerate(surfaces.buildings(scene, solids)) if meshes[i]] \
            if any(meshes) else []
        self.heights = None
        if scene.terrain is not None:
            from ..geometry.solids import terrain_heights
            h = solids.heights if solids is not None and solids.heights is not None else terrain_heights(scene)
            self.heights = np.asarray(h, float)
        self.boxes = [(np.asarray(lo, float), np.asarray(hi, float)) for lo, hi in scene.boxes()]

    @classmethod
    def of(cls, sim):
        """The Shapes of a Simulation's scene, or None where it has no mesh building and no terrain."""
        scene = sim.scene
        if scene.terrain is None and not any(b.mesh is not None for b in scene.buildings):
            return None
        return cls(scene, getattr(sim, "solids", None))

    @property
    def has_terrain(self) -> bool:
        return self.heights is not None

    @property
    def has_meshes(self) -> bool:
        return bool(self.meshes)

    # ------------------------------------------------------------------ heights
    def ground(self, x, z):
        """The terrain's height at points (x, z) (bilinear, as the simulation's), 0 without terrain."""
        if self.heights is None:
            return np.zeros(np.broadcast(np.asarray(x), np.asarray(z)).shape)
        return terrains.height_at(self.heights, self.size, x, z)

    def drawn_ground(self, x, z):
        """The terrain's height at points (x, z) as its triangles (terrain_mesh) draw it: piecewise
        linear, a few millimetres off the bilinear `ground` inside a cell, where GGUI's cover and grid
        lines must stand above it. 0 without terrain."""
        if self.heights is None:
            return np.zeros(np.broadcast(np.asarray(x), np.asarray(z)).shape)
        v, _ = surfaces.height_grid_mesh(self.heights, self.size)
        nx, nz = self.heights.shape
        grid = v.reshape(nx + 2, nz + 2, 3)
        xs, zs, hp = grid[:, 0, 0], grid[0, :, 2], grid[:, :, 1]
        x, z = np.broadcast_arrays(np.asarray(x, float), np.asarray(z, float))
        i = np.clip(np.searchsorted(xs, x, side="right") - 1, 0, nx)
        k = np.clip(np.searchsorted(zs, z, side="right") - 1, 0, nz)
        tx = np.clip((x - xs[i]) / (xs[i + 1] - xs[i]), 0.0, 1.0)
        tz = np.clip((z - zs[k]) / (zs[k + 1] - zs[k]), 0.0, 1.0)
        ha, hb, hc, hd = hp[i, k], hp[i + 1, k], hp[i + 1, k + 1], hp[i, k + 1]
        lower = tx + tz <= 1.0               # the triangle (a, d, b) of the cell, else (b, d, c)
        return np.where(lower, ha + tx * (hb - ha) + tz * (hd - ha),
                        hc + (1.0 - tx) * (hd - hc) + (1.0 - tz) * (hb - hc))

    def floor(self, x, z):
        """The highest solid surface over points (x, z) as drawn: the terrain (drawn_ground), a box's
        top or a mesh's top (rays cast down on the placed meshes), whichever is highest."""
        x, z = np.broadcast_arrays(np.asarray(x, float), np.asarray(z, float))
        out = self.drawn_ground(x, z).astype(float)
        for lo, hi in self.boxes:
            on = (x >= lo[0]) & (x <= hi[0]) & (z >= lo[2]) & (z <= hi[2])
            out = np.where(on, np.maximum(out, hi[1]), out)
        return np.maximum(out, self.mesh_top(x, z))

    def mesh_top(self, x, z):
        """The highest mesh building's top over points (x, z) (rays cast down), -inf where none."""
        x, z = np.broadcast_arrays(np.asarray(x, float), np.asarray(z, float))
        flat = np.stack([x.ravel(), z.ravel()], 1)
        top = np.full(len(flat), -np.inf)
        for _, m in self.meshes:
            lo, hi = m.bounds
            sel = np.flatnonzero((flat[:, 0] >= lo[0]) & (flat[:, 0] <= hi[0])
                                 & (flat[:, 1] >= lo[2]) & (flat[:, 1] <= hi[2]))
            if len(sel) == 0:
                continue
            o = np.stack([flat[sel, 0], np.full(len(sel), hi[1] + 1.0), flat[sel, 1]], 1)
            d = np.tile([0.0, -1.0, 0.0], (len(sel), 1))
            locs, rays, _ = m.ray.intersects_location(o, d, multiple_hits=False)
            np.maximum.at(top, sel[rays], locs[:, 1])
        return top.reshape(x.shape)

    def roofs(self, max_edge, up):
        """The mesh buildings' upward faces (normal's y above `up`), cut into triangles no longer
        than max_edge along any side, one mesh: (vertices (n, 3), vertex normals (n, 3), faces)."""
        import trimesh
        vs, ns, fs, base = [], [], [], 0
        for _, m in self.meshes:
            keep = np.flatnonzero(m.face_normals[:, 1] > up)
            if len(keep) == 0:
                continue
            v, f = trimesh.remesh.subdivide_to_size(m.vertices, m.faces[keep], max_edge)
            part = trimesh.Trimesh(v, f, process=True)
            vs.append(np.asarray(part.vertices, float))
            ns.append(np.asarray(part.vertex_normals, float))
            fs.append(np.asarray(part.faces) + base)
            base += len(part.vertices)
        if not vs:
            return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3), int)
        return np.concatenate(vs), np.concatenate(ns), np.concatenate(fs)

    # ------------------------------------------------------------------ meshes
    def terrain_mesh(self):
        """(vertices (n, 3), smooth vertex normals (n, 3), faces (m, 3)) of the terrain."""
        v, f = surfaces.height_grid_mesh(self.heights, self.size)
        return v, vertex_normals(v, f), f

    def skirt(self):
        """Triangles (k, 3, 3) and their outward normals (k, 3) of the terrain's walls from its edge
        down to y = 0 (none where the edge stands on the plane)."""
        v, _ = surfaces.height_grid_mesh(self.heights, self.size)
        nx, nz = self.heights.shape
        grid = v.reshape(nx + 2, nz + 2, 3)
        tris, normals = [], []
        for edge, n in ((grid[0, :], (-1, 0, 0)), (grid[-1, ::-1], (1, 0, 0)),
                        (grid[::-1, 0], (0, 0, -1)), (grid[:, -1], (0, 0, 1))):
            for a, b in zip(edge[:-1], edge[1:]):
                if max(a[1], b[1]) <= 1e-9:
                    continue
                a0, b0 = a * [1, 0, 1], b * [1, 0, 1]
                tris += [[a0, a, b], [a0, b, b0]]
                normals += [n, n]
        return np.array(tris, float).reshape(-1, 3, 3), np.array(normals, float).reshape(-1, 3)

    def building_soup(self):
        """The mesh buildings as flat-shaded triangles for GGUI: vertices (3F, 3) and normals (3F, 3)
        float32 (every face its own three vertices) and indices (3F,) int32."""
        if not self.meshes:
            return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32), np.zeros(0, np.int32)
        v = np.concatenate([m.triangles.reshape(-1, 3) for _, m in self.meshes])
        n = np.concatenate([np.repeat(m.face_normals, 3, axis=0) for _, m in self.meshes])
        return v.astype(np.float32), n.astype(np.float32), np.arange(len(v), dtype=np.int32)

    def triangles(self, first_id=0):
        """Everything the canvas intersects: triangles (F, 3, 3), vertex normals (F, 3, 3), kind (F,)
        (TERRAIN, SKIRT, MESH) and a surface id (F,) that coplanar faces of one building share (so
        the canvas's edge test sees the roof's ridge, not the diagonal of a wall), from first_id."""
        tris, vn, kind, ident = [], [], [], []
        if self.heights is not None:
            v, n, f = self.terrain_mesh()
            tris.append(v[f])
            vn.append(n[f])
            kind.append(np.full(len(f), TERRAIN))
            ident.append(np.full(len(f), first_id))
            st, sn = self.skirt()
            tris.append(st)
            vn.append(np.repeat(sn[:, None, :], 3, axis=1))
            kind.append(np.full(len(st), SKIRT))
            ident.append(np.full(len(st), first_id + 1))
        nid = first_id + 2
        for _, m in self.meshes:
            tris.append(np.asarray(m.triangles, float))
            fn = np.asarray(m.face_normals, float)
            vn.append(np.repeat(fn[:, None, :], 3, axis=1))
            kind.append(np.full(len(fn), MESH))
            plane = np.concatenate([np.round(fn, 3), np.round(np.einsum("ij,ij->i", fn, m.triangles[:, 0]), 2)[:, None]], 1)
            _, group = np.unique(plane, axis=0, return_inverse=True)
            ident.append(nid + group.ravel())
            nid += int(group.max()) + 1
        if not tris:
            return np.zeros((0, 3, 3)), np.zeros((0, 3, 3)), np.zeros(0, int), np.zeros(0, int)
        return np.concatenate(tris), np.concatenate(vn), np.concatenate(kind), np.concatenate(ident)


def vertex_normals(v, f):
    """Area-weighted vertex normals of a triangle mesh (unit; up where a vertex has no area)."""
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n = np.zeros_like(v, dtype=float)
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.where(length > 1e-12, n / np.maximum(length, 1e-12), [0.0, 1.0, 0.0])
