"""Particle frames for other tools: PLY (Blender, Houdini) or NPZ, with kind and velocity."""
import os

import numpy as np
import taichi as ti


def write_frame(snap, directory, frame, fmt):
    """Write one frame: snow_NNNNN.ply and air_NNNNN.ply (or frame_NNNNN.npz). Returns the paths."""
    os.makedirs(directory, exist_ok=True)
    if fmt == "npz":
        path = os.path.join(directory, f"frame_{frame:05d}.npz")
        np.savez_compressed(path, **snap)
        return [path]
    if fmt != "ply":
        raise ValueError(f"unknown export format {fmt!r}; choose ply or npz")
    paths = []
    for name, pos, vel, kind in (("snow", snap["snow_pos"], snap["snow_vel"], np.full(len(snap["snow_pos"]), -1)),
                                 ("air", snap["air_pos"], snap["air_vel"], snap["air_kind"])):
        if len(pos) == 0:
            continue
        w = ti.tools.PLYWriter(num_vertices=len(pos))
        w.add_vertex_pos(pos[:, 0].astype(np.float32), pos[:, 1].astype(np.float32), pos[:, 2].astype(np.float32))
        for k, axis in enumerate("xyz"):
            w.add_vertex_channel(f"v{axis}", "float", vel[:, k].astype(np.float32))
        w.add_vertex_channel("kind", "int", kind.astype(np.int32))
        base = os.path.join(directory, name)
        w.export_frame(frame, base)          # writes base_NNNNNN.ply (binary)
        paths.append(f"{base}_{frame:06d}.ply")
    return paths
