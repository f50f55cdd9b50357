"""The scene model: the dataclasses a validated scene is made of, their defaults from schema.py.

``Scene.load(path)`` reads a file (reader.py) and validates it (validate.py);
``Scene.from_dict(data)`` validates a mapping; ``Scene.to_dict()`` gives back a plain mapping
that ``from_dict`` accepts, so ``Scene.from_dict(s.to_dict()) == s``.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field, fields, is_dataclass

import numpy as np

from . import reader, validate
from .schema import default as D


def _vec(v) -> np.ndarray:
    return np.array(v, dtype=np.float64).reshape(3)


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return a is not None and b is not None and np.array_equal(a, b)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


def _plain(v):
    """A value as plain Python (lists, floats, ints, strings, bools, None, dicts)."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    if isinstance(v, _Cfg):
        return v.to_dict()
    return v


class _Cfg:
    """Base of the config dataclasses: fields named in ``_vectors`` become float64 arrays of
    shape (3,) (None stays None); equality understands arrays and skips fields with
    ``compare=False``; ``to_dict`` writes the fields that are not None."""

    _vectors = ()

    def __post_init__(self):
        for name in self._vectors:
            if getattr(self, name) is not None:
                setattr(self, name, _vec(getattr(self, name)))

    def __eq__(self, other):
        if type(other) is not type(self):
            return NotImplemented
        return all(_same(getattr(self, f.name), getattr(other, f.name)) for f in fields(self) if f.compare)

    def to_dict(self) -> dict:
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self) if getattr(self, f.name) is not None}


@dataclass(eq=False)
class Box(_Cfg):
    min: np.ndarray
    max: np.ndarray
    _vectors = ("min", "max")

    def contains(self, p):
        """True where point(s) ``p`` (shape (3,) or (n, 3)) lie in the closed box."""
        p = np.asarray(p, dtype=np.float64)
        return np.all((p >= self.min) & (p <= self.max), axis=-1)


@dataclass(eq=False)
class Sphere(_Cfg):
    center: np.ndarray
    radius: float
    _vectors = ("center",)

    def contains(self, p):
        p = np.asarray(p, dtype=np.float64)
        return np.sum((p - self.center) ** 2, axis=-1) <= self.radius**2


@dataclass(eq=False)
class TimeCfg(_Cfg):
    dt: float = D("time.dt")
    substeps: int = D("time.substeps")
    integrator: str = D("time.integrator")


@dataclass(eq=False)
class DomainCfg(_Cfg):
    cells: tuple = D("domain.cells")
    spacing: float = D("domain.spacing")
    sides: str = D("domain.sides")
    fixed_layers: tuple = D("domain.fixed_layers")

    def __post_init__(self):
        self.cells, self.fixed_layers = tuple(int(c) for c in self.cells), tuple(self.fixed_layers)

    @property
    def size(self) -> np.ndarray:
        """Extent of the domain box [0, size] in metres."""
        return np.array(self.cells, dtype=np.float64) * self.spacing


@dataclass(eq=False)
class AirCfg(_Cfg):
    model: str = D("air.model")
    reach: float = D("air.reach")
    repulsion: float = D("air.repulsion")
    viscosity: float = D("air.viscosity")
    jitter: float = D("air.jitter")
    cell: float | None = D("air.cell")                 # None: domain.spacing (model: grid only)
    advection: str = D("air.advection")
    kinematic_viscosity: float = D("air.kinematic_viscosity")
    slip: str = D("air.slip")
    turbulence: str | None = D("air.turbulence")      # None: derived (Scene._derive)
    smagorinsky: float | None = D("air.smagorinsky")  # None: derived
    mixing_limit: float = D("air.mixing_limit")
    tolerance: float = D("air.tolerance")
    max_iterations: int = D("air.max_iterations")


@dataclass(eq=False)
class SnowCfg(_Cfg):
    count: int = D("snow.count")
    reach: float = D("snow.reach")
    fall_speed: float | None = D("snow.fall_speed")
    drag: float | None = D("snow.drag")
    concentration: float | None = D("snow.concentration")       # None: the snowfall's (snowfall.py)
    reaction: float | None = D("snow.reaction")                 # None: from the concentration
    collision_distance: float | None = D("snow.collision_distance")   # None: half the spacing
    spawn: Box | None = D("snow.spawn")                                # None: the top layer
    initial: str = D("snow.initial")


@dataclass(eq=False)
class Gust(_Cfg):
    period: float
    amplitude: float


@dataclass(eq=False)
class WindCfg(_Cfg):
    type: str
    force: np.ndarray | None = D("wind.force")
    velocity: np.ndarray | None = D("wind.velocity")
    relax: float = D("wind.relax")
    fraction: float = D("wind.fraction")
    region: Box | Sphere | None = None
    gust: Gust | None = D("wind.gust")
    speed: float | None = None           # the boundary_layer wind's (None on the others)
    height: float | None = None
    roughness: float | None = None
    direction: np.ndarray | None = None
    _vectors = ("force", "velocity", "direction")

    def vector(self) -> np.ndarray:
        """The source's vector: its `velocity` or `force`, or a boundary layer's speed x direction."""
        if self.type == "boundary_layer":
            return self.speed * np.asarray(self.direction, float)
        return np.asarray(self.velocity if self.velocity is not None else self.force, float)

    def to_dict(self) -> dict:
        out = {k: v for k, v in super().to_dict().items() if k != "region"}
        if self.type == "local":
            out.pop("fraction", None)     # local wind has none
        if self.region is not None:
            out["box" if isinstance(self.region, Box) else "sphere"] = self.region.to_dict()
        return out


@dataclass(eq=False)
class BuildingCfg(_Cfg):
    box: Box | None = None
    mesh: str | None = None             # the mesh file's absolute path (geometry/mesh.py)
    position: np.ndarray | None = None  # mesh only
    scale: float | None = None
    rotate: float | None = None
    _vectors = ("position",)


@dataclass(eq=False)
class TerrainCfg(_Cfg):
    heightmap: str | None = None        # absolute paths (geometry/terrain.py)
    height: float = D("terrain.height")
    mesh: str | None = None


@dataclass(eq=False)
class MoverCfg(_Cfg):
    path: np.ndarray
    speed: float
    loop: bool = D("movers.loop")
    radius: float = D("movers.radius")

    def __post_init__(self):
        self.path = np.array(self.path, dtype=np.float64).reshape(-1, 3)


@dataclass(eq=False)
class CameraCfg(_Cfg):
    position: np.ndarray
    lookat: np.ndarray
    fov: float = D("camera.fov")
    _vectors = ("position", "lookat")


@dataclass(eq=False)
class WatchdogCfg(_Cfg):
    max_speed: float | None = D("watchdog.max_speed")   # None: the Simulation derives a bound


@dataclass(eq=False)
class ErosionCfg(_Cfg):
    threshold: float | None = D("erosion.threshold")      # None: from friction_threshold
    friction_threshold: float | None = D("erosion.friction_threshold")
    rate: float = D("erosion.rate")


@dataclass(eq=False)
class CoverCfg(_Cfg):
    cell: float = D("cover.cell")
    rate: float = D("cover.rate")
    accelerate: float = D("cover.accelerate")
    density: float = D("cover.density")
    repose: float = D("cover.repose")
    initial_depth: float = D("cover.initial_depth")
    snowfall: bool = D("cover.snowfall")
    erosion: ErosionCfg | None = None      # None: no erosion


def default_camera(domain: DomainCfg) -> CameraCfg:
    """A view from the +x/+z side that frames the whole domain."""
    return CameraCfg(*validate.default_camera(domain.size))


@dataclass(eq=False)
class Scene(_Cfg):
    name: str
    description: str = D("description")
    seed: int = D("seed")
    time: TimeCfg = field(default_factory=TimeCfg)
    domain: DomainCfg = field(default_factory=DomainCfg)
    air: AirCfg = field(default_factory=AirCfg)
    snow: SnowCfg = field(default_factory=SnowCfg)
    wind: list = field(default_factory=list)
    buildings: list = field(default_factory=list)
    movers: list = field(default_factory=list)
    camera: CameraCfg | None = None
    quality: str | None = D("quality")     # a preset (presets.py) applied when a Simulation is built
    watchdog: WatchdogCfg = field(default_factory=WatchdogCfg)
    cover: CoverCfg | None = None          # the snow cover (cover/); None: off, nothing of it built
    terrain: TerrainCfg | None = None      # the ground's shape (geometry/); None: flat at y = 0
    source: str = field(default="<dict>", compare=False)   # where it was read from; not part of the scene

    def __post_init__(self):
        self._derived = set()  # dotted fields filled from others (domain, winds), recomputed by replace()
        self._derive()

    def boxes(self) -> list:
        """[(min, max)] of the box buildings (mesh buildings are geometry/'s)."""
        return [(b.box.min, b.box.max) for b in self.buildings if b.box is not None]

    @property
    def has_meshes(self) -> bool:
        return any(b.mesh is not None for b in self.buildings)

    def _derive(self):
        from .schema import WALL_SMAGORINSKY
        d, s, a = self.domain, self.snow, self.air
        if s.collision_distance is None:
            s.collision_distance = 0.5 * d.spacing
            self._derived.add("snow.collision_distance")
        if s.spawn is None:
            size = d.size
            s.spawn = Box([0.0, size[1] - d.spacing, 0.0], size)
            self._derived.add("snow.spawn")
        if a.turbulence is None:     # the eddies under a boundary layer on the grid
            layer = any(w.type == "boundary_layer" for w in self.wind)
            a.turbulence = "mixing_length" if layer and a.model == "grid" else "none"
            self._derived.add("air.turbulence")
        if a.smagorinsky is None:
            a.smagorinsky = WALL_SMAGORINSKY if a.turbulence != "none" else 0.0
            self._derived.add("air.smagorinsky")

    @classmethod
    def load(cls, path, overrides: dict | None = None) -> Scene:
        """Read and validate a YAML scene file. ``overrides`` sets ``section.key`` values (e.g.
        ``{"air.model": "grid"}`` for the CLI's ``--air``) in the file's mapping before it is
        validated, so every check still runs and names the file's lines."""
        data, lines = reader.read(path)
        for dotted, value in (overrides or {}).items():
            section, _, name = dotted.rpartition(".")
            if not section:
                data[name] = value
            elif isinstance(data.get(section, {}) or {}, dict):   # a malformed section is reported as such
                data[section] = dict(data.get(section) or {}, **{name: value})
        return cls._make(validate.check(data, validate.Ctx(str(path), lines)), str(path))

    @classmethod
    def from_dict(cls, data: dict, source: str = "<dict>") -> Scene:
        """Validate a parsed mapping exactly like ``load`` (errors have line None)."""
        return cls._make(validate.check(data, validate.Ctx(source, None)), source)

    @classmethod
    def _make(cls, v: dict, source: str) -> Scene:
        """The dataclasses of a validated mapping (validate.check's result)."""
        def box(b):
            return None if b is None else Box(b["min"], b["max"])

        def wind(w):
            region = box(w["box"]) if w["box"] is not None else (
                None if w["sphere"] is None else Sphere(w["sphere"]["center"], w["sphere"]["radius"]))
            return WindCfg(type=w["type"], force=w["force"], velocity=w["velocity"], relax=w["relax"],
                           fraction=w["fraction"], region=region,
                           gust=None if w["gust"] is None else Gust(**w["gust"]),
                           speed=w["speed"], height=w["height"], roughness=w["roughness"], direction=w["direction"])

        snow = dict(v["snow"], spawn=box(v["snow"]["spawn"]))
        return cls(name=v["name"], description=v["description"], seed=v["seed"], time=TimeCfg(**v["time"]),
                   domain=DomainCfg(**v["domain"]), air=AirCfg(**v["air"]), snow=SnowCfg(**snow),
                   wind=[wind(w) for w in v["wind"]], buildings=[BuildingCfg(box(b["box"]), b["mesh"], b["position"], b["scale"], b["rotate"])
                                             for b in v["buildings"]],
                   movers=[MoverCfg(**m) for m in v["movers"]],
                   camera=None if v["camera"] is None else CameraCfg(**v["camera"]),
                   quality=v["quality"], watchdog=WatchdogCfg(**v["watchdog"]),
                   cover=None if v["cover"] is None else CoverCfg(**dict(
                       v["cover"], erosion=None if v["cover"]["erosion"] is None else ErosionCfg(**v["cover"]["erosion"]))),
                   terrain=None if v["terrain"] is None else TerrainCfg(**v["terrain"]),
                   source=source)

    def to_dict(self) -> dict:
        """A plain mapping (lists, numbers, strings, bools) that ``from_dict`` accepts and that
        round-trips: ``Scene.from_dict(s.to_dict()) == s``. Snow fields derived from the domain
        are left out, so they are derived again."""
        out = super().to_dict()
        out.pop("source", None)
        for name in self._derived:
            section, key = name.split(".")
            out[section].pop(key, None)
        if self.snow.fall_speed is not None:
            out["snow"].pop("drag", None)
        return out

    def replace(self, **dotted) -> Scene:
        """Deep copy with fields set by dotted path, e.g. ``**{"snow.count": 10, "wind[0].relax": 2}``.

        Values are not re-validated. Snow fields that were derived from the domain (spawn,
        collision_distance) are derived again unless set here. Unknown fields raise
        AttributeError, bad list indices IndexError/KeyError.
        """
        new = copy.deepcopy(self)
        for key in self._derived:
            if not any(k == key or k.startswith(key + ".") for k in dotted):
                section, name = key.split(".")
                setattr(getattr(new, section), name, None)
        for key, value in dotted.items():
            _assign(new, key, value)
        new._derived = set()
        new._derive()
        return new


def _assign(obj, key: str, value):
    parts = key.replace("]", "").replace("[", ".").split(".")
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(obj, list):
            if not part.isdigit():
                raise KeyError(f"{part!r} is not a list index (in {key!r})")
            if last:
                obj[int(part)] = value
            obj = obj[int(part)]
            continue
        if not is_dataclass(obj) or part not in {f.name for f in fields(obj)}:
            raise AttributeError(f"{type(obj).__name__} has no field {part!r} (in {key!r})")
        if last:
            old = getattr(obj, part)
            if isinstance(old, np.ndarray) and value is not None:
                value = np.array(value, dtype=np.float64)
            elif isinstance(old, tuple) and isinstance(value, list):
                value = tuple(value)
            setattr(obj, part, value)
        obj = getattr(obj, part)
