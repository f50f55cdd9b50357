"""The snow cover (Simulation.cover, scene section cover:) as both renderers draw it.

The cover is a height map over the x-z footprint: column (i, k) covers x in [i c_x, (i+1) c_x],
z in [k c_z, (k+1) c_z] and holds `depth` metres of snow on its topmost upward surface, whose height
is `base` (0: the ground, else a roof). Columns whose bases differ by no more than the cover's own
`same` are one surface; the renderers never join two surfaces (no snow ramps from the ground up a
building's face).

The canvas ray-marches the height field in kernels (canvas.py: the slabs of `slabs`, and the same
normalised bilinear blend of the nearest column centres on one surface as here); GGUI draws the
mesh `cover_mesh` builds (NumPy, every frame). Thin snow lets the surface under it show through:
the cover's opacity is 1 - (1 - depth / FULL_DEPTH)^2 (`opacity`), fully white from FULL_DEPTH.
"""
import numpy as np

from . import palette

FULL_DEPTH = 0.03            # m: the cover is opaque from this depth; thinner, the surface shows through
COVER_UP = 0.35              # scenes with meshes or terrain: snow is drawn on faces whose normal's y is above
                             # this (slopes under ~70 degrees), by both renderers
LIFT = 0.01                  # m: GGUI's cover stands at least this far above its surface (no z-fighting)
FLOOR_LIFT = 0.02            # ... on a terrain or a mesh roof (cover_mesh's floor), where the quads span
                             # the terrain's curvature between their corners


def cover_of(sim):
    """The Simulation's cover, or None (a scene without a cover: nothing here runs)."""
    return getattr(sim, "cover", None)


def render_base(cover, shapes=None):
    """Each column's surface height as the renderers draw the snow on it: the cover's `base`, but
    never under the terrain at the column's centre (shapes: render/shapes.Shapes, or None). A cover
    that knows the terrain has its bases on it already and this changes nothing; one that does not
    (bases at 0 under the hills) has its snow drawn on the hills instead of inside them."""
    base = cover.base.to_numpy().astype(np.float64)
    if shapes is None or not shapes.has_terrain:
        return base
    m, n = base.shape
    x = (np.arange(m) + 0.5) * float(cover.cell[0])
    z = (np.arange(n) + 0.5) * float(cover.cell[1])
    X, Z = np.meshgrid(x, z, indexing="ij")
    return np.maximum(base, shapes.ground(X, Z))


def depth_readout(cover):
    """(mean, max) depth in metres as Simulation.stats() gives them (cover_mean_depth_m over the open
    columns, cover_max_depth_m over the top and the ground), read from the cover's fields alone."""
    top, ground = cover.depths()
    mean = float(top[cover.open].mean()) if cover.open.any() else 0.0
    return mean, float(max(top.max(), ground.max()))


def opacity(depth):
    """The cover's opacity over its surface at `depth` metres: 1 - (1 - depth / FULL_DEPTH)^2, so a
    centimetre already hides most of the ground; 1 from FULL_DEPTH."""
    return 1.0 - (1.0 - np.clip(np.asarray(depth, float) / FULL_DEPTH, 0.0, 1.0)) ** 2


def surfaces(base, same):
    """The distinct surface heights of a cover's `base` (m_x, m_z), ascending: one per level, the
    levels closer than `same` merged."""
    levels = []
    for b in np.unique(np.asarray(base, float)):
        if not levels or b - levels[-1] > same:
            levels.append(float(b))
    return levels


def slabs(levels, base, depth, same):
    """Per surface level: the highest top of its snow (level + its deepest column), or the level
    itself where it holds none."""
    out = []
    for lv in levels:
        on = np.abs(base - lv) <= same
        out.append(lv + (float(depth[on].max()) if on.any() else 0.0))
    return np.array(out, float)


def _shared(a, di, dk, fill):
    """a shifted so that entry (i, k) holds a[i + di, k + dk] (fill beyond the edges)."""
    m, n = a.shape
    out = np.full((m, n), fill, dtype=a.dtype)
    i0, i1 = max(0, -di), min(m, m - di)
    k0, k1 = max(0, -dk), min(n, n - dk)
    out[i0:i1, k0:k1] = a[i0 + di:i1 + di, k0 + dk:k1 + dk]
    return out


CLEARANCE_SAMPLES = 5        # per column side: where the terrain is probed between the cover's corners


def corner_floor(shapes, shape, cell):
    """What cover_mesh's `floor` and `clearance` want, (m_x + 1, m_z + 1) each: the highest solid
    surface (shapes.floor: terrain, box and mesh tops) at the corners of the cover's columns, and
    how far a corner must rise for the quads round it to clear the terrain between the corners (a
    quad is flat between its corners, a hill's crest is not: the most the drawn terrain stands
    above a quad's two triangles over the columns sharing the corner)."""
    m, n = shape
    cx, cz = float(cell[0]), float(cell[1])
    x, z = np.arange(m + 1) * cx, np.arange(n + 1) * cz
    X, Z = np.meshgrid(x, z, indexing="ij")
    floor = shapes.floor(X, Z)
    clearance = np.zeros((m + 1, n + 1))
    if shapes.has_terrain:
        g = shapes.drawn_ground(X, Z)
        h00, h01, h11, h10 = g[:-1, :-1], g[:-1, 1:], g[1:, 1:], g[1:, :-1]
        excess = np.zeros((m, n))
        t = np.linspace(0.0, 1.0, CLEARANCE_SAMPLES)
        for u in t:                           # u along x, v along z; cover_mesh's triangles (0,0)-(0,1)-(1,1)
            for v in t:                       # and (0,0)-(1,1)-(1,0)
                quad = np.where(v >= u, h00 + v * (h01 - h00) + u * (h11 - h01),
                                h00 + u * (h10 - h00) + v * (h11 - h10))
                terrain = shapes.drawn_ground(X[:-1, :-1] + u * cx, Z[:-1, :-1] + v * cz)
                excess = np.maximum(excess, terrain - quad)
        for di in (0, 1):
            for dk in (0, 1):
                clearance[di:di + m, dk:dk + n] = np.maximum(clearance[di:di + m, dk:dk + n], excess)
    return floor, clearance


def decal_depth(points, base, depth, cell, same):
    """Metres of snow at points (n, 3) on the surface each stands on, as the canvas's _decal_depth
    reads it: the bilinear blend of the four nearest column centres over those whose base lies
    within `same` of the point's height (renormalised); -1 where none does or off the footprint."""
    p = np.atleast_2d(np.asarray(points, float))
    base, depth = np.asarray(base, float), np.asarray(depth, float)
    m, n = base.shape
    fx, fz = p[:, 0] / float(cell[0]) - 0.5, p[:, 2] / float(cell[1]) - 0.5
    i0, k0 = np.floor(fx).astype(int), np.floor(fz).astype(int)
    tx, tz = fx - i0, fz - k0
    acc, wsum = np.zeros(len(p)), np.zeros(len(p))
    for di, dk in ((0, 0), (1, 0), (0, 1), (1, 1)):
        i, k = np.clip(i0 + di, 0, m - 1), np.clip(k0 + dk, 0, n - 1)
        w = (tx if di else 1.0 - tx) * (tz if dk else 1.0 - tz)
        ok = np.abs(base[i, k] - p[:, 1]) <= same
        acc += np.where(ok, w * depth[i, k], 0.0)
        wsum += np.where(ok, w, 0.0)
    size_x, size_z = m * float(cell[0]), n * float(cell[1])
    inside = (p[:, 0] >= 0) & (p[:, 0] <= size_x) & (p[:, 2] >= 0) & (p[:, 2] <= size_z) & (wsum > 1e-6)
    return np.where(inside, acc / np.maximum(wsum, 1e-6), -1.0)


def on_meshes(shapes, base, cell, same):
    """Columns (m_x, m_z) whose surface is a mesh building's top (GGUI draws the snow there on the
    roof's own faces, roof_mesh, not on the column's quad)."""
    m, n = base.shape
    x = (np.arange(m) + 0.5) * float(cell[0])
    z = (np.arange(n) + 0.5) * float(cell[1])
    X, Z = np.meshgrid(x, z, indexing="ij")
    top = shapes.mesh_top(X, Z)
    return np.isfinite(top) & (np.abs(np.asarray(base, float) - top) <= same)


def roof_mesh(roof, base, depth, cell, same):
    """GGUI's snow on the mesh roofs: the roofs' faces (shapes.roofs: vertices, normals, faces)
    raised by the snow's depth at each vertex (decal_depth, at least FLOOR_LIFT), with per-vertex
    `opacity` (0 where no column's surface is that roof). Returns vertices, normals (float32) and
    alpha, for the faces' indices as they are."""
    v, nrm, _ = roof
    d = decal_depth(v, base, depth, cell, same)
    out = np.array(v, float)
    out[:, 1] += np.maximum(d, FLOOR_LIFT)
    return out.astype(np.float32), np.asarray(nrm, np.float32), opacity(np.maximum(d, 0.0))


def cover_mesh(base, depth, cell, same, floor=None, hide=None, clearance=None):
    """GGUI's mesh of the cover: one quad per column, its four corners at the mean height of the
    columns that share the corner and stand on the column's surface (so neighbouring quads on one
    surface meet, and quads of two surfaces never do), normals from those heights' gradient, and
    per-vertex `opacity`. Returns vertices (4 m_x m_z, 3) float32, normals (same),
    alpha (4 m_x m_z,) and indices (6 m_x m_z,) int32; column (i, k)'s corners are 4 (i m_z + k) + 0..3
    in the order (0, 0), (0, 1), (1, 1), (1, 0).

    `floor` (scenes with terrain or meshes: corner_floor): the solid surface's height at each column
    corner. A corner then stands at the mean depth over that floor where the floor lies within
    `same` of the column's base (the quads follow a hill or a pitched roof instead of stepping
    from one column's centre height to the next), else over the mean base of the columns sharing
    it (a roof's edge: not down the wall), and at least FLOOR_LIFT above either; a corner standing
    on the floor rises by `clearance` (corner_floor) more. Columns where `hide` (m_x, m_z) is true
    get an empty quad (all four corners at one point)."""
    base = np.asarray(base, float)
    depth = np.asarray(depth, float)
    m, n = base.shape
    cx, cz = (float(c) for c in cell)
    h = base + depth
    corners = ((0, 0), (0, 1), (1, 1), (1, 0))
    ch = np.zeros((4, m, n))          # each column's corner heights (top of the snow)
    cd = np.zeros((4, m, n))          # ... and depths
    cb = np.zeros((4, m, n))          # ... and bases
    for c, (ci, ck) in enumerate(corners):
        s_h = np.zeros((m, n))
        s_d = np.zeros((m, n))
        s_b = np.zeros((m, n))
        cnt = np.zeros((m, n))
        for ei in (ci - 1, ci):           # the columns sharing corner (i + ci, k + ck)
            for ek in (ck - 1, ck):
                b = _shared(base, ei, ek, np.nan)
                ok = np.abs(b - base) <= same             # NaN (off the edge): False
                s_h += np.where(ok, _shared(h, ei, ek, 0.0), 0.0)
                s_d += np.where(ok, _shared(depth, ei, ek, 0.0), 0.0)
                s_b += np.where(ok, b, 0.0)
                cnt += ok
        ch[c] = s_h / cnt                 # cnt >= 1: the column itself
        cd[c] = s_d / cnt
        cb[c] = s_b / cnt
        if floor is not None:
            f = np.asarray(floor, float)[ci:ci + m, ck:ck + n]
            on = np.abs(f - base) <= same
            under = np.where(on, f, cb[c])
            if clearance is not None:
                under = under + np.where(on, np.asarray(clearance, float)[ci:ci + m, ck:ck + n], 0.0)
            ch[c] = under + np.maximum(cd[c], FLOOR_LIFT)
    # the normal of each column's quad from its corners' heights (the mean slope along x and z),
    # averaged over the quads on one surface sharing a vertex would smooth it; per quad is enough
    gx = 0.5 * ((ch[3] + ch[2]) - (ch[0] + ch[1])) / cx
    gz = 0.5 * ((ch[1] + ch[2]) - (ch[0] + ch[3])) / cz
    nq = np.stack([-gx, np.ones_like(gx), -gz], axis=-1)
    nq /= np.linalg.norm(nq, axis=-1, keepdims=True)
    ii, kk = np.meshgrid(np.arange(m), np.arange(n), indexing="ij")
    verts = np.zeros((m, n, 4, 3))
    for c, (ci, ck) in enumerate(corners):
        verts[:, :, c, 0] = (ii + ci) * cx
        verts[:, :, c, 1] = np.maximum(ch[c], base + LIFT) if floor is None else ch[c]
        verts[:, :, c, 2] = (kk + ck) * cz
    if hide is not None:
        verts[hide] = verts[hide][:, :1]
    alpha = opacity(cd.transpose(1, 2, 0))
    normals = np.repeat(nq[:, :, None, :], 4, axis=2)
    q = 4 * np.arange(m * n, dtype=np.int32)[:, None]
    idx = (q + np.array([0, 1, 2, 0, 2, 3], np.int32)).ravel()
    return (verts.reshape(-1, 3).astype(np.float32), normals.reshape(-1, 3).astype(np.float32),
            alpha.reshape(-1), idx.astype(np.int32))


def cover_colours(verts, alpha, eye, size, sides=palette.FOG_SIDES):
    """RGBA per vertex of the cover's mesh: palette.COVER fogged by the distance from the eye as the
    canvas fogs it, opacity `alpha`."""
    rgb = palette.fogged(np.tile(palette.COVER, (len(verts), 1)), np.linalg.norm(verts - eye, axis=1), size, sides)
    return np.concatenate([rgb, np.asarray(alpha, float)[:, None]], axis=1).astype(np.float32)
