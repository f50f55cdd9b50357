"""Validation of a scene's mesh buildings and terrain (geometry/): every file is read, checked and
placed here, so that a bad one is a SceneError naming the scene file, the line and the key, and
nothing reaches Taichi with bad geometry. Paths are made absolute (relative to the scene file).

Two results ride along in the validated mapping for the checks after this one: `_terrain_heights`
(the cover's budget needs the ground's mean height) and `_mesh_particles` (the memory estimate).
"""
from __future__ import annotations

import numpy as np

from ..geometry import mesh as meshes
from ..geometry import solids
from ..geometry import terrain as terrains


def check(s, ctx, size, spawn):
    spacing = float(s["domain"]["spacing"])
    cd = s["snow"]["collision_distance"]
    pitch = solids.pitch_for(spacing, cd)
    sky = float(spawn["min"][1])
    bounds, count, last = [], 0, None
    for i, b in enumerate(s["buildings"]):
        if b["mesh"] is None:
            continue
        key = f"buildings[{i}]"
        path = meshes.resolve(b["mesh"], ctx.path)
        b["mesh"] = str(path)
        m, reason = meshes.load(path)
        if m is None:
            ctx.fail(f"{key}.mesh", reason)
        placed = meshes.place(m, b["position"], b["scale"], b["rotate"])
        reason = meshes.outside(placed.bounds, size)
        if reason:
            ctx.fail(f"{key}.position", reason)
        top = float(placed.bounds[1][1])
        if top >= sky:
            ctx.fail(f"{key}.position", f"the placed mesh reaches y = {top:.4g}, into the snow's spawn box (from "
                     f"y = {sky:g}): flakes would appear inside it")
        work = meshes.subdivisions(placed, pitch)
        if work > meshes.MAX_VOXELS:
            ctx.fail(f"{key}.mesh", f"voxelizing it at the collision resolution ({pitch:g} m) would cut it into "
                     f"about {work:.3g} triangles, more than {meshes.MAX_VOXELS:.3g}: the mesh is too fine or too "
                     "large for this domain (scale it down, or coarsen domain.spacing)")
        bounds.append(placed.bounds)
        count += meshes.voxel_count(placed.bounds, spacing, pad=0)
        last = key
    if bounds:
        union = (np.min([b[0] for b in bounds], axis=0), np.max([b[1] for b in bounds], axis=0))
        n = meshes.voxel_count(union, pitch, pad=solids.PAD)
        if n > meshes.MAX_VOXELS:
            ctx.fail(f"{last}.mesh", f"the mesh buildings' solid grid at the collision resolution ({pitch:g} m) "
                     f"would need {n:.3g} voxels, more than {meshes.MAX_VOXELS:.3g} (memory): the meshes span too "
                     "much of the domain at this resolution (coarsen domain.spacing, or split the scene)")
    s["_mesh_particles"] = count
    t = s["terrain"]
    if t is not None:
        if t["heightmap"] is not None:
            key = "terrain.heightmap"
            t["heightmap"] = str(meshes.resolve(t["heightmap"], ctx.path))
            h, reason = terrains.read_heightmap(t["heightmap"], t["height"])   # any aspect: stretched
        else:
            key = "terrain.mesh"
            t["mesh"] = str(meshes.resolve(t["mesh"], ctx.path))
            m, reason = meshes.load(t["mesh"], watertight=False)
            h = None if m is None else terrains.sample_mesh(m, size, pitch)
        if reason:
            ctx.fail(key, reason)
        top = float(h.max())
        if top >= sky:
            ctx.fail("terrain.height" if t["heightmap"] is not None else key,
                     f"the terrain reaches y = {top:.4g}, into the snow's spawn box (from y = {sky:g}): lower it, "
                     "or raise the domain")
        s["_terrain_heights"] = h
