"""Validation: a parsed scene mapping -> the same mapping with every default filled in and every
value converted (vectors as float64 arrays), or a SceneError naming the line and the key.

The types, bounds and defaults come from schema.py; the rules that tie keys together (either
`force` or `velocity`, a local wind needs a region) and every check against the domain (boxes,
spawn, mover paths and spheres, wind regions, the camera, the memory a scene needs) are here.
"""
from __future__ import annotations

import difflib
import math
import operator
import re

import numpy as np

from .. import limits, snowfall
from ..cover import budget
from . import schema, solid_files
from .errors import SceneError

_COMPARE = {">": operator.gt, ">=": operator.ge, "<": operator.lt, "<=": operator.le}
# The view must be this far off the up (y) axis: nearer, the image's right and up directions
# come from a vanishing cross product and turn wildly with the smallest change.
CAMERA_MIN_ANGLE_DEG = 1.0
_TOL = 1e-9   # relative slack for points on a face of the domain (float input such as 52.0000001)


class Ctx:
    """Where errors go: the file's path and its {dotted key: line} (None for a dict)."""

    def __init__(self, path, lines):
        self.path, self.lines = path, lines

    def line(self, key):
        """Line of ``key``, else of its nearest written parent; None for dicts."""
        if self.lines is None:
            return None
        while key and key not in self.lines:
            parent = re.sub(r"(\.[^.\[\]]*|\[\d+\])$", "", key)
            key = parent if parent != key else ""     # a top-level key not in the file: the root
        return self.lines.get(key or "<root>")

    def fail(self, key, reason, line=None):
        raise SceneError(self.path, line if line is not None else self.line(key), key, reason)


def show(v) -> str:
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


# ------------------------------------------------------------------ converters, by Key.kind


def _number(ctx, key, v, gt=None, ge=None, lt=None, le=None):
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        ctx.fail(key, f"expected a number, got {show(v)}")
    v = float(v)
    if not math.isfinite(v):
        ctx.fail(key, f"expected a finite number, got {v}")
    for op, bound in ((">", gt), (">=", ge), ("<", lt), ("<=", le)):
        if bound is not None and not _COMPARE[op](v, bound):
            ctx.fail(key, f"must be {op} {bound:g}, got {v:g}")
    return v


def _integer(ctx, key, v, ge=None, le=None):
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
        ctx.fail(key, f"expected an integer, got {show(v)}")
    if ge is not None and v < ge:
        ctx.fail(key, f"must be >= {ge}, got {v}")
    if le is not None and v > le:
        ctx.fail(key, f"must be <= {le}, got {v}")
    return int(v)


def _string(ctx, key, v):
    if not isinstance(v, str):
        ctx.fail(key, f"expected a string, got {show(v)}")
    return v


def _boolean(ctx, key, v):
    if not isinstance(v, (bool, np.bool_)):
        ctx.fail(key, f"expected true or false, got {show(v)}")
    return bool(v)


def _choice(ctx, key, v, options):
    if _string(ctx, key, v) not in options:
        ctx.fail(key, f"unknown value '{v}'" + _hint(v, options))
    return v


def _list(ctx, key, v, n=None, at_least=0, what="items"):
    """Check a list; return its items as (dotted key, value) pairs."""
    if not isinstance(v, (list, tuple, np.ndarray)):
        ctx.fail(key, f"expected a list of {what}, got {show(v)}")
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
        if _choice(ctx, k, x, schema.LAYERS) in layers:
            ctx.fail(k, f"'{x}' is listed twice")
        layers.append(x)
    return tuple(layers)


def _path(ctx, key, v):
    return np.array([_vec3(ctx, k, p) for k, p in _list(ctx, key, v, at_least=2, what="points")])


def _box(ctx, key, v):
    m = section(ctx, key, v, "box")
    for a, axis in enumerate("xyz"):
        if m["min"][a] > m["max"][a]:
            ctx.fail(key, f"min {axis} = {m['min'][a]:g} is greater than max {axis} = {m['max'][a]:g}")
    return m


def _sphere(ctx, key, v):
    return section(ctx, key, v, "sphere")


def _gust(ctx, key, v):
    return section(ctx, key, v, "gust")


def _erosion(ctx, key, v):
    e = section(ctx, key, v, "erosion")
    if e["friction_threshold"] is not None:       # one of the two ways to say the threshold
        if _given(v, "threshold"):
            ctx.fail(f"{key}.friction_threshold", "give either 'threshold' (a speed) or 'friction_threshold' "
                     "(u*t), not both")
        e["threshold"] = None
    return e


_CONVERT = {"number": _number, "integer": _integer, "string": _string, "bool": _boolean, "choice": _choice,
            "vec3": _vec3, "cells": _cells, "layers": _layers, "path": _path, "box": _box, "sphere": _sphere,
            "gust": _gust, "erosion": _erosion}


def convert(ctx, key, spec: schema.Key, v):
    kw = spec.bounds() if spec.kind in ("number", "integer") else {}
    if spec.kind == "choice":
        kw["options"] = spec.options
    return _CONVERT[spec.kind](ctx, key, v, **kw)


def section(ctx, key, value, name, skip=()) -> dict:
    """One mapping checked against schema section ``name``: {key: converted value or default}.
    Keys in ``skip`` are left for the caller (their raw values are kept)."""
    value = {} if value is None else value
    if not isinstance(value, dict):
        ctx.fail(key, f"expected a mapping, got {show(value)}")
    allowed = schema.allowed(name)
    for k in value:
        if k not in allowed:
            ctx.fail(_sub(key, k), f"unknown key '{k}'" + _hint(k, allowed))
    out = {}
    for spec in schema.SECTIONS[name]:
        v = value.get(spec.name)
        if spec.name in skip:
            out[spec.name] = v
        elif v is not None:
            out[spec.name] = convert(ctx, _sub(key, spec.name), spec, v)
        elif spec.required:
            ctx.fail(_sub(key, spec.name), f"missing required key '{spec.name}'")
        else:
            out[spec.name] = spec.default
    return out


def _sub(key, name):
    return f"{key}.{name}" if key else str(name)


def _given(raw, name):
    return isinstance(raw, dict) and raw.get(name) is not None


# ------------------------------------------------------------------ the sections


BOUNDARY_LAYER_KEYS = ("speed", "height", "roughness", "direction")


def _wind(ctx, key, raw):
    w = section(ctx, key, raw, "wind")
    if w["type"] == "boundary_layer":
        return _boundary_layer(ctx, key, raw, w)
    for k in BOUNDARY_LAYER_KEYS:
        if _given(raw, k):
            ctx.fail(f"{key}.{k}", f"'{k}' is only for a boundary_layer wind")
        w[k] = None
    if w["force"] is not None and w["velocity"] is not None:
        ctx.fail(f"{key}.velocity", "give either 'force' or 'velocity', not both")
    if w["force"] is None and w["velocity"] is None:
        ctx.fail(key, "a wind source needs 'force' or 'velocity'")
    if w["type"] == "global":
        for k in ("box", "sphere"):
            if w[k] is not None:
                ctx.fail(f"{key}.{k}", f"'{k}' is only for local wind; global wind acts on the whole domain")
    else:
        if _given(raw, "fraction"):
            ctx.fail(f"{key}.fraction", "'fraction' is only for global wind; local wind acts on all air in its region")
        _one_of(ctx, key, w, "box", "sphere", "local wind needs a region")
    return w


def _boundary_layer(ctx, key, raw, w):
    """The log-law wind: speed required; no force, velocity or region; a horizontal direction."""
    for k in ("force", "velocity", "box", "sphere"):
        if w[k] is not None:
            ctx.fail(f"{key}.{k}", f"'{k}' is not for a boundary_layer wind: it blows with the log law "
                     "at 'speed' along 'direction' everywhere")
    if w["speed"] is None:
        ctx.fail(f"{key}.speed", "a boundary_layer wind needs 'speed' (m/s at 'height')")
    d = np.asarray(w["direction"], float)
    if abs(d[1]) > 0.0 or np.hypot(d[0], d[2]) == 0.0:
        ctx.fail(f"{key}.direction", f"the direction must be horizontal and not zero (y = 0), got [{_v(d)}]")
    w["direction"] = d / np.linalg.norm(d)
    return w


def _boundary_layer_air(ctx, out):
    """C_s > 0 under turbulence: smagorinsky (the mixing length may take 0), and what a
    boundary_layer wind asks of the grid air: periodic sides (the flow rate is held by a body force)
    or open ones (inflow and outflow), and free-slip solids (the walls are rough instead); open
    sides only on the grid and under a boundary_layer wind."""
    layer = [i for i, w in enumerate(out["wind"]) if w["type"] == "boundary_layer"]
    air = out["air"]
    if air["turbulence"] == "smagorinsky" and air["smagorinsky"] == 0:     # (mixing_length may take C_s 0)
        ctx.fail("air.smagorinsky", "the eddy viscosity (turbulence: smagorinsky) needs C_s > 0; "
                 "give turbulence: none for none")
    sides = (out.get("domain") or {}).get("sides")
    if sides == "open" and air["model"] != "grid":
        ctx.fail("domain.sides", f"open sides are built on the grid air (air.model: grid), not on "
                 f"air.model: {air['model']}; give periodic or walls")
    if sides == "open" and not layer:
        ctx.fail("domain.sides", "open sides need a boundary_layer wind: its profile is what flows in")
    if not layer or air["model"] != "grid":
        return
    if sides == "walls":
        ctx.fail("domain.sides", f"wind[{layer[0]}] is a boundary_layer wind: on the grid it needs periodic "
                 "sides (a body force holds its flow rate) or open ones (it flows in and out); walls would stop it")
    if air.get("slip") == "no-slip":
        ctx.fail("air.slip", f"wind[{layer[0]}] is a boundary_layer wind: its walls are rough (the log law's "
                 "stress at the first cell), not no-slip; leave 'slip' free")


def _one_of(ctx, key, m, a, b, needs):
    """Exactly one of the keys a and b of mapping m given: else '<needs>: 'a' or 'b''."""
    if m[a] is not None and m[b] is not None:
        ctx.fail(f"{key}.{b}", f"give either '{a}' or '{b}', not both")
    if m[a] is None and m[b] is None:
        ctx.fail(key, f"{needs}: '{a}' or '{b}'")


def _building(ctx, key, raw):
    b = section(ctx, key, raw, "buildings")
    _one_of(ctx, key, b, "box", "mesh", "a building needs")
    if b["box"] is not None:
        for k in ("position", "scale", "rotate"):
            if b[k] is not None:
                ctx.fail(f"{key}.{k}", f"'{k}' places a mesh; a box is placed by its min and max")
    else:
        b["position"] = np.zeros(3) if b["position"] is None else b["position"]
        b["scale"] = 1.0 if b["scale"] is None else b["scale"]
        b["rotate"] = 0.0 if b["rotate"] is None else b["rotate"]
    return b


def _terrain(ctx, key, raw):
    t = section(ctx, key, raw, "terrain")
    _one_of(ctx, key, t, "heightmap", "mesh", "terrain needs")
    if t["mesh"] is not None and _given(raw, "height"):
        ctx.fail(f"{key}.height", "'height' scales a heightmap; a terrain mesh has its own heights")
    return t


def _items(ctx, data, name, parse):
    pairs = _list(ctx, name, data[name]) if data.get(name) is not None else []
    if name == "wind" and len(pairs) > schema.MAX_WIND_SOURCES:
        ctx.fail(name, f"at most {schema.MAX_WIND_SOURCES} wind sources, got {len(pairs)}")
    if name == "wind":
        layers = [k for k, v in pairs if isinstance(v, dict) and v.get("type") == "boundary_layer"]
        if len(layers) > 1:
            ctx.fail(layers[1], "at most one boundary_layer wind: the surface layer has one profile")
    for k, v in pairs:
        if v is None:
            ctx.fail(k, "expected a mapping, got null")
    return [parse(ctx, k, v) for k, v in pairs]


def check(data, ctx: Ctx) -> dict:
    """The whole scene: {section: {key: value}} with lists for wind, buildings and movers, every
    default filled in (camera None when not given); raises SceneError."""
    if not isinstance(data, dict):
        ctx.fail("<root>", f"expected a mapping at the top level, got {show(data)}")
    if data.get("name") is None and all(k in schema.allowed("") for k in data):
        ctx.fail("name", "missing required key 'name'", line=None if ctx.lines is None else 1)
    out = section(ctx, "", data, "", skip=schema.TOP_SECTIONS)
    if not out["name"].strip():
        ctx.fail("name", "must not be empty")
    for name in ("time", "domain", "air", "watchdog"):
        out[name] = section(ctx, name, data.get(name), name)
    snow = data.get("snow")
    out["snow"] = section(ctx, "snow", snow, "snow")
    if _given(snow, "fall_speed") and _given(snow, "drag"):
        ctx.fail("snow.drag", "give either 'fall_speed' or 'drag', not both")
    if _given(snow, "drag"):
        out["snow"]["fall_speed"] = None
    if _given(snow, "concentration") and _given(snow, "reaction"):
        ctx.fail("snow.reaction", "give either 'concentration' (kg/m^3, shared by the flakes) or 'reaction' "
                 "(alpha_b per flake), not both")
    out["wind"] = _items(ctx, data, "wind", _wind)
    _boundary_layer_air(ctx, out)
    out["buildings"] = _items(ctx, data, "buildings", _building)
    out["movers"] = _items(ctx, data, "movers", lambda c, k, v: section(c, k, v, "movers"))
    out["camera"] = None if data.get("camera") is None else section(ctx, "camera", data["camera"], "camera")
    out["cover"] = None if data.get("cover") is None else section(ctx, "cover", data["cover"], "cover")
    out["terrain"] = None if data.get("terrain") is None else _terrain(ctx, "terrain", data["terrain"])
    against_domain(out, ctx)
    solid_files.check(out, ctx, domain_size(out["domain"]), out["snow"]["spawn"] or default_spawn(out["domain"]))
    sizes(out, ctx)
    if out["cover"] is not None:
        _cover(out, ctx)
    return out


# ------------------------------------------------------------------ checks against the domain


def domain_size(domain) -> np.ndarray:
    return np.array(domain["cells"], dtype=np.float64) * domain["spacing"]


def default_spawn(domain):
    size = domain_size(domain)
    return {"min": np.array([0.0, size[1] - domain["spacing"], 0.0]), "max": size}


def default_camera(size):
    """(position, lookat) of the default camera for a domain of this size."""
    return size * np.array(schema.CAMERA_POSITION), size * np.array(schema.CAMERA_LOOKAT)


def _inside(ctx, key, p, size, axes="xyz"):
    tol = _TOL * max(1.0, float(np.max(size)))
    for a, axis in enumerate("xyz"):
        if axis in axes and not -tol <= p[a] <= size[a] + tol:
            ctx.fail(key, f"{axis} = {p[a]:g} is outside the domain [0, {size[a]:g}]")


def _within(box, other) -> bool:
    return bool(np.all(box["min"] >= other["min"]) and np.all(box["max"] <= other["max"]))


def against_domain(s, ctx):
    """Everything placed in the scene must fit the domain it is placed in."""
    size = domain_size(s["domain"])
    closed = "y" if s["domain"]["sides"] == "periodic" else "xyz"
    for i, b in enumerate(s["buildings"]):
        for end in ("min", "max") if b["box"] is not None else ():
            _inside(ctx, f"buildings[{i}].box.{end}", b["box"][end], size)
    spawn = s["snow"]["spawn"]
    if spawn is not None:
        for end in ("min", "max"):
            _inside(ctx, f"snow.spawn.{end}", spawn[end], size)
    spawn = spawn if spawn is not None else default_spawn(s["domain"])
    for i, b in enumerate(s["buildings"]):
        if b["box"] is not None and _within(spawn, b["box"]):
            ctx.fail("snow.spawn", f"the spawn box lies wholly inside buildings[{i}]: snow would have no room "
                     "to appear")
    for i, m in enumerate(s["movers"]):
        for k, p in enumerate(m["path"]):
            _inside(ctx, f"movers[{i}].path[{k}]", p, size)
        r = m["radius"]
        tol = _TOL * max(1.0, float(np.max(size)))
        for k, p in enumerate(m["path"]):
            for a, axis in enumerate("xyz"):
                if axis in closed and (p[a] - r < -tol or p[a] + r > size[a] + tol):
                    ctx.fail(f"movers[{i}].radius", f"a sphere of radius {r:g} around path[{k}] reaches "
                             f"{axis} = {p[a] - r if p[a] - r < 0 else p[a] + r:g}, outside the domain "
                             f"[0, {size[a]:g}] (the {axis} faces are closed)")
    for i, w in enumerate(s["wind"]):
        if w["box"] is not None:
            lo, hi = w["box"]["min"], w["box"]["max"]
            if not (np.all(lo < size) and np.all(hi > 0)):
                ctx.fail(f"wind[{i}].box", f"the region [{_v(lo)}]-[{_v(hi)}] does not overlap the domain "
                         f"[0, 0, 0]-[{_v(size)}]: the wind would act on nothing")
        if w["sphere"] is not None:
            c, r = w["sphere"]["center"], w["sphere"]["radius"]
            if np.linalg.norm(c - np.clip(c, 0.0, size)) >= r:
                ctx.fail(f"wind[{i}].sphere", f"the sphere around [{_v(c)}] of radius {r:g} does not overlap the "
                         f"domain [0, 0, 0]-[{_v(size)}]: the wind would act on nothing")
    cam = s["camera"]
    if cam is not None:
        position, lookat = default_camera(size)
        cam["position"] = position if cam["position"] is None else cam["position"]
        cam["lookat"] = lookat if cam["lookat"] is None else cam["lookat"]
        view = cam["lookat"] - cam["position"]
        if not np.linalg.norm(view) > 0:
            ctx.fail("camera.lookat", "is the same point as camera.position: the camera looks nowhere")
        off_axis = math.degrees(math.atan2(math.hypot(view[0], view[2]), abs(view[1])))
        if off_axis < CAMERA_MIN_ANGLE_DEG:
            ctx.fail("camera.lookat", f"the view runs along the up (y) axis ({off_axis:.2g} degrees off it; at "
                     f"least {CAMERA_MIN_ANGLE_DEG:g} needed): move position or lookat sideways")


def _cover(s, ctx):
    """The cover's budget must exist: a flake's share of snow splits into enough quanta (cover/budget.py)."""
    spawn = s["snow"]["spawn"] if s["snow"]["spawn"] is not None else default_spawn(s["domain"])
    plan = budget.plan(s["cover"], s["snow"], domain_size(s["domain"]), s["domain"]["spacing"],
                       spawn["min"], spawn["max"], [(b["box"]["min"], b["box"]["max"]) for b in s["buildings"] if b["box"] is not None],
                       s.get("_terrain_heights"))
    if not isinstance(plan, budget.Budget):
        ctx.fail(*plan)


def _v(p) -> str:
    return ", ".join(f"{x:g}" for x in p)


def sizes(s, ctx):
    """The memory the scene would allocate, estimated from its numbers (limits.py), and the
    stated bounds on its counts: before anything is allocated."""
    d, snow, sp = s["domain"], s["snow"], s["domain"]["spacing"]
    extra = sum(limits.box_particles(b["box"]["min"], b["box"]["max"], sp) for b in s["buildings"] if b["box"] is not None)
    extra += s.get("_mesh_particles", 0)
    extra += sum(limits.sphere_particles(m["radius"], sp) for m in s["movers"])
    args = dict(cells=d["cells"], spacing=sp, sides=d["sides"], air_model=s["air"]["model"],
                air_reach=s["air"]["reach"], snow_count=snow["count"], snow_reach=snow["reach"],
                collision_distance=snow["collision_distance"], extra_air=extra, air_cell=s["air"]["cell"],
                reaction=float(snowfall.reacts(snow["reaction"], snow["concentration"])))
    bad = limits.check(limits.estimate(**args), limits.counts(**args))
    if bad is not None:
        ctx.fail(*bad)
