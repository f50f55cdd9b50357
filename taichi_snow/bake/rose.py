"""A wind rose: the winds of a bake, and the scene turned and scaled to each (Taichi-free).

Conventions (README, "Bake a season"):
- a bearing is where the wind comes from, in degrees clockwise from north; north is +z (up the cover
  maps) and east is +x. A wind blowing toward (x, z) = (e, n) comes from atan2(-e, -n);
- `speed` is the scene wind's reference speed: |velocity| of its first source for a velocity wind,
  `speed` for a boundary-layer wind, and a factor on the force for a force wind. Every source of the
  scene is turned by the same angle and scaled by the same factor, as Simulation.set_wind does;
- frequencies are normalised to sum to 1.
"""
import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..scene.errors import SceneError

COLUMNS = ("from_deg", "speed", "frequency")
SAME = 1e-9          # degrees, and a relative speed: a wind this close to the scene's own is the scene unchanged


class RoseError(SceneError):
    """A rose that cannot be used: ``str(err) == "PATH:LINE: column: reason"`` (LINE left out for the
    whole file), the scene's errors' form; the command line prints it as one, exit 2."""

    def __reduce__(self):
        return (RoseError, (self.path, self.line, self.key, self.reason))


@dataclass(frozen=True)
class Wind:
    from_deg: float      # where it blows from, degrees clockwise from north, in [0, 360)
    speed: float         # the scene wind's reference speed (a factor for a force wind)
    frequency: float     # normalised: a rose's frequencies sum to 1

    @property
    def key(self) -> str:
        """The run's name: runs/<bearing>_<speed>/ (bearings and speeds to a thousandth)."""
        return f"{self.from_deg:07.3f}_{self.speed:.3f}"


def read(path) -> list:
    """The rows of ROSE.csv (header from_deg,speed,frequency), normalised; RoseError naming the line."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")       # a spreadsheet's CSV may start with a BOM
    except OSError as e:
        raise RoseError(path, None, "file", e.strerror or str(e)) from None
    except UnicodeError as e:
        raise RoseError(path, None, "file", f"not UTF-8 text ({e.reason})") from None
    rows = list(csv.reader(text.splitlines()))
    body = [(n, r) for n, r in enumerate(rows, 1) if any(c.strip() for c in r)]
    if not body:
        raise RoseError(path, None, "header", f"empty; it needs the header {','.join(COLUMNS)} and a row per wind")
    head_line, head = body[0]
    head = [c.strip() for c in head]
    for c in COLUMNS:
        if c not in head:
            raise RoseError(path, head_line, c, f"missing column (the header is {','.join(COLUMNS)}, got {','.join(head)})")
    at = {c: head.index(c) for c in COLUMNS}
    winds = []
    for line, r in body[1:]:
        vals = {}
        for c in COLUMNS:
            cell = r[at[c]].strip() if at[c] < len(r) else ""
            try:
                vals[c] = float(cell)
            except ValueError:
                raise RoseError(path, line, c, f"{cell!r} is not a number") from None
            if not math.isfinite(vals[c]):
                raise RoseError(path, line, c, f"{cell!r} is not a finite number")
        if not 0.0 <= vals["from_deg"] <= 360.0:
            raise RoseError(path, line, "from_deg", f"{vals['from_deg']:g} is outside 0-360")
        for c in ("speed", "frequency"):
            if vals[c] < 0.0:
                raise RoseError(path, line, c, f"{vals[c]:g} is negative")
        winds.append((line, vals))
    if not winds:
        raise RoseError(path, None, "rows", "no winds: the header needs at least one row under it")
    total = sum(v["frequency"] for _, v in winds)
    if total <= 0.0:
        raise RoseError(path, winds[0][0], "frequency", "the frequencies sum to 0")
    out = [Wind(v["from_deg"] % 360.0, v["speed"], v["frequency"] / total) for _, v in winds]
    keys = {}
    for (line, _), w in zip(winds, out):
        if w.key in keys:
            raise RoseError(path, line, "from_deg", f"the same wind as line {keys[w.key]} (merge their frequencies)")
        keys[w.key] = line
    return out


def reference(scene):
    """(bearing the scene's wind comes from, its reference speed): its first wind source's."""
    if not scene.wind:
        raise ValueError(f"{scene.source}: wind: the scene has no wind to turn (a bake needs one)")
    w = scene.wind[0]
    v = w.vector()
    e, n = float(v[0]), float(v[2])
    if math.hypot(e, n) == 0.0:
        raise ValueError(f"{scene.source}: wind[0]: the wind has no horizontal direction to turn")
    bearing = math.degrees(math.atan2(-e, -n)) % 360.0
    if w.type == "boundary_layer":
        speed = float(w.speed)
    elif w.velocity is not None:
        speed = float(np.linalg.norm(v))
    else:
        speed = 1.0       # a force wind: the speed is a factor on it
    return bearing, speed


def even(scene, k, speeds=None) -> list:
    """K bearings evenly spaced from the scene's own wind's, at each of `speeds` (default the scene's),
    equally weighted. ValueError when two are the same run (speeds that round to one folder name)."""
    bearing, speed = reference(scene)
    speeds = [speed] if not speeds else list(speeds)
    names = [f"{float(s):.3f}" for s in speeds]
    if len(set(names)) < len(names):
        raise ValueError(f"{','.join(map(str, speeds))}: two speeds are the same to a thousandth")
    return [Wind((bearing + 360.0 * i / k) % 360.0, float(s), 1.0 / (k * len(speeds)))
            for i in range(k) for s in speeds]


def turned(scene, wind):
    """The scene with every wind source turned to blow from wind.from_deg and scaled to wind.speed;
    the scene itself (not a copy) when that is its own wind."""
    bearing, speed = reference(scene)
    turn = (wind.from_deg - bearing + 180.0) % 360.0 - 180.0       # degrees clockwise, in [-180, 180)
    factor = wind.speed / speed
    if abs(turn) < SAME and abs(factor - 1.0) < SAME:
        return scene
    a = math.radians(turn)
    c, s = math.cos(a), math.sin(a)

    def rot(v):        # the bearing of (e, n) grows by `turn`: clockwise seen from above
        v = np.asarray(v, float)
        return np.array([c * v[0] + s * v[2], v[1], -s * v[0] + c * v[2]])

    ch = {}
    for i, w in enumerate(scene.wind):
        if w.type == "boundary_layer":
            ch[f"wind[{i}].direction"] = rot(w.direction)
            ch[f"wind[{i}].speed"] = float(w.speed) * factor
        for name in ("velocity", "force"):
            v = getattr(w, name)
            if v is not None:
                ch[f"wind[{i}].{name}"] = factor * rot(v)
    return scene.replace(**ch)
