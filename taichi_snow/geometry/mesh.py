"""A building's mesh: loaded with trimesh (OBJ, STL, PLY, glTF/GLB, OFF...), checked, placed and
voxelized. Every check returns a reason (a string) for the validator to report, or None.

Placement: the file's coordinates are metres with y up; the mesh is scaled by `scale`, turned by
`rotate` degrees about the vertical (y) axis through the file's origin, then moved by `position`.

A mesh that is not watertight is repaired where trimesh can (holes filled, normals made
consistent) with a warning; one that stays open is an error, because "inside" has no meaning for
it (the snow's collision and the air's solid cells both need an inside).
"""
from __future__ import annotations

import functools
import os
import warnings
from pathlib import Path

import numpy as np

MAX_FACES = 2_000_000         # triangles in one building mesh
MAX_VOXELS = 64_000_000       # voxels of the solid grids together (a float32 distance each: 256 MB)


class MeshRepaired(UserWarning):
    """A mesh that was not watertight was repaired on loading."""


def resolve(path, scene_path) -> Path:
    """A mesh or image path as written in a scene: relative to the scene file's folder."""
    p = Path(os.path.expanduser(str(path)))
    if not p.is_absolute() and scene_path and not str(scene_path).startswith("<"):
        p = Path(scene_path).resolve().parent / p
    return p.resolve()


def _stamp(path: Path):
    st = path.stat()
    return (str(path), st.st_mtime_ns, st.st_size)


def load(path, watertight=True):
    """(trimesh.Trimesh, None) for a readable, non-empty mesh file, or (None, reason). With
    `watertight`, an open mesh is repaired (a MeshRepaired warning) or refused."""
    path = Path(path)
    if not path.is_file():
        return None, f"no such file: {path}"
    mesh, reason, repaired = _load(_stamp(path), watertight)
    if repaired:
        warnings.warn(f"{path}: the mesh was not watertight; trimesh filled its holes", MeshRepaired, stacklevel=2)
    return (None if mesh is None else mesh.copy()), reason


@functools.lru_cache(maxsize=32)
def _load(stamp, watertight):
    import trimesh
    path = stamp[0]
    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as e:   # trimesh raises many kinds for a bad file
        return None, f"cannot read {path} as a mesh ({type(e).__name__}: {' '.join(str(e).split())[:120]})", False
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        return None, f"{path} holds no triangles", False
    if len(mesh.faces) > MAX_FACES:
        return None, f"{path} has {len(mesh.faces)} triangles, more than {MAX_FACES}: simplify it", False
    if not np.all(np.isfinite(mesh.vertices)):
        return None, f"{path} has vertices that are not finite numbers", False
    repaired = False
    if watertight and not mesh.is_watertight:
        trimesh.repair.fill_holes(mesh)
        trimesh.repair.fix_normals(mesh)
        if not mesh.is_watertight:
            open_edges = len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))
            return None, (f"{path} is not watertight ({open_edges} open edges that trimesh could not close): "
                          "a building needs a closed surface, so that it has an inside"), False
        repaired = True
    if watertight and mesh.volume < 0:
        mesh.invert()
    return mesh, None, repaired


def place(mesh, position, scale=1.0, rotate=0.0):
    """A copy of `mesh` scaled, turned `rotate` degrees about y (counter-clockwise seen from
    above, +x toward -z), then moved to `position`."""
    a = np.radians(float(rotate))
    c, s = np.cos(a), np.sin(a)
    m = np.eye(4)
    m[:3, :3] = float(scale) * np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    m[:3, 3] = np.asarray(position, np.float64)
    out = mesh.copy()
    out.apply_transform(m)
    return out


def outside(bounds, size, tol=1e-6):
    """A reason if the box `bounds` (2, 3) is not inside the domain [0, size], else None. Below
    y = 0 is allowed: a building may be sunk into the ground (or a hill) it stands on."""
    for a, axis in enumerate("xyz"):
        lo, hi = float(bounds[0][a]), float(bounds[1][a])
        if (lo < -tol and a != 1) or hi > float(size[a]) + tol or hi <= 0.0:
            return (f"the placed mesh spans {axis} from {lo:.4g} to {hi:.4g}, outside the domain "
                    f"[0, {float(size[a]):g}]")
    return None


def voxel_count(bounds, pitch, pad=2) -> int:
    """Voxels of the solid grid over `bounds` at `pitch`, `pad` voxels added on each side."""
    ext = np.asarray(bounds[1], float) - np.asarray(bounds[0], float)
    return int(np.prod(np.ceil(ext / pitch) + 1 + 2 * pad))


def subdivisions(mesh, pitch) -> float:
    """About how many triangles trimesh's voxelizer makes of this mesh at `pitch` (each edge cut
    until it is shorter than the pitch): the memory that voxelizing it takes."""
    return float(len(mesh.faces) + 2.0 * mesh.area / (pitch * pitch))


def voxelize(mesh, pitch):
    """(occupancy bool (nx, ny, nz), origin (3,)): the solid's voxels at `pitch`, voxel (i, j, k)
    centred at origin + (i, j, k) * pitch; a voxel is solid where the surface passes through it or
    it lies inside (trimesh: surface voxels, then the enclosed ones filled)."""
    v = mesh.voxelized(pitch).fill()
    occ = np.asarray(v.matrix, bool)
    origin = np.asarray(v.transform, float)[:3, 3]
    return occ, origin
