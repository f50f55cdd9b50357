"""A plain float64 NumPy + SciPy (cKDTree) implementation of one `paper` step (docs/model.md 2.6-2.13).

It is the test oracle for the Taichi kernels and the peer a Python user would write instead.
Flakes that respawn in the step are flagged, not placed (their new place comes from the
kernels' counter-based random numbers).
"""
import numpy as np
from scipy.spatial import cKDTree

from .domain import min_image, periodic_axes
from .layout import BUILDING, FREE, MOVER, WALL, path_point
from .physics import GRAVITY, log_law, scene_drag
from .snowfall import alpha_b as snowfall_alpha_b


def _tree(points, size, periodic, reach):
    # cKDTree wraps every axis of `boxsize`; pad the closed axis so that it never wraps.
    box = np.array([size[a] if periodic[a] else size[a] + 4 * reach + 1.0 for a in range(3)])
    return cKDTree(np.mod(points, box), boxsize=box)


def _confine(p, u, size, periodic):
    for a in range(3):
        if periodic[a]:
            p[:, a] -= size[a] * np.floor(p[:, a] / size[a])
        else:
            out = (p[:, a] < 0) | (p[:, a] > size[a])
            p[out, a] = np.clip(p[out, a], 0, size[a])
            u[out, a] = 0.0


def wind_accel(scene, mask, p, u, t):
    f = np.zeros_like(p)
    for w, s in enumerate(scene.wind):
        if s.type != "local":
            on = (mask >> np.uint32(w)) & np.uint32(1) != 0
        elif hasattr(s.region, "max"):
            on = np.all((p >= s.region.min) & (p <= s.region.max), axis=1)
        else:
            on = ((p - s.region.center) ** 2).sum(1) <= s.region.radius ** 2
        g = s.vector()
        if s.type == "boundary_layer":    # the log law's target at each particle's height
            g = g * log_law(p[:, 1:2], s.height, s.roughness)
        if s.gust is not None:
            g = g * (1.0 + s.gust.amplitude * np.sin(2 * np.pi * t / s.gust.period))
        g = np.broadcast_to(g, p.shape)
        if s.velocity is not None or s.type == "boundary_layer":
            g = (g - u) / s.relax
        f[on] += g[on]
    return f


def paper_step(scene, layout, state, t):
    """One step of dt from `state` (dict of float64 arrays: air_pos, air_vel, air_force, snow_pos,
    snow_vel) at time t. Returns the new state and a boolean mask of flakes that respawned."""
    size = np.asarray(scene.domain.size, float)
    per = periodic_axes(scene)
    dt = float(scene.time.dt)
    s = float(scene.domain.spacing)
    re_a, re_s = scene.air.reach * s, scene.snow.reach * s
    cd = float(scene.snow.collision_distance)
    alpha, nu, b, ab = scene.air.repulsion, scene.air.viscosity, scene_drag(scene), snowfall_alpha_b(scene)
    kind = layout.air_kind
    free = kind == FREE
    p, u = state["air_pos"].copy(), state["air_vel"].copy()
    f = state["air_force"].copy()
    sp, su = state["snow_pos"].copy(), state["snow_vel"].copy()

    # 1. forcing (2.6), (2.7) on the free air; movers placed on their paths
    f[free] += wind_accel(scene, layout.wind_mask[free], p[free], u[free], t)
    u[free] += f[free] * dt
    p[free] += u[free] * dt
    pf, uf = p[free], u[free]
    _confine(pf, uf, size, per)
    p[free], u[free] = pf, uf
    for q in np.flatnonzero(kind == MOVER):
        m = scene.movers[layout.mover_id[q]]
        pt, v = path_point(np.asarray(m.path, float), m.speed, m.loop, t + dt)
        p[q], u[q] = pt + layout.mover_offset[q], v
    for a in range(3):
        if per[a]:
            p[kind == MOVER, a] %= size[a]

    # 2. repulsion (2.8)-(2.10), over all pairs within re_a
    pairs = _tree(p, size, per, re_a).query_pairs(re_a, output_type="ndarray")
    du = np.zeros_like(p)
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        d = min_image(p[j] - p[i], size, per)
        r = np.linalg.norm(d, axis=1)
        fij = -alpha * d * (re_a / r - 1.0)[:, None]        # on i from j
        if nu > 0:
            sigma = np.pi * re_a ** 3 / (3 * s ** 3)
            fij = fij + (nu / sigma) * (u[j] - u[i]) * ((re_a - r) / re_a)[:, None]
        np.add.at(du, i, fij)
        np.add.at(du, j, -fij)
    du *= dt
    du[~free] = 0.0
    u[free] += du[free]
    p[free] += du[free] * dt
    pf, uf = p[free], u[free]
    _confine(pf, uf, size, per)
    p[free], u[free] = pf, uf

    # 3. the pairs snow i (at n) - air j (at n+1), shared by the reaction and the drag
    query = max(re_s, cd)
    new_f = np.zeros_like(p)
    g = np.array([0.0, -GRAVITY, 0.0])
    if len(sp):
        m = _tree(sp, size, per, query).sparse_distance_matrix(_tree(p, size, per, query), query,
                                                               output_type="ndarray")
        si, aj = m["i"], m["j"]
        d = min_image(p[aj] - sp[si], size, per)
        r = np.linalg.norm(d, axis=1)
        w = np.where(r <= re_s, (re_s - r) / re_s, 0.0)
        # 4. reaction (2.13), for the next step, on the free air
        if ab > 0:
            np.add.at(new_f, aj, (-ab * b * (u[aj] - su[si]) * w[:, None]))
            new_f[~free] = 0.0
        # snow (2.11), (2.12)
        sw = np.bincount(si, w, minlength=len(sp))
        swu = np.stack([np.bincount(si, w * u[aj, k], minlength=len(sp)) for k in range(3)], axis=1)
        hit = np.zeros(len(sp), bool)
        solid = np.isin(kind[aj], (BUILDING, MOVER, WALL)) & (r < cd)
        hit[si[solid]] = True
        su = su + dt * (-b * (su * sw[:, None] - swu) + g)
        sp = sp + su * dt
        for lo, hi in scene.boxes():
            hit |= np.all((sp >= lo) & (sp <= hi), axis=1)
        for a in range(3):
            if per[a]:
                sp[:, a] -= size[a] * np.floor(sp[:, a] / size[a])
            elif a != 1:
                out = (sp[:, a] < 0) | (sp[:, a] > size[a])
                sp[out, a] = np.clip(sp[out, a], 0, size[a])
                su[out, a] = 0.0
        top = sp[:, 1] > size[1]
        sp[top, 1] = size[1]
        su[top, 1] = np.minimum(su[top, 1], 0.0)
        respawned = hit | (sp[:, 1] < 0)
    else:
        respawned = np.zeros(0, bool)
    return {"air_pos": p, "air_vel": u, "air_force": new_f, "snow_pos": sp, "snow_vel": su}, respawned
