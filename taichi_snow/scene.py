"""Scene files: YAML text -> validated dataclasses (no Taichi needed here).

``Scene.load(path)`` parses a scene file (format in ``scenes/README.md``),
``Scene.from_dict(data)`` validates an already-parsed mapping. Every problem is
reported as a ``SceneError`` that names the file, the 1-based line, the dotted
key (``snow.spawn.min``, ``wind[1].force``) and the reason, on one line.

Units: lengths in metres, times in seconds, accelerations in m/s^2. The domain
is the box [0, cells * spacing] on each axis; y is up. A key set to ``null``
counts as omitted.
"""
from __future__ import annotations

import copy
import difflib
import math
import operator
import re
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path

import numpy as np
import yaml

INTEGRATORS = ("paper", "stable")
SIDES = ("periodic", "walls")
LAYERS = ("bottom", "top")
AIR_MODELS = ("particles", "none")
INITIAL = ("column", "spawn")
WIND_TYPES = ("global", "local")
QUALITIES = ("fast", "balanced", "accurate")
MAX_WIND_SOURCES = 32   # each global source owns one bit of a per-particle mask
_MAP, _SEQ = "tag:yaml.org,2002:map", "tag:yaml.org,2002:seq"
_COMPARE = {">": operator.gt, ">=": operator.ge, "<": operator.lt, "<=": operator.le}


class SceneError(Exception):
    """A scene that cannot be used: ``str(err) == "PATH:LINE: key: reason"``."""

    def __init__(self, path, line, key, reason):
        self.path, self.line, self.key, self.reason = str(path), line, key, reason
        super().__init__(str(self))

    def __str__(self):
        where = self.path if self.line is None else f"{self.path}:{self.line}"
        return " ".join(f"{where}: {self.key}: {self.reason}".splitlines())

    def __reduce__(self):
        return (SceneError, (self.path, self.line, self.key, self.reason))


# ---------------------------------------------------------------- dataclasses


def _vec(v) -> np.ndarray:
    return np.array(v, dtype=np.float64).reshape(3)


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return a is not None and b is not None and np.array_equal(a, b)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


class _Cfg:
    """Base of the config dataclasses: fields named in ``_vectors`` become float64
    arrays of shape (3,) (None stays None); equality understands arrays."""

    _vectors = ()

    def __post_init__(self):
        for name in self._vectors:
            if getattr(self, name) is not None:
                setattr(self, name, _vec(getattr(self, name)))

    def __eq__(self, other):
        if type(other) is not type(self):
            return NotImplemented
        return all(_same(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))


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
    dt: float = 1 / 24
    substeps: int = 1
    integrator: str = "stable"


@dataclass(eq=False)
class DomainCfg(_Cfg):
    cells: tuple = (13, 8, 13)
    spacing: float = 4.0
    sides: str = "periodic"
    fixed_layers: tuple = ("bottom", "top")

    def __post_init__(self):
        self.cells, self.fixed_layers = tuple(int(c) for c in self.cells), tuple(self.fixed_layers)

    @property
    def size(self) -> np.ndarray:
        """Extent of the domain box [0, size] in metres."""
        return np.array(self.cells, dtype=np.float64) * self.spacing


@dataclass(eq=False)
class AirCfg(_Cfg):
    model: str = "particles"
    reach: float = 2.0
    repulsion: float = 2.0
    viscosity: float = 0.0
    jitter: float = 0.3


@dataclass(eq=False)
class SnowCfg(_Cfg):
    count: int = 1000
    reach: float = 1.0
    fall_speed: float | None = 1.0
    drag: float | None = None
    reaction: float = 0.05
    collision_distance: float | None = None
    spawn: Box | None = None
    initial: str = "column"


@dataclass(eq=False)
class Gust(_Cfg):
    period: float
    amplitude: float


@dataclass(eq=False)
class WindCfg(_Cfg):
    type: str
    force: np.ndarray | None = None
    velocity: np.ndarray | None = None
    relax: float = 1.0
    fraction: float = 0.2
    region: Box | Sphere | None = None
    gust: Gust | None = None
    _vectors = ("force", "velocity")


@dataclass(eq=False)
class BuildingCfg(_Cfg):
    box: Box


@dataclass(eq=False)
class MoverCfg(_Cfg):
    path: np.ndarray
    speed: float
    loop: bool = True
    radius: float = 0.0

    def __post_init__(self):
        self.path = np.array(self.path, dtype=np.float64).reshape(-1, 3)


@dataclass(eq=False)
class CameraCfg(_Cfg):
    position: np.ndarray
    lookat: np.ndarray
    fov: float = 45.0
    _vectors = ("position", "lookat")


def default_camera(domain: DomainCfg) -> CameraCfg:
    """A view from the +x/+z side that frames the whole domain."""
    size = domain.size
    return CameraCfg(size * (80 / 52, 40 / 32, 110 / 52), size * (0.5, 12 / 32, 0.5))


@dataclass(eq=False)
class Scene(_Cfg):
    name: str
    description: str = ""
    seed: int = 0
    time: TimeCfg = field(default_factory=TimeCfg)
    domain: DomainCfg = field(default_factory=DomainCfg)
    air: AirCfg = field(default_factory=AirCfg)
    snow: SnowCfg = field(default_factory=SnowCfg)
    wind: list = field(default_factory=list)
    buildings: list = field(default_factory=list)
    movers: list = field(default_factory=list)
    camera: CameraCfg | None = None
    quality: str | None = None       # a preset (presets.py) applied when a Simulation is built
    source: str = "<dict>"

    def __post_init__(self):
        self._derived = set()  # snow fields filled from the domain, recomputed by replace()
        self._derive()

    def _derive(self):
        d, s = self.domain, self.snow
        if s.collision_distance is None:
            s.collision_distance = 0.5 * d.spacing
            self._derived.add("collision_distance")
        if s.spawn is None:
            size = d.size
            s.spawn = Box([0.0, size[1] - d.spacing, 0.0], size)
            self._derived.add("spawn")

    @classmethod
    def load(cls, path) -> Scene:
        """Read and validate a YAML scene file."""
        src = str(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
        except UnicodeDecodeError as e:
            raise SceneError(src, None, "<file>", f"not UTF-8 text ({e.reason} at byte {e.start})") from None
        except OSError as e:
            why = "no such file" if isinstance(e, FileNotFoundError) else f"cannot read: {e.strerror or e}"
            raise SceneError(src, None, "<file>", why) from None
        data, lines = _compose(text, src)
        return _build(data, _Ctx(src, lines))

    @classmethod
    def from_dict(cls, data: dict, source: str = "<dict>") -> Scene:
        """Validate a parsed mapping exactly like ``load`` (errors have line None)."""
        return _build(data, _Ctx(source, None))

    def replace(self, **dotted) -> Scene:
        """Deep copy with fields set by dotted path, e.g. ``**{"snow.count": 10, "wind[0].relax": 2}``.

        Values are not re-validated. Snow fields that were derived from the
        domain (spawn, collision_distance) are derived again unless set here.
        Unknown fields raise AttributeError, bad list indices IndexError/KeyError.
        """
        new = copy.deepcopy(self)
        for name in self._derived:
            key = f"snow.{name}"
            if not any(k == key or k.startswith(key + ".") for k in dotted):
                setattr(new.snow, name, None)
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


# ------------------------------------------------------------- YAML -> python


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads exponents without a dot (``1e-3``) as floats."""


_Loader.add_implicit_resolver("tag:yaml.org,2002:float", re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"),
                              list("-+0123456789"))


def _compose(text: str, src: str):
    """Parse YAML into plain python, plus {dotted key: 1-based line}."""
    loader = None
    try:
        loader = _Loader(text)
        root = loader.get_single_node()
        if root is None:
            raise SceneError(src, 1, "<root>", "the file is empty; expected a mapping with at least 'name'")
        if not isinstance(root, yaml.MappingNode):
            kind = "a list" if isinstance(root, yaml.SequenceNode) else f"the value {root.value!r}"
            raise SceneError(src, root.start_mark.line + 1, "<root>",
                             f"expected a mapping at the top level, got {kind}")
        lines = {"<root>": root.start_mark.line + 1}
        return _to_py(loader, root, "", lines, src), lines
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None) or getattr(e, "context_mark", None)
        line = mark.line + 1 if mark is not None else None
        if isinstance(e, yaml.reader.ReaderError):
            line, problem = text.count("\n", 0, e.position) + 1, e.reason
        else:
            problem = getattr(e, "problem", None) or getattr(e, "context", None) or str(e)
        raise SceneError(src, line, "<file>", f"not valid YAML: {problem}") from None
    finally:
        if loader is not None:
            loader.dispose()


def _to_py(loader, node, path, lines, src, above=()):
    if id(node) in above:
        raise SceneError(src, node.start_mark.line + 1, path, "an alias refers to a node that contains it")
    above += (id(node),)
    if not isinstance(node, yaml.ScalarNode) and node.tag not in (_MAP, _SEQ):
        raise SceneError(src, node.start_mark.line + 1, path or "<root>", f"unsupported tag '{node.tag}'")
    if isinstance(node, yaml.MappingNode):
        out = {}
        for knode, vnode in node.value:
            line = knode.start_mark.line + 1
            key = loader.construct_object(knode) if isinstance(knode, yaml.ScalarNode) else None
            if not isinstance(key, str):
                raise SceneError(src, line, path or "<root>", f"keys must be strings, got {_show(key)}")
            sub = f"{path}.{key}" if path else key
            if key in out:
                raise SceneError(src, line, sub, f"duplicate key '{key}' (first given on line {lines[sub]})")
            lines[sub] = line
            out[key] = _to_py(loader, vnode, sub, lines, src, above)
        return out
    if isinstance(node, yaml.SequenceNode):
        out = []
        for i, item in enumerate(node.value):
            lines[f"{path}[{i}]"] = item.start_mark.line + 1
            out.append(_to_py(loader, item, f"{path}[{i}]", lines, src, above))
        return out
    return loader.construct_object(node)


# ------------------------------------------------------------------ validation


class _Ctx:
    def __init__(self, path, lines):
        self.path, self.lines = path, lines

    def line(self, key):
        """Line of ``key``, else of its nearest written parent; None for dicts."""
        if self.lines is None:
            return None
        while key and key not in self.lines:
            key = re.sub(r"(\.[^.\[\]]*|\[\d+\])$", "", key)
        return self.lines.get(key or "<root>")

    def fail(self, key, reason, line=None):
        raise SceneError(self.path, line if line is not None else self.line(key), key, reason)


def _show(v) -> str:
    if v is None:
        return "null"
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, dict):
        return "a mapping"
    if isinstance(v, (list, tuple, np.ndarray)):
        return f"a list of {len(v)} items"
    s = repr(v)
    return s if len(s) <= 40 else s[:37] + "..."


def _hint(word, options) -> str:
    close = difflib.get_close_matches(str(word), options, n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else f" (expected one of: {', '.join(options)})"


class _Map:
    """One mapping of the scene: unknown-key check plus typed getters."""

    def __init__(self, ctx, key, value, allowed):
        value = {} if value is None else value
        if not isinstance(value, dict):
            ctx.fail(key, f"expected a mapping, got {_show(value)}")
        self.ctx, self.key, self.data = ctx, key, value
        for k in value:
            if k not in allowed:
                ctx.fail(self.sub(k), f"unknown key '{k}'" + _hint(k, allowed))

    def sub(self, name):
        return f"{self.key}.{name}" if self.key else str(name)

    def has(self, name):
        return self.data.get(name) is not None

    def get(self, name, conv, default=None, **kw):
        v = self.data.get(name)
        return default if v is None else conv(self.ctx, self.sub(name), v, **kw)

    def need(self, name, conv, **kw):
        if not self.has(name):
            self.ctx.fail(self.sub(name), f"missing required key '{name}'")
        return self.get(name, conv, **kw)


def _number(ctx, key, v, gt=None, ge=None, lt=None, le=None):
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        ctx.fail(key, f"expected a number, got {_show(v)}")
    v = float(v)
    if not math.isfinite(v):
        ctx.fail(key, f"expected a finite number, got {v}")
    for op, bound in ((">", gt), (">=", ge), ("<", lt), ("<=", le)):
        if bound is not None and not _COMPARE[op](v, bound):
            ctx.fail(key, f"must be {op} {bound:g}, got {v:g}")
    return v


def _integer(ctx, key, v, ge=None):
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
        ctx.fail(key, f"expected an integer, got {_show(v)}")
    if ge is not None and v < ge:
        ctx.fail(key, f"must be >= {ge}, got {v}")
    return int(v)


def _string(ctx, key, v):
    if not isinstance(v, str):
        ctx.fail(key, f"expected a string, got {_show(v)}")
    return v


def _boolean(ctx, key, v):
    if not isinstance(v, (bool, np.bool_)):
        ctx.fail(key, f"expected true or false, got {_show(v)}")
    return bool(v)


def _choice(ctx, key, v, options):
    if _string(ctx, key, v) not in options:
        ctx.fail(key, f"unknown value '{v}'" + _hint(v, options))
    return v


def _list(ctx, key, v, n=None, at_least=0, what="items"):
    """Check a list; return its items as (dotted key, value) pairs."""
    if not isinstance(v, (list, tuple, np.ndarray)):
        ctx.fail(key, f"expected a list of {what}, got {_show(v)}")
    if n is not None and len(v) != n:
        ctx.fail(key, f"expected {n} {what}, got {len(v)}")
    if len(v) < at_least:
        ctx.fail(key, f"expected at least {at_least} {what}, got {len(v)}")
    return [(f"{key}[{i}]", x) for i, x in enumerate(v)]


def _vec3(ctx, key, v):
    return np.array([_number(ctx, k, x) for k, x in _list(ctx, key, v, n=3, what="numbers")])


def _cells(ctx, key, v):
    return tuple(_integer(ctx, k, x, ge=1) for k, x in _list(ctx, key, v, n=3, what="integers"))


def _layers(ctx, key, v):
    layers = []
    for k, x in _list(ctx, key, v, what="layer names"):
        if _choice(ctx, k, x, LAYERS) in layers:
            ctx.fail(k, f"'{x}' is listed twice")
        layers.append(x)
    return tuple(layers)


def _path(ctx, key, v):
    return np.array([_vec3(ctx, k, p) for k, p in _list(ctx, key, v, at_least=2, what="points")])


def _box(ctx, key, v, within=None):
    """A box; with ``within`` (the domain size) it must lie in [0, within]."""
    m = _Map(ctx, key, v, ("min", "max"))
    lo, hi = m.need("min", _vec3), m.need("max", _vec3)
    for a, axis in enumerate("xyz"):
        if lo[a] > hi[a]:
            ctx.fail(key, f"min {axis} = {lo[a]:g} is greater than max {axis} = {hi[a]:g}")
    tol = 1e-9 * max(1.0, float(np.max(within))) if within is not None else 0.0
    for a, axis in enumerate("xyz" if within is not None else ""):
        for end, val in (("min", lo[a]), ("max", hi[a])):
            if not -tol <= val <= within[a] + tol:
                ctx.fail(f"{key}.{end}", f"{axis} = {val:g} is outside the domain [0, {within[a]:g}]")
    return Box(lo, hi)


def _sphere(ctx, key, v):
    m = _Map(ctx, key, v, ("center", "radius"))
    return Sphere(m.need("center", _vec3), m.need("radius", _number, gt=0))


def _gust(ctx, key, v):
    m = _Map(ctx, key, v, ("period", "amplitude"))
    return Gust(m.need("period", _number, gt=0), m.need("amplitude", _number, ge=0))


def _wind(ctx, key, v):
    m = _Map(ctx, key, v, ("type", "force", "velocity", "relax", "fraction", "box", "sphere", "gust"))
    kind = m.need("type", _choice, options=WIND_TYPES)
    if m.has("force") and m.has("velocity"):
        ctx.fail(m.sub("velocity"), "give either 'force' or 'velocity', not both")
    if not (m.has("force") or m.has("velocity")):
        ctx.fail(key, "a wind source needs 'force' or 'velocity'")
    if kind == "global":
        for k in ("box", "sphere"):
            if m.has(k):
                ctx.fail(m.sub(k), f"'{k}' is only for local wind; global wind acts on the whole domain")
    else:
        if m.has("fraction"):
            ctx.fail(m.sub("fraction"), "'fraction' is only for global wind; local wind acts on all air in its region")
        if m.has("box") and m.has("sphere"):
            ctx.fail(m.sub("sphere"), "give either 'box' or 'sphere', not both")
        if not (m.has("box") or m.has("sphere")):
            ctx.fail(key, "local wind needs a region: 'box' or 'sphere'")
    return WindCfg(type=kind, force=m.get("force", _vec3), velocity=m.get("velocity", _vec3),
                   relax=m.get("relax", _number, 1.0, gt=0), fraction=m.get("fraction", _number, 0.2, ge=0, le=1),
                   region=m.get("box", _box) if m.has("box") else m.get("sphere", _sphere),
                   gust=m.get("gust", _gust))


def _mover(ctx, key, v):
    m = _Map(ctx, key, v, ("path", "speed", "loop", "radius"))
    return MoverCfg(path=m.need("path", _path), speed=m.need("speed", _number, gt=0),
                    loop=m.get("loop", _boolean, True), radius=m.get("radius", _number, 0.0, ge=0))


def _building(ctx, key, v, size):
    return BuildingCfg(_Map(ctx, key, v, ("box",)).need("box", _box, within=size))


def _snow(ctx, key, v, size):
    m = _Map(ctx, key, v, ("count", "reach", "fall_speed", "drag", "reaction", "collision_distance",
                           "spawn", "initial"))
    if m.has("fall_speed") and m.has("drag"):
        ctx.fail(m.sub("drag"), "give either 'fall_speed' or 'drag', not both")
    return SnowCfg(count=m.get("count", _integer, 1000, ge=0), reach=m.get("reach", _number, 1.0, gt=0),
                   fall_speed=None if m.has("drag") else m.get("fall_speed", _number, 1.0, gt=0),
                   drag=m.get("drag", _number, ge=0), reaction=m.get("reaction", _number, 0.05, ge=0),
                   collision_distance=m.get("collision_distance", _number, ge=0),
                   spawn=m.get("spawn", _box, within=size),
                   initial=m.get("initial", _choice, "column", options=INITIAL))


def _build(data, ctx) -> Scene:
    if not isinstance(data, dict):
        ctx.fail("<root>", f"expected a mapping at the top level, got {_show(data)}")
    top = _Map(ctx, "", data, ("name", "description", "seed", "time", "domain", "air", "snow",
                               "wind", "buildings", "movers", "camera", "quality"))
    if not top.has("name"):
        ctx.fail("name", "missing required key 'name'", line=None if ctx.lines is None else 1)
    if not top.get("name", _string).strip():
        ctx.fail("name", "must not be empty")

    def section(name, keys):
        return _Map(ctx, name, data.get(name), keys)

    def items(name, parse, *args):
        pairs = _list(ctx, name, data[name]) if top.has(name) else []
        if name == "wind" and len(pairs) > MAX_WIND_SOURCES:
            ctx.fail(name, f"at most {MAX_WIND_SOURCES} wind sources, got {len(pairs)}")
        for k, v in pairs:
            if v is None:
                ctx.fail(k, "expected a mapping, got null")
        return [parse(ctx, k, v, *args) for k, v in pairs]

    t = section("time", ("dt", "substeps", "integrator"))
    time = TimeCfg(dt=t.get("dt", _number, 1 / 24, gt=0), substeps=t.get("substeps", _integer, 1, ge=1),
                   integrator=t.get("integrator", _choice, "stable", options=INTEGRATORS))
    d = section("domain", ("cells", "spacing", "sides", "fixed_layers"))
    domain = DomainCfg(cells=d.get("cells", _cells, (13, 8, 13)), spacing=d.get("spacing", _number, 4.0, gt=0),
                       sides=d.get("sides", _choice, "periodic", options=SIDES),
                       fixed_layers=d.get("fixed_layers", _layers, LAYERS))
    a = section("air", ("model", "reach", "repulsion", "viscosity", "jitter"))
    air = AirCfg(model=a.get("model", _choice, "particles", options=AIR_MODELS),
                 reach=a.get("reach", _number, 2.0, gt=0), repulsion=a.get("repulsion", _number, 2.0, ge=0),
                 viscosity=a.get("viscosity", _number, 0.0, ge=0),
                 jitter=a.get("jitter", _number, 0.3, ge=0))
    camera = None
    if top.has("camera"):
        c, default = section("camera", ("position", "lookat", "fov")), default_camera(domain)
        camera = CameraCfg(c.get("position", _vec3, default.position), c.get("lookat", _vec3, default.lookat),
                           c.get("fov", _number, 45.0, gt=0, lt=180))
    return Scene(name=data["name"], description=top.get("description", _string, ""),
                 seed=top.get("seed", _integer, 0, ge=0), time=time, domain=domain, air=air,
                 snow=_snow(ctx, "snow", data.get("snow"), domain.size), wind=items("wind", _wind),
                 buildings=items("buildings", _building, domain.size), movers=items("movers", _mover),
                 camera=camera, quality=top.get("quality", _choice, None, options=QUALITIES), source=ctx.path)
