"""Make the village scene's geometry (scenes/village/): three house meshes with pitched
roofs (OBJ, closed convex solids built with trimesh) and a heightmap of gentle hills (16-bit PNG).

    python tools/make_village.py          # rewrites the committed files (deterministic)
"""
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import trimesh

OUT = Path(__file__).resolve().parents[1] / "scenes" / "village"
# name: (width along x, depth along z, wall height, roof pitch in degrees); the ridge runs along x
HOUSES = {"house_steep": (8.0, 6.0, 4.0, 50.0), "house_low": (10.0, 7.0, 3.5, 22.0), "barn": (12.0, 8.0, 5.0, 35.0)}
HEIGHTMAP = 64          # pixels along each side
HILL_HEIGHT = 3.0       # m: what the scene's terrain.height maps white to (the scene says so)


def house(width, depth, wall, pitch):
    """A closed house: a box of walls under a gable roof, ridge along x, floor at y = 0, centred on
    the origin in x and z."""
    rise = 0.5 * depth * np.tan(np.radians(pitch))
    x, z = 0.5 * width, 0.5 * depth
    pts = [(sx * x, 0.0, sz * z) for sx in (-1, 1) for sz in (-1, 1)]
    pts += [(sx * x, wall, sz * z) for sx in (-1, 1) for sz in (-1, 1)]
    pts += [(sx * x, wall + rise, 0.0) for sx in (-1, 1)]
    return trimesh.convex.convex_hull(np.array(pts))


def hills(n):
    """Gentle hills in [0, 1]: two bumps and a low ridge, smooth at the scale of the air's cells."""
    u = (np.arange(n) + 0.5) / n
    X, Z = np.meshgrid(u, u, indexing="xy")       # image columns along x, rows along z
    h = (0.9 * np.exp(-((X - 0.2) ** 2 + (Z - 0.75) ** 2) / 0.02)
         + 0.6 * np.exp(-((X - 0.8) ** 2 + (Z - 0.25) ** 2) / 0.03)
         + 0.35 * np.exp(-((X - 0.15) ** 2) / 0.01))
    return np.clip(h / h.max(), 0.0, 1.0)


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    for name, dims in HOUSES.items():
        m = house(*dims)
        assert m.is_watertight and m.volume > 0
        m.export(OUT / f"{name}.obj")
    img = np.rint(hills(HEIGHTMAP) * 65535).astype(np.uint16)[::-1]   # z up the image
    iio.imwrite(OUT / "hills.png", img)
    print(f"wrote {', '.join(sorted(p.name for p in OUT.iterdir()))} in {OUT}")


if __name__ == "__main__":
    main()
