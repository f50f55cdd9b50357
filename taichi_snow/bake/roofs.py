"""Which building's roof each cover column's top is, and the snow load on each roof (Taichi-free).

A column is on a roof where the cover says nothing built stands over it is false (its `open` mask);
its owner is the building whose top over the column's centre is highest: a box's top inside its
footprint, a mesh's first surface met by a ray cast down (trimesh). Loads are the depth times the
settled snow's density, kg/m^2.
"""
import numpy as np

NONE = -1


def _centres(shape, cell):
    x = (np.arange(shape[0]) + 0.5) * cell[0]
    z = (np.arange(shape[1]) + 0.5) * cell[1]
    return np.meshgrid(x, z, indexing="ij")


def owners(scene, open_columns):
    """(m_x, m_z) int: the index in scene.buildings of the roof each column's top is, NONE on open ground."""
    from ..cover.budget import columns
    from ..geometry.surfaces import buildings
    shape, cell = columns(scene.domain.size, scene.cover.cell)
    if not scene.buildings:
        return np.full(tuple(shape), NONE)
    X, Z = _centres(shape, cell)
    top = np.full((len(scene.buildings),) + tuple(shape), -np.inf)
    for i, (b, (_, mesh)) in enumerate(zip(scene.buildings, buildings(scene))):
        if b.box is not None:
            lo, hi = b.box.min, b.box.max
            inside = (X >= lo[0]) & (X <= hi[0]) & (Z >= lo[2]) & (Z <= hi[2])
            top[i][inside] = hi[1]
            continue
        from trimesh.ray.ray_triangle import RayMeshIntersector
        (x0, _, z0), (x1, y1, z1) = mesh.bounds
        sel = (X >= x0) & (X <= x1) & (Z >= z0) & (Z <= z1)
        o = np.stack([X[sel], np.full(sel.sum(), y1 + 1.0), Z[sel]], axis=1)
        d = np.tile([0.0, -1.0, 0.0], (len(o), 1))
        hits, ray, _ = RayMeshIntersector(mesh).intersects_location(o, d, multiple_hits=False)
        h = np.full(len(o), -np.inf)
        np.maximum.at(h, ray, hits[:, 1])
        top[i][sel] = h
    out = np.where(np.isfinite(top.max(axis=0)), top.argmax(axis=0), NONE)
    out[np.asarray(open_columns, bool)] = NONE
    return out


def loads(depth, owner, density):
    """[(building index, columns, mean kg/m^2, max kg/m^2)] for every building with a roof column."""
    kg = np.asarray(depth, np.float64) * float(density)
    out = []
    for i in np.unique(owner[owner != NONE]):
        m = owner == i
        out.append((int(i), int(m.sum()), float(kg[m].mean()), float(kg[m].max())))
    return out
