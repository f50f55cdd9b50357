"""The scenes' JSON Schema (taichi_snow/scene/json_schema.py, `taichi-snow schema`): a valid Draft
2020-12 schema that every valid scene passes and that refuses, at the right key, what the
validator refuses for a wrong type, an unknown option or key, a short vector or an out-of-range
number."""
import json
import os
import subprocess
import sys

import pytest
from jsonschema import Draft202012Validator

from taichi_snow import data
from taichi_snow.scene import Scene, SceneError, json_schema, schema
from taichi_snow.scene.reader import read

from conftest import ROOT

SCHEMA = json_schema.generate()
VALIDATOR = Draft202012Validator(SCHEMA)

# Dict scenes as the other tests build them (test_checkpoint, test_default_integrator, test_cover,
# test_canvas, test_physics, test_limits): valid scenes, the schema must take them.
TEST_SCENES = [
    {"name": "checkpoint", "seed": 5, "time": {"integrator": "stable"},
     "snow": {"count": 1500, "reaction": 0.2},
     "wind": [{"type": "global", "velocity": [-4, 0, 0], "relax": 1.0, "fraction": 0.2},
              {"type": "local", "sphere": {"center": [26, 14, 26], "radius": 8}, "force": [0, 0, 1.0],
               "gust": {"period": 4.0, "amplitude": 0.5}}],
     "buildings": [{"box": {"min": [24, 0, 16], "max": [28, 20, 36]}}],
     "movers": [{"path": [[2, 10, 6], [50, 14, 6], [50, 14, 46]], "speed": 6.0, "loop": True, "radius": 4.0}]},
    {"name": "closed box", "domain": {"sides": "walls"},
     "snow": {"reaction": 0.5, "initial": "spawn", "spawn": {"min": [20, 12, 20], "max": [32, 20, 32]}}},
    {"name": "calm-cover", "seed": 3, "time": {"dt": 0.1}, "air": {"model": "none", "jitter": 0.0},
     "snow": {"count": 6000, "fall_speed": 2.0, "initial": "spawn"},
     "cover": {"cell": 2.0, "rate": 3.0, "accelerate": 600.0, "erosion": {"threshold": 5.0, "rate": 7e-4}}},
    {"name": "covered", "air": {"model": "none"}, "domain": {"cells": [4, 3, 4], "spacing": 4.0},
     "snow": {"count": 3}, "buildings": [{"box": {"min": [8, 0, 6], "max": [12, 4, 10]}}], "cover": {"cell": 1.0}},
    {"name": "box", "seed": 9, "domain": {"cells": [10, 10, 10], "fixed_layers": []}, "snow": {"count": 0}},
    {"name": "g", "air": {"model": "grid", "cell": 1.0}, "snow": {"reaction": 0, "drag": 0.3}},
    {"name": "nulls", "description": None, "time": None, "wind": None, "camera": {"position": None}},
]


def errors_at(doc):
    """The paths (tuples of keys and indices) of every error the schema finds in doc, those inside
    an anyOf included."""
    out, todo = set(), list(VALIDATOR.iter_errors(doc))
    while todo:
        e = todo.pop()
        out.add(tuple(e.absolute_path))
        todo.extend(e.context)
    return out


def test_the_schema_is_a_valid_draft_2020_12_schema():
    Draft202012Validator.check_schema(SCHEMA)
    assert SCHEMA["$schema"] == "https://json-schema.org/draft/2020-12/schema"


def test_every_key_is_in_it_with_its_type_bounds_default_and_meaning():
    def objects(node):
        if isinstance(node, dict):
            if node.get("type") == "object":
                yield node
            for v in node.values():
                yield from objects(v)
        elif isinstance(node, list):
            for v in node:
                yield from objects(v)

    found = list(objects(SCHEMA))
    assert len(found) == len(schema.SECTIONS)
    assert all(o["additionalProperties"] is False for o in found)
    defs = SCHEMA["$defs"]
    for section, specs in schema.SECTIONS.items():
        props = (SCHEMA if section == "" else defs[section])["properties"]
        assert set(k.name for k in specs) <= set(props), section
        for k in specs:
            assert props[k.name]["description"].startswith(k.meaning), (section, k.name)
    assert set(SCHEMA["properties"]) == set(schema.allowed(""))
    assert SCHEMA["required"] == ["name"] and defs["box"]["required"] == ["min", "max"]
    dt = defs["time"]["properties"]["dt"]
    assert dt["exclusiveMinimum"] == 0 and dt["default"] == pytest.approx(1 / 24) and "Unit: s." in dt["description"]
    frac = defs["wind"]["properties"]["fraction"]
    assert (frac["minimum"], frac["maximum"], frac["default"]) == (0, 1, 0.2)
    assert defs["time"]["properties"]["integrator"]["enum"] == ["paper", "stable", None]
    cells = defs["domain"]["properties"]["cells"]
    assert (cells["minItems"], cells["maxItems"], cells["default"]) == (3, 3, [13, 8, 13])
    assert defs["camera"]["properties"]["fov"]["exclusiveMaximum"] == 180


@pytest.mark.parametrize("name", data.scene_names())
def test_every_shipped_scene_passes(name):
    doc, _ = read(data.scene_path(name))
    assert errors_at(doc) == set()
    assert errors_at(Scene.load(data.scene_path(name)).to_dict()) == set()   # and as the validator gives it back


@pytest.mark.parametrize("doc", TEST_SCENES, ids=[d["name"] for d in TEST_SCENES])
def test_the_dict_scenes_of_the_tests_pass(doc):
    Scene.from_dict(doc)                      # valid, by the validator
    assert errors_at(doc) == set()


BAD = {   # scene -> the path the schema's error names
    "wrong type": ({"snow": {"count": "many"}}, ("snow", "count")),
    "bad enum": ({"time": {"integrator": "rk4"}}, ("time", "integrator")),
    "unknown key": ({"snow": {"colour": "white"}}, ("snow",)),
    "unknown top key": ({"weather": {}}, ()),
    "short vector": ({"camera": {"position": [1, 2]}}, ("camera", "position")),
    "short cells": ({"domain": {"cells": [13, 8]}}, ("domain", "cells")),
    "negative count": ({"snow": {"count": -1}}, ("snow", "count")),
    "zero dt": ({"time": {"dt": 0}}, ("time", "dt")),
    "fraction above 1": ({"wind": [{"type": "global", "force": [1, 0, 0], "fraction": 1.5}]}, ("wind", 0, "fraction")),
    "negative fraction": ({"wind": [{"type": "global", "force": [1, 0, 0], "fraction": -0.1}]},
                          ("wind", 0, "fraction")),
    "bool for a number": ({"cover": {"rate": True}}, ("cover", "rate")),
    "no name": ({"name": None}, ("name",)),
    "empty name": ({"name": "  "}, ("name",)),
    "a layer twice": ({"domain": {"fixed_layers": ["top", "top"]}}, ("domain", "fixed_layers")),
    "one-point path": ({"movers": [{"path": [[1, 1, 1]], "speed": 1}]}, ("movers", 0, "path")),
    "gust without period": ({"wind": [{"type": "global", "force": [1, 0, 0], "gust": {"amplitude": 1}}]},
                            ("wind", 0, "gust")),
}


@pytest.mark.parametrize("change, where", BAD.values(), ids=BAD.keys())
def test_a_bad_scene_fails_at_its_key(change, where):
    doc = {"name": "bad", **change}
    with pytest.raises(SceneError):           # the validator refuses it too: a real mistake
        Scene.from_dict(doc)
    assert where in errors_at(doc)


def test_the_cli_prints_the_generators_schema_as_json():
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    r = subprocess.run([sys.executable, "-m", "taichi_snow", "schema"], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == json.loads(json.dumps(SCHEMA))


def placed(section, name, v):
    """A scene that gives key `name` of `section` the value v, the rest as little as it needs."""
    wind = {"type": "global", "force": [1, 0, 0]}
    where = {"": lambda m: m,
             "erosion": lambda m: {"cover": {"erosion": m}},
             "wind": lambda m: {"wind": [{**wind, **m}]},
             "gust": lambda m: {"wind": [{**wind, "gust": {"period": 1, "amplitude": 1, **m}}]},
             "sphere": lambda m: {"wind": [{**wind, "type": "local", "sphere": {"center": [1, 1, 1], "radius": 1, **m}}]},
             "movers": lambda m: {"movers": [{"path": [[1, 1, 1], [2, 2, 2]], "speed": 1, **m}]},
             "buildings": lambda m: {"buildings": [{"mesh": "house.obj", **m}]}}
    return {"name": "bounds", **where.get(section, lambda m: {section: m})({name: v})}


BOUNDED = [(section, k) for section, specs in schema.SECTIONS.items() for k in specs if k.bounds()]


@pytest.mark.parametrize("section, k", BOUNDED, ids=[f"{s}.{k.name}".strip(".") for s, k in BOUNDED])
def test_every_bound_is_the_validators(section, k):
    """Just past each bound both the validator (at that key) and the schema refuse the value; on an
    inclusive bound, or just inside an exclusive one, the schema takes it."""
    step = 1 if k.kind == "integer" else 0.5
    dotted = {"erosion": "cover.erosion.", "wind": "wind[0].", "gust": "wind[0].gust.", "sphere": "wind[0].sphere.",
              "movers": "movers[0].", "buildings": "buildings[0].", "": ""}.get(section, f"{section}.") + k.name
    for bound, value in k.bounds().items():
        below = bound in ("gt", "ge")
        outside = value if bound in ("gt", "lt") else value - step if below else value + step
        inside = value if bound in ("ge", "le") else value + step if below else value - step
        doc = placed(section, k.name, outside)
        with pytest.raises(SceneError) as e:
            Scene.from_dict(doc)
        assert e.value.key == dotted and "must be" in e.value.reason, str(e.value)
        assert errors_at(doc), (bound, outside)
        assert errors_at(placed(section, k.name, inside)) == set(), (bound, inside)
