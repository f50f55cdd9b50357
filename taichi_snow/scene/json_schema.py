"""The scenes' JSON Schema (Draft 2020-12), made from schema.py, for editors to complete and check
scene files with (`taichi-snow schema > scene.schema.json`).

Every key of schema.py appears with its type, bounds, options, default and meaning, and every
mapping has `additionalProperties: false`. A key set to `null` counts as omitted (as the validator
reads it), so an optional key also accepts null. What it does not say: the rules that tie keys
together (`force` or `velocity`, `box` or `mesh`, ...) and every check against the domain, the
files and the memory; `taichi-snow check` does those, and it stays the authority.
"""
from __future__ import annotations

from . import schema

DIALECT = "https://json-schema.org/draft/2020-12/schema"
_BOUNDS = {"gt": "exclusiveMinimum", "ge": "minimum", "lt": "exclusiveMaximum", "le": "maximum"}
_MAPPINGS = ("box", "sphere", "gust", "erosion")      # kinds that are a small section of their own
_NUMBER = {"type": "number"}
_VEC3 = {"type": "array", "items": _NUMBER, "minItems": 3, "maxItems": 3}
_ROOT_TEXT = ("A taichi-snow scene (format: the scenes' README). This schema gives every key's type, "
              "bounds, options and default; `taichi-snow check SCENE` is the authority and also checks "
              "what it cannot express: the rules that tie keys together (`force` or `velocity`, `box` or "
              "`mesh`, `fall_speed` or `drag`), everything placed against the domain, the mesh and "
              "heightmap files, and the memory the scene needs.")


def _value(k: schema.Key) -> dict:
    """The JSON Schema of one key's value (without null)."""
    if k.kind in ("number", "integer"):
        out = {"type": k.kind}
        out.update({_BOUNDS[b]: v for b, v in k.bounds().items()})
        return out
    if k.kind == "string":
        return {"type": "string", "pattern": r"\S"} if k.required else {"type": "string"}
    if k.kind == "bool":
        return {"type": "boolean"}
    if k.kind == "choice":
        return {"type": "string", "enum": list(k.options)}
    if k.kind == "vec3":
        return dict(_VEC3)
    if k.kind == "cells":
        return {"type": "array", "items": {"type": "integer", "minimum": 1}, "minItems": 3, "maxItems": 3}
    if k.kind == "layers":
        return {"type": "array", "items": {"enum": list(schema.LAYERS)}, "uniqueItems": True}
    if k.kind == "path":
        return {"type": "array", "items": dict(_VEC3), "minItems": 2}
    if k.kind in _MAPPINGS:
        return {"$ref": f"#/$defs/{k.kind}"}
    raise ValueError(f"no JSON Schema for kind {k.kind!r} of key {k.name!r}")


def _nullable(value: dict) -> dict:
    """`value` or null (an optional key set to null counts as omitted)."""
    if "$ref" in value:
        return {"anyOf": [value, {"type": "null"}]}
    out = dict(value, type=[value["type"], "null"])
    if "enum" in out:
        out["enum"] = out["enum"] + [None]
    return out


def _default(v):
    return list(v) if isinstance(v, tuple) else v


def _text(k: schema.Key) -> str:
    parts = [k.meaning]
    if k.unit:
        parts.append(f"Unit: {k.unit}.")
    if k.note:
        parts.append(f"Also: {k.note}.")
    if k.shown is not None and k.default is None:
        parts.append(f"Default: {k.shown.strip('`')}.")
    return " ".join(parts)


def key(k: schema.Key) -> dict:
    """The JSON Schema of one key: its value's, its default and its meaning."""
    out = _value(k) if k.required else _nullable(_value(k))
    if not k.required and k.default is not None:
        out["default"] = _default(k.default)
    out["description"] = _text(k)
    return out


def mapping(section: str, extra: dict | None = None) -> dict:
    """An object of a schema section's keys (plus `extra` properties), no other key allowed."""
    props = {k.name: key(k) for k in schema.SECTIONS[section]}
    props.update(extra or {})
    out = {"type": "object", "properties": props, "additionalProperties": False}
    required = [k.name for k in schema.SECTIONS[section] if k.required]
    if required:
        out["required"] = required
    return out


def _top(name: str) -> dict:
    """A top-level section: a mapping, or (wind, buildings, movers) a list of them; null = omitted."""
    ref = {"$ref": f"#/$defs/{name}"}
    if name in schema.LISTS:
        out = {"type": ["array", "null"], "items": ref}
        if name == "wind":
            out["maxItems"] = schema.MAX_WIND_SOURCES
        return out
    return {"anyOf": [ref, {"type": "null"}]}


def generate() -> dict:
    """The whole JSON Schema, as a dict ready for json.dumps."""
    sections = {name: mapping(name) for name in schema.SECTIONS if name}
    root = mapping("", {name: _top(name) for name in schema.TOP_SECTIONS})
    return {"$schema": DIALECT, "title": "taichi-snow scene", "description": _ROOT_TEXT, **root,
            "$defs": sections}
