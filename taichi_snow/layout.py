"""The initial layout of every particle, built with NumPy from a Scene (no Taichi needed): the air
lattice, for an air model that uses one (the particle air's package says LATTICE = True), and the flakes.

Air particles sit on the seed's lattice at (i + 1/2) * spacing, so a periodic axis holds
`cells` evenly spaced particles. They are ordered by kind: free air first, then the fixed
layers and walls, then buildings, then movers, so that kernels can loop over a prefix.
"""
from dataclasses import dataclass

import numpy as np

from .domain import periodic_axes, wrap

FREE, LAYER, BUILDING, MOVER, WALL, SOLID = 0, 1, 2, 3, 4, 5   # SOLID: a mesh building's (geometry/)
CLEARANCE = 0.25   # spacings: lattice air this close to a building or a mover particle is dropped
RESAMPLES = 20     # tries to move a flake that would start inside a building out of it
PUBLIC_KIND = np.array([0, 1, 2, 3, 1, 2], dtype=np.int32)  # walls are reported as fixed (1), meshes as buildings
SORT_KIND = np.array([0, 1, 2, 3, 1, 2])   # the order of the kinds in memory: walls with the layers, meshes with the boxes


@dataclass
class Layout:
    air_pos: np.ndarray      # (N, 3) float64
    air_kind: np.ndarray     # (N,) int32, internal kinds above
    mover_id: np.ndarray     # (N,) int32, -1 except for mover particles
    mover_offset: np.ndarray  # (N, 3) offset of a mover particle from its path point
    wind_mask: np.ndarray    # (N,) uint32, bit w set if global wind source w drives particle
    snow_pos: np.ndarray     # (M, 3)

    @property
    def n_free(self) -> int:
        return int(np.count_nonzero(self.air_kind == FREE))

    def counts(self) -> dict:
        k = PUBLIC_KIND[self.air_kind] if len(self.air_kind) else self.air_kind
        return {"free": int(np.sum(k == 0)), "fixed": int(np.sum(k == 1)),
                "building": int(np.sum(k == 2)), "mover": int(np.sum(k == 3))}


def counts_line(counts) -> str:
    """A Layout.counts() as `taichi-snow check` prints it."""
    return (f"air particles: {sum(counts.values())} (free {counts['free']}, fixed {counts['fixed']}, "
            f"building {counts['building']}, mover {counts['mover']})")


def _inside(points, lo, hi, pad=0.0):
    return np.all((points >= lo - pad) & (points <= hi + pad), axis=1)


def box_particles(lo, hi, spacing):
    """Fill a box with particles at (about) the lattice spacing, centred in each slab."""
    axes = []
    for a in range(3):
        ext = hi[a] - lo[a]
        n = max(1, int(round(ext / spacing)))
        axes.append(lo[a] + (np.arange(n) + 0.5) * ext / n)
    g = np.meshgrid(*axes, indexing="ij")
    return np.stack([x.ravel() for x in g], axis=1)


def sphere_offsets(radius, spacing):
    """Lattice offsets (spacing apart) within `radius` of the centre; the centre always."""
    n = int(np.floor(radius / spacing + 1e-9))
    r = np.arange(-n, n + 1) * spacing
    g = np.stack([x.ravel() for x in np.meshgrid(r, r, r, indexing="ij")], axis=1)
    return g[np.einsum("ij,ij->i", g, g) <= radius * radius + 1e-9]











def path_point(points, speed, loop, t):
    """Position and velocity along a polyline at time t (NumPy twin of the movers kernel)."""
    seg = np.diff(points, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    total = seg_len.sum()
    s = speed * t
    moving = True
    if loop:
        s = s % total if total > 0 else 0.0
    elif s >= total:
        s, moving = total, False
    acc = 0.0
    for k in range(len(seg)):
        if s <= acc + seg_len[k] or k == len(seg) - 1:
            u = 0.0 if seg_len[k] == 0 else min(max((s - acc) / seg_len[k], 0.0), 1.0)
            vel = seg[k] / seg_len[k] * speed if (moving and seg_len[k] > 0) else np.zeros(3)
            return points[k] + u * seg[k], vel
        acc += seg_len[k]
    return points[-1].copy(), np.zeros(3)

def build(scene, solids=None) -> Layout:
    """The particles of a scene; `solids` (geometry/solids.py) for its mesh buildings and terrain."""
    from . import air as air_models
    lattice = air_models.spec(scene.air.model).LATTICE     # whether its air model lives on the lattice
    d = scene.domain
    size, s = d.size.astype(np.float64), float(d.spacing)
    per = periodic_axes(scene)
    rng = np.random.default_rng(scene.seed)

    pos = np.zeros((0, 3))
    kind = np.zeros(0, np.int32)
    if lattice:
        idx = np.stack(np.meshgrid(*[np.arange(c) for c in d.cells], indexing="ij"), -1).reshape(-1, 3)
        pos = (idx + 0.5) * s
        kind = np.full(len(pos), FREE, np.int32)
        if d.sides == "walls":
            side = (idx[:, 0] == 0) | (idx[:, 0] == d.cells[0] - 1) | (idx[:, 2] == 0) | (idx[:, 2] == d.cells[2] - 1)
            kind[side] = WALL
        if "bottom" in d.fixed_layers:
            kind[idx[:, 1] == 0] = LAYER
        if "top" in d.fixed_layers:
            kind[idx[:, 1] == d.cells[1] - 1] = LAYER
        # Buildings replace the lattice particles inside (and just around) their boxes.
        blocks = []
        for lo_b, hi_b in scene.boxes():
            keep = ~_inside(pos, lo_b, hi_b, pad=CLEARANCE * s)
            pos, kind = pos[keep], kind[keep]
            blocks.append(box_particles(lo_b, hi_b, s))
        if blocks:
            bp = np.unique(np.round(np.concatenate(blocks), 9), axis=0)
            pos = np.concatenate([pos, bp])
            kind = np.concatenate([kind, np.full(len(bp), BUILDING, np.int32)])
        if solids is not None:
            pos, kind = _solid_particles(pos, kind, solids)

    mover_id = np.full(len(pos), -1, np.int32)
    mover_off = np.zeros((len(pos), 3))
    if lattice and scene.movers:
        mp, mo, mi = [], [], []
        for m_index, m in enumerate(scene.movers):
            off = sphere_offsets(m.radius, s)
            p0, _ = path_point(np.asarray(m.path, float), m.speed, m.loop, 0.0)
            mp.append(p0 + off)
            mo.append(off)
            mi.append(np.full(len(off), m_index, np.int32))
        mp = wrap(np.concatenate(mp), size, per)
        # Free air exactly on top of a mover particle would make w1 singular: drop it.
        close = np.zeros(len(pos), bool)
        for q in mp:
            dd = pos - q
            for a in range(3):
                if per[a]:
                    dd[:, a] -= size[a] * np.round(dd[:, a] / size[a])
            close |= (np.einsum("ij,ij->i", dd, dd) < (CLEARANCE * s) ** 2) & (kind == FREE)
        pos, kind, mover_id, mover_off = pos[~close], kind[~close], mover_id[~close], mover_off[~close]
        pos = np.concatenate([pos, mp])
        kind = np.concatenate([kind, np.full(len(mp), MOVER, np.int32)])
        mover_id = np.concatenate([mover_id, np.concatenate(mi)])
        mover_off = np.concatenate([mover_off, np.concatenate(mo)])

    order = np.argsort(SORT_KIND[kind], kind="stable")
    pos, kind, mover_id, mover_off = pos[order], kind[order], mover_id[order], mover_off[order]

    mask = np.zeros(len(pos), np.uint32)
    free = np.flatnonzero(kind == FREE)
    for w_index, w in enumerate(scene.wind):
        if w.type != "local":          # global and boundary_layer: a seeded fraction of the free air
            chosen = rng.permutation(free)[: int(round(w.fraction * len(free)))]
            mask[chosen] |= np.uint32(1 << w_index)

    return Layout(pos, kind, mover_id, mover_off, mask, initial_snow(scene, rng, solids))


def _solid_particles(pos, kind, solids):
    """Lattice air inside a mesh building becomes that building's fixed particles (SOLID; a mesh
    holding no lattice point gets one at its centre of volume), and air under the terrain becomes
    part of the ground (LAYER)."""
    free = kind == FREE
    inside = free & solids.solid(pos) & (pos[:, 1] >= solids.ground(pos[:, 0], pos[:, 2]))
    kind = kind.copy()
    kind[inside] = SOLID
    extra = []
    for _, m in solids.placed:   # a mesh too small to hold a lattice point: one at its centre
        lo, hi = m.bounds
        if not np.any(inside & np.all((pos >= lo) & (pos <= hi), axis=1)):
            extra.append(np.asarray(m.center_mass, float))
    if extra:
        pos = np.concatenate([pos, np.asarray(extra)])
        kind = np.concatenate([kind, np.full(len(extra), SOLID, np.int32)])
    if solids.heights is not None:
        kind[(kind == FREE) & (pos[:, 1] < solids.ground(pos[:, 0], pos[:, 2]))] = LAYER
    return pos, kind


def initial_snow(scene, rng, solids=None) -> np.ndarray:
    sp = scene.snow.spawn
    lo, hi = sp.min.astype(float).copy(), sp.max.astype(float).copy()
    if scene.snow.initial == "column":
        lo[1] = 0.0
    n = scene.snow.count
    pts = lo + rng.random((n, 3)) * (hi - lo)
    for _ in range(RESAMPLES):  # resample flakes that would start inside a building
        bad = np.zeros(n, bool)
        for lo_b, hi_b in scene.boxes():
            bad |= _inside(pts, lo_b, hi_b)
        if solids is not None:
            bad |= solids.blocked(pts)
        if not bad.any():
            break
        pts[bad] = lo + rng.random((int(bad.sum()), 3)) * (hi - lo)
    return pts

