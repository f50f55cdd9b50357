"""A bake's runs combined into one cover (Taichi-free): the runs' depths as read back from DIR/runs/, in the
rose's order, summed in float64 in that order, so that the outputs are the same bytes however the runs
were spread.

- depth.npy: the frequency-weighted expected depth on each column's topmost surface, metres, float64,
  (m_x, m_z): what `simulate --cover-out F.npy` writes for one run; depth.png: the same in 16-bit mm;
- max_depth.npy: the deepest over the winds;
- h_h0.png: the expected map over its open-ground mean, with the buildings' outlines (matplotlib);
- loads.csv: each roof's mean and maximum load, kg/m^2, expected and per wind (roofs.py);
- with cover_obj, the expected cover as an OBJ mesh.
"""
import csv
import importlib.util
import sys

import numpy as np

from ..cover import maps
from . import roofs


def expected(winds, depths):
    """(expected, max) of the runs' depths: sum of frequency x depth in the rose's order, and the max."""
    e = np.zeros_like(depths[0], dtype=np.float64)
    for w, d in zip(winds, depths):
        e += w.frequency * d
    return e, np.max(np.stack(depths), axis=0)


def write(scene, winds, depths, out, surface, cover_obj=None) -> dict:
    """Write the combined outputs of the runs' `depths` (in the rose's order) into `out`; what was
    written, for bake.json."""
    exp, deepest = expected(winds, depths)
    open_columns = surface["open"]
    maps.write_height(out / "depth.npy", exp)
    maps.write_height(out / "depth.png", exp)
    np.save(out / "max_depth.npy", deepest)
    written = ["depth.npy", "depth.png", "max_depth.npy", "loads.csv"]
    if importlib.util.find_spec("matplotlib") is not None:
        maps.plot_depth(out / "h_h0.png", {"cover_depth": exp}, scene, open_columns,
                        title=f"{scene.name}: the expected snow over {len(winds)} winds")
        written.append("h_h0.png")
    else:
        print("bake: h_h0.png left out: it needs pip install 'taichi-snow[plot]'", file=sys.stderr)
    owner = roofs.owners(scene, open_columns)
    density = float(scene.cover.density)
    with open(out / "loads.csv", "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["roof", "wind", "from_deg", "speed", "frequency", "columns", "mean_kg_m2", "max_kg_m2"])
        rows = [("expected", "", "", "", exp)] + [(w.key, f"{w.from_deg:g}", f"{w.speed:g}", f"{w.frequency:.6g}", d)
                                                 for w, d in zip(winds, depths)]
        for name, bearing, speed, freq, d in rows:
            for i, n, mean, peak in roofs.loads(d, owner, density):
                wr.writerow([f"building_{i}", name, bearing, speed, freq, n, f"{mean:.4f}", f"{peak:.4f}"])
    if cover_obj:
        from ..export.usd import write_cover_obj
        write_cover_obj(cover_obj, {"cover_base": surface["cover_base"], "cover_depth": exp}, scene)
        written.append(str(cover_obj))
    h0 = maps.open_mean({"cover_depth": exp}, open_columns)
    return {"written": written, "open_mean_depth_m": h0, "max_depth_m": float(deepest.max())}
