"""Scene files: loading, defaults, one-line errors with file/line/key, from_dict, replace."""
from pathlib import Path

import numpy as np
import pytest
import yaml

from taichi_snow.scene import (Box, CameraCfg, Scene, SceneError, Sphere, default_camera)

FULL = """\
name: building
description: Global wind to the left around a 5x1x5 block (seed 3.2.4)
seed: 7
time:   {dt: 0.0417, substeps: 2, integrator: paper}
domain: {cells: [13, 8, 13], spacing: 4.0, sides: walls, fixed_layers: [bottom]}
air:    {model: particles, reach: 2.0, repulsion: 0.5, jitter: 0.3}
snow:   {count: 1000, reach: 1.0, fall_speed: 1.5, reaction: 0.05, collision_distance: 1.5,
         spawn: {min: [0, 28, 0], max: [52, 32, 52]}, initial: spawn}
wind:
  - {type: global, velocity: [-5, 0, 0], relax: 2.0, fraction: 0.3}
  - {type: local, box: {min: [16, 4, 16], max: [32, 16, 32]}, force: [0, 0, 3.0], gust: {period: 6.0, amplitude: 0.5}}
  - {type: local, sphere: {center: [26, 10, 26], radius: 8}, force: [1, 0, 0]}
buildings:
  - {box: {min: [24, 0, 16], max: [28, 20, 36]}}
movers:
  - {path: [[4, 12, 8], [48, 12, 8], [48, 12, 40]], speed: 8.0, loop: false, radius: 2.5}   # walls: inside
camera: {position: [80, 40, 110], lookat: [26, 12, 26], fov: 50}
"""


def write(tmp_path, text, name="scene.yaml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_full_scene_values(tmp_path):
    path = write(tmp_path, FULL)
    s = Scene.load(path)
    assert (s.name, s.seed, s.source) == ("building", 7, str(path))
    assert s.description.startswith("Global wind")
    assert (s.time.dt, s.time.substeps, s.time.integrator) == (0.0417, 2, "paper")
    assert s.domain.cells == (13, 8, 13) and s.domain.sides == "walls"
    assert s.domain.fixed_layers == ("bottom",)
    np.testing.assert_array_equal(s.domain.size, [52, 32, 52])
    assert (s.air.model, s.air.reach, s.air.repulsion, s.air.jitter) == ("particles", 2.0, 0.5, 0.3)
    assert (s.snow.count, s.snow.fall_speed, s.snow.drag, s.snow.collision_distance) == (1000, 1.5, None, 1.5)
    assert s.snow.initial == "spawn" and s.snow.spawn == Box([0, 28, 0], [52, 32, 52])
    g, box, ball = s.wind
    assert g.type == "global" and g.force is None and g.relax == 2.0 and g.fraction == 0.3
    np.testing.assert_array_equal(g.velocity, [-5, 0, 0])
    assert g.region is None and g.gust is None
    assert box.region == Box([16, 4, 16], [32, 16, 32]) and box.gust.period == 6.0 and box.gust.amplitude == 0.5
    assert isinstance(ball.region, Sphere) and ball.region.radius == 8.0
    np.testing.assert_array_equal(ball.region.center, [26, 10, 26])
    assert s.buildings[0].box == Box([24, 0, 16], [28, 20, 36])
    m = s.movers[0]
    assert m.path.shape == (3, 3) and m.path.dtype == np.float64
    assert (m.speed, m.loop, m.radius) == (8.0, False, 2.5)
    assert s.camera == CameraCfg([80, 40, 110], [26, 12, 26], 50.0)
    for v in (s.snow.spawn.min, g.velocity, s.camera.position, ball.region.center):
        assert v.shape == (3,) and v.dtype == np.float64


def test_minimal_scene_defaults(tmp_path):
    s = Scene.load(write(tmp_path, "name: plain\n"))
    assert (s.description, s.seed, s.camera, s.wind, s.buildings, s.movers) == ("", 0, None, [], [], [])
    assert (s.time.dt, s.time.substeps, s.time.integrator) == (1 / 24, 1, "stable")
    assert (s.domain.cells, s.domain.spacing, s.domain.sides) == ((13, 8, 13), 4.0, "periodic")
    assert s.domain.fixed_layers == ("bottom", "top")
    np.testing.assert_array_equal(s.domain.size, [52, 32, 52])
    assert (s.air.model, s.air.reach, s.air.repulsion, s.air.jitter) == ("particles", 2.0, 2.0, 0.3)
    assert (s.snow.count, s.snow.reach, s.snow.fall_speed, s.snow.drag) == (1000, 1.0, 1.0, None)
    assert (s.snow.reaction, s.snow.concentration, s.snow.initial) == (None, None, "column")
    from taichi_snow import snowfall    # the reaction: 2 cm/h of 100 kg/m^3 snow at 1 m/s, over 52 x 52 x 30 m
    assert snowfall.alpha_b(s) == pytest.approx(100 * 0.02 / 3600 * 52 * 52 * 30 / (1000 * 1.25 * 4.0 ** 3))
    assert s.snow.collision_distance == 2.0  # half the spacing
    assert s.snow.spawn == Box([0, 28, 0], [52, 32, 52])  # the top layer
    assert Scene(name="plain") == s.replace(source="<dict>")


def test_partial_sections_and_nulls(tmp_path):
    text = ("name: p\ndomain: {cells: [10, 5, 6], spacing: 2, fixed_layers: []}\n"
            "snow: {drag: 0.7, count: 0, collision_distance: null}\nair: {model: none}\ntime:\ncamera: {fov: 30}\n")
    s = Scene.load(write(tmp_path, text))
    assert s.domain.fixed_layers == () and s.time.dt == 1 / 24 and s.air.model == "none"
    assert (s.snow.drag, s.snow.fall_speed, s.snow.count, s.snow.collision_distance) == (0.7, None, 0, 1.0)
    assert s.snow.spawn == Box([0, 8, 0], [20, 10, 12])
    assert Scene.load(write(tmp_path, "name: e\ntime: {dt: 1e-3}\n")).time.dt == 0.001  # YAML 1.1 reads a string
    cam = default_camera(s.domain)
    assert s.camera == CameraCfg(cam.position, cam.lookat, 30.0)


BAD = [
    # unknown keys, at every level
    ("name: t\nsnwo: {}\n", 2, "snwo", "unknown key 'snwo' (did you mean 'snow'?)"),
    ("name: t\nsnow:\n  count: 5\n  fal_speed: 2\n", 4, "snow.fal_speed",
     "unknown key 'fal_speed' (did you mean 'fall_speed'?)"),
    ("name: t\nwind:\n  - type: global\n    force: [1, 0, 0]\n    strength: 3\n", 5, "wind[0].strength", "unknown key"),
    ("name: t\nsnow:\n  spawn: {min: [0, 0, 0], max: [1, 1, 1], mid: 3}\n", 3, "snow.spawn.mid", "unknown key 'mid'"),
    ("name: t\nsnow: {count: 1}\nsnow: {count: 2}\n", 3, "snow", "duplicate key 'snow' (first given on line 2)"),
    # wrong types
    ("name: t\ntime:\n  dt: abc\n", 3, "time.dt", "expected a number, got 'abc'"),
    ("name: t\nair: {reach: true}\n", 2, "air.reach", "expected a number, got true"),
    ("name: t\nsnow: {count: 10.5}\n", 2, "snow.count", "expected an integer, got 10.5"),
    ("name: t\nseed: '3'\n", 2, "seed", "expected an integer, got '3'"),
    ("name: 12\n", 1, "name", "expected a string, got 12"),
    ("name: t\nmovers:\n  - {path: [[0, 0, 0], [1, 1, 1]], speed: 1, loop: 3}\n", 3, "movers[0].loop",
     "expected true or false, got 3"),
    ("name: t\ntime: 3\n", 2, "time", "expected a mapping, got 3"),
    ("name: t\nwind: {type: global, force: [1, 0, 0]}\n", 2, "wind", "expected a list of items, got a mapping"),
    ("name: t\ndomain: {sides: perodic}\n", 2, "domain.sides", "unknown value 'perodic' (did you mean 'periodic'?)"),
    ("name: t\ntime: {integrator: rk4}\n", 2, "time.integrator", "expected one of: paper"),
    ("name: t\ndomain: {fixed_layers: [bottom, side]}\n", 2, "domain.fixed_layers[1]", "unknown value 'side'"),
    # vectors
    ("name: t\ncamera: {position: [1, 2], lookat: [0, 0, 0]}\n", 2, "camera.position", "expected 3 numbers, got 2"),
    ("name: t\nwind:\n  - type: global\n    force:\n      - 1\n      - x\n      - 0\n", 6, "wind[0].force[1]",
     "expected a number, got 'x'"),
    ("name: t\ndomain: {cells: [13, 8]}\n", 2, "domain.cells", "expected 3 integers, got 2"),
    # ranges
    ("name: t\nsnow:\n  count: -1\n", 3, "snow.count", "must be >= 0, got -1"),
    ("name: t\ndomain:\n  cells: [13, 0, 13]\n", 3, "domain.cells[1]", "must be >= 1, got 0"),
    ("name: t\ntime: {substeps: 0}\n", 2, "time.substeps", "must be >= 1, got 0"),
    ("name: t\ntime: {dt: 0}\n", 2, "time.dt", "must be > 0, got 0"),
    ("name: t\ndomain: {spacing: -4}\n", 2, "domain.spacing", "must be > 0, got -4"),
    ("name: t\nair: {reach: -1}\n", 2, "air.reach", "must be > 0"),
    ("name: t\nsnow: {reach: 0}\n", 2, "snow.reach", "must be > 0"),
    ("name: t\nseed: -1\n", 2, "seed", "must be >= 0"),
    ("name: t\nair: {repulsion: .nan}\n", 2, "air.repulsion", "expected a finite number"),
    ("name: t\nwind:\n  - {type: global, force: [1, 0, 0], fraction: 1.5}\n", 3, "wind[0].fraction",
     "must be <= 1, got 1.5"),
    ("name: t\nwind:\n  - {type: local, sphere: {center: [1, 1, 1], radius: 0}, force: [1, 0, 0]}\n", 3,
     "wind[0].sphere.radius", "must be > 0"),
    ("name: t\nmovers:\n  - {path: [[0, 0, 0], [1, 1, 1]], speed: 0}\n", 3, "movers[0].speed", "must be > 0"),
    ("name: t\ncamera: {position: [1, 1, 1], lookat: [0, 0, 0], fov: 180}\n", 2, "camera.fov", "must be < 180"),
    # wind source structure
    ("name: t\nwind:\n  - {force: [1, 0, 0]}\n", 3, "wind[0].type", "missing required key 'type'"),
    ("name: t\nwind:\n  - {type: breeze, force: [1, 0, 0]}\n", 3, "wind[0].type", "unknown value 'breeze'"),
    ("name: t\nwind:\n  - {type: global, force: [1, 0, 0], velocity: [1, 0, 0]}\n", 3, "wind[0].velocity",
     "either 'force' or 'velocity'"),
    ("name: t\nwind:\n  - {type: global}\n", 3, "wind[0]", "needs 'force' or 'velocity'"),
    ("name: t\nwind:\n  - type: local\n    force: [1, 0, 0]\n    fraction: 0.5\n"
     "    box: {min: [0, 0, 0], max: [1, 1, 1]}\n", 5, "wind[0].fraction", "only for global wind"),
    ("name: t\nwind:\n  - {type: global, force: [1, 0, 0], box: {min: [0, 0, 0], max: [1, 1, 1]}}\n", 3,
     "wind[0].box", "only for local wind"),
    ("name: t\nwind:\n  - {type: global, force: [1, 0, 0]}\n  - {type: local, force: [1, 0, 0]}\n", 4, "wind[1]",
     "needs a region"),
    ("name: t\nwind:\n  - type: local\n    velocity: [1, 0, 0]\n    box: {min: [0, 0, 0], max: [1, 1, 1]}\n"
     "    sphere: {center: [0, 0, 0], radius: 1}\n", 6, "wind[0].sphere", "either 'box' or 'sphere'"),
    ("name: t\nwind:\n  - type: global\n    force: [1, 0, 0]\n    gust:\n      amplitude: 0.5\n", 5,
     "wind[0].gust.period", "missing required key 'period'"),
    ("name: t\nwind:\n  - {type: global, velocity: [1, 0, 0], relax: 0}\n", 3, "wind[0].relax", "must be > 0"),
    ("name: t\nsnow: {fall_speed: 1.0, drag: 0.3}\n", 2, "snow.drag", "not both"),
    # boxes and domain
    ("name: t\nbuildings:\n  - box:\n      min: [30, 0, 0]\n      max: [20, 10, 10]\n", 3, "buildings[0].box",
     "min x = 30 is greater than max x = 20"),
    ("name: t\nbuildings:\n  - box:\n      min: [0, 0, 0]\n      max: [10, 40, 10]\n", 5, "buildings[0].box.max",
     "y = 40 is outside the domain [0, 32]"),
    ("name: t\nsnow:\n  spawn:\n    min: [-1, 28, 0]\n    max: [52, 32, 52]\n", 4, "snow.spawn.min",
     "x = -1 is outside the domain"),
    ("name: t\nbuildings:\n  - {}\n", 3, "buildings[0]", "a building needs: 'box' or 'mesh'"),
    ("name: t\nbuildings:\n  -\n", 3, "buildings[0]", "expected a mapping, got null"),
    ("name: t\nsnow:\n  spawn: {min: [0, 0, 0]}\n", 3, "snow.spawn.max", "missing required key 'max'"),
    # mover paths
    ("name: t\nmovers:\n  - speed: 2\n    path: [[0, 12, 8]]\n", 4, "movers[0].path", "at least 2 points, got 1"),
    ("name: t\nmovers:\n  - {speed: 2}\n", 3, "movers[0].path", "missing required key 'path'"),
    ("name: t\nmovers:\n  - path:\n      - [0, 1, 2]\n      - [0, 1]\n    speed: 1\n", 5, "movers[0].path[1]",
     "expected 3 numbers, got 2"),
    # the file as a whole
    ("name: t\nsnow: {count: 3\ntime: {}\n", 2, "<file>", "'{' opened here is not closed"),
    ("name: t\n  bad indent: [\n", 2, "<file>", "not valid YAML"),
    ("name: t\nseed: 1\x07\n", 2, "<file>", "not valid YAML"),
    ("- a\n- b\n", 1, "<root>", "expected a mapping at the top level, got a list"),
    ("just a string\n", 1, "<root>", "expected a mapping"),
    ("", 1, "<root>", "empty"),
    ("# a scene\nseed: 3\n", 1, "name", "missing required key 'name'"),
    ("name: '  '\n", 1, "name", "must not be empty"),
    ("name: t\n1: 2\n", 2, "<root>", "keys must be strings"),
    ("name: t\nd: &a [1, *a]\n", 2, "d[1]", "alias refers to a node that contains it"),
    ("name: t\ntime: !!python/object:os.system {}\n", 2, "time", "unsupported tag"),
    ("name: t\ntime: {dt: !!python/name:os.system ''}\n", 2, "<file>", "could not determine a constructor"),
]


@pytest.mark.parametrize("text, line, key, reason", BAD, ids=[f"{b[2]}-{i}" for i, b in enumerate(BAD)])
def test_malformed_scene(tmp_path, text, line, key, reason):
    path = write(tmp_path, text)
    with pytest.raises(SceneError) as info:
        Scene.load(path)
    err = info.value
    msg = str(err)
    assert (err.path, err.line, err.key) == (str(path), line, key), msg
    assert msg.startswith(f"{path}:{line}: {key}: "), msg
    assert reason in err.reason and msg.endswith(err.reason), msg
    assert "\n" not in msg and "\r" not in msg


def test_missing_and_unreadable_files(tmp_path):
    missing = tmp_path / "nope.yaml"
    with pytest.raises(SceneError) as info:
        Scene.load(missing)
    assert (info.value.line, info.value.key) == (None, "<file>")
    assert str(info.value) == f"{missing}: <file>: no such file"
    binary = tmp_path / "bin.yaml"
    binary.write_bytes(b"name: \xff\xfe\n")
    with pytest.raises(SceneError) as info:
        Scene.load(binary)
    assert (info.value.line, info.value.key) == (None, "<file>") and "UTF-8" in str(info.value)


def test_yaml_error_message_is_one_line(tmp_path):
    path = write(tmp_path, "name: t\ndescription: \"unterminated\n\n")
    with pytest.raises(SceneError) as info:
        Scene.load(path)
    assert info.value.key == "<file>" and "\n" not in str(info.value)
    err = SceneError("f.yaml", 3, "a.b", "two\nlines")
    assert str(err) == "f.yaml:3: a.b: two lines" and err.reason == "two\nlines"
    assert str(SceneError("<dict>", None, "k", "r")) == "<dict>: k: r"


def test_from_dict_matches_load(tmp_path):
    path = write(tmp_path, FULL)
    assert Scene.from_dict(yaml.safe_load(FULL), source=str(path)) == Scene.load(path)
    s = Scene.from_dict({"name": "d", "snow": {"count": np.int64(5), "spawn": {"min": np.zeros(3), "max": [4, 4, 4]}}})
    assert s.source == "<dict>" and s.snow.count == 5 and s.snow.spawn == Box([0, 0, 0], [4, 4, 4])


@pytest.mark.parametrize("data, key", [
    ({"name": "d", "snow": {"count": -3}}, "snow.count"),
    ({"name": "d", "wind": [{"type": "global", "force": [1, 0]}]}, "wind[0].force"),
    ({"name": "d", "movers": [{"path": [[0, 0, 0]], "speed": 1}]}, "movers[0].path"),
    ({"seed": 1}, "name"),
    (["name"], "<root>"),
])
def test_from_dict_errors_have_no_line(data, key):
    with pytest.raises(SceneError) as info:
        Scene.from_dict(data)
    assert (info.value.path, info.value.line, info.value.key) == ("<dict>", None, key)
    assert str(info.value).startswith(f"<dict>: {key}: ")


def test_replace_is_a_deep_copy(tmp_path):
    s = Scene.load(write(tmp_path, FULL))
    before = Scene.load(write(tmp_path, FULL))
    r = s.replace(**{"snow.count": 10, "time.dt": 0.01, "wind[1].force": [0, 0, 1], "movers.0.speed": 2.0})
    assert (r.snow.count, r.time.dt, r.movers[0].speed) == (10, 0.01, 2.0)
    assert isinstance(r.wind[1].force, np.ndarray) and r.wind[1].force.dtype == np.float64
    np.testing.assert_array_equal(r.wind[1].force, [0, 0, 1])
    r.wind[0].velocity[0] = 99.0
    r.buildings.append(r.buildings[0])
    assert s == before and s != r
    assert r.snow.collision_distance == 1.5  # given in the file, so kept
    with pytest.raises(AttributeError):
        s.replace(**{"snow.colour": 1})
    with pytest.raises(AttributeError):
        s.replace(**{"nonsense": 1})
    with pytest.raises((KeyError, IndexError)):
        s.replace(**{"wind[7].relax": 1.0})
    assert s == before


def test_replace_rederives_domain_defaults():
    s = Scene.from_dict({"name": "d"})
    r = s.replace(**{"domain.spacing": 2.0, "domain.cells": [10, 5, 10]})
    assert r.domain.cells == (10, 5, 10) and r.snow.collision_distance == 1.0
    assert r.snow.spawn == Box([0, 8, 0], [20, 10, 20])
    kept = s.replace(**{"domain.spacing": 2.0, "snow.spawn.max": [52, 32, 40]})
    assert kept.snow.spawn == Box([0, 28, 0], [52, 32, 40]) and kept.snow.collision_distance == 1.0


def test_box_and_sphere_contains():
    b = Box([0, 0, 0], [1, 2, 3])
    assert b.contains([1, 2, 3]) and not b.contains([1.1, 0, 0])
    assert list(b.contains(np.array([[0.5, 1, 1], [2, 2, 2]]))) == [True, False]
    assert Sphere([0, 0, 0], 1.0).contains([0.6, 0.6, 0.0]) and not Sphere([0, 0, 0], 1.0).contains([1, 1, 0])


SCENES = sorted((Path(__file__).resolve().parents[1] / "scenes").glob("*.yaml"))


@pytest.mark.parametrize("path", SCENES, ids=[p.name for p in SCENES])
def test_shipped_scenes_load(path):
    s = Scene.load(path)
    assert s.name and s.snow.spawn is not None


def test_default_integrator_is_stable_and_no_shipped_scene_pins_paper():
    assert Scene.from_dict({"name": "d"}).time.integrator == "stable"
    for path in SCENES:
        assert Scene.load(path).time.integrator == "stable", path.name


# ---------------------------------------------------------------- YAML syntax errors, at their line

SYNTAX = [
    # (text, the line where the problem is)
    ("name: t\nsnow: {count: 3\ntime: {}\n", 2),                              # unclosed brace
    ("name: t\nsnow: {count: 3\n", 2),                                        # unclosed at the end of the file
    ("name: t\ndomain: {cells: [13, 8, 13\n        spacing: 4}\n", 2),         # unclosed bracket
    ("name: t\nsnow: {count: 3,\n       reach: 1.0\n       fall_speed: 2}\nseed: 1\n", 3),   # a missing comma
    ("name: t\nwind:\n  - {type: global, force: [1, 0, 0]\n  - {type: local}\n", 3),          # unclosed in a list
    ("name: t\nsnow:\n  count: 3\n    reach: 2\ntime: {}\n", 4),              # indented too far
    ("name: t\nsnow:\n    count: 3\n  reach: 2\ntime: {}\n", 4),              # indented back too little
    ("name: t\nsnow:\n\tcount: 3\n", 3),                                      # a tab
    ("name: t\nseed: 1\nsnow:\n  count: 3\n\treach: 2\n", 5),                  # a tab, later
    ("name: t\nsnow\ntime: {}\n", 2),                                          # a key without ':'
    ("name: t\ndescription: \"never closed\nseed: 3\ntime: {}\n", 2),         # an unclosed quote
    ("name: t\nseed: 1\n- a\n", 3),                                            # a list item in a mapping
]


@pytest.mark.parametrize("text, line", SYNTAX, ids=[str(i) for i in range(len(SYNTAX))])
def test_yaml_syntax_error_reported_at_its_line(tmp_path, text, line):
    path = write(tmp_path, text)
    with pytest.raises(SceneError) as info:
        Scene.load(path)
    assert (info.value.key, info.value.line) == ("<file>", line), str(info.value)
    assert str(info.value).startswith(f"{path}:{line}: <file>: not valid YAML: ")
    assert "\n" not in str(info.value)


# ---------------------------------------------------------------- checked against the domain at load

DOMAIN = [
    # mover paths: every point inside the domain [0, 52] x [0, 32] x [0, 52]
    ("movers:\n  - speed: 2\n    path:\n      - [0, 12, 8]\n      - [26, 40, 8]\n", 6, "movers[0].path[1]",
     "y = 40 is outside the domain [0, 32]"),
    ("movers:\n  - {path: [[-4, 12, 8], [52, 12, 8]], speed: 2}\n", 3, "movers[0].path[0]",
     "x = -4 is outside the domain [0, 52]"),
    # mover spheres: y is always closed
    ("movers:\n  - path: [[0, 12, 8], [52, 30, 8]]\n    speed: 2\n    radius: 4\n", 5, "movers[0].radius",
     "reaches y = 34, outside the domain [0, 32] (the y faces are closed)"),
    # with walls x and z are closed too
    ("domain: {sides: walls}\nmovers:\n  - path: [[2, 12, 8], [50, 12, 8]]\n    speed: 2\n    radius: 3\n", 6,
     "movers[0].radius", "reaches x = -1, outside the domain [0, 52] (the x faces are closed)"),
    # buildings and spawn (the spawn box must leave room for snow)
    ("buildings:\n  - {box: {min: [0, 0, 0], max: [60, 8, 52]}}\n", 3, "buildings[0].box.max", "x = 60 is outside"),
    ("snow:\n  spawn: {min: [25, 2, 20], max: [27, 18, 30]}\n"
     "buildings:\n  - {box: {min: [24, 0, 16], max: [28, 20, 36]}}\n",
     3, "snow.spawn", "wholly inside buildings[0]"),
    ("buildings:\n  - {box: {min: [0, 24, 0], max: [52, 32, 52]}}\n", 1, "snow.spawn", "wholly inside buildings[0]"),
    # local wind regions must overlap the domain
    ("wind:\n  - type: local\n    velocity: [1, 0, 0]\n    box: {min: [60, 0, 0], max: [70, 10, 10]}\n", 5,
     "wind[0].box", "does not overlap the domain"),
    ("wind:\n  - {type: local, force: [1, 0, 0], box: {min: [0, 32, 0], max: [52, 40, 52]}}\n", 3, "wind[0].box",
     "does not overlap the domain"),
    ("wind:\n  - type: local\n    force: [1, 0, 0]\n    sphere: {center: [-10, 10, 10], radius: 9.9}\n", 5,
     "wind[0].sphere", "does not overlap the domain"),
    # the camera: finite (checked as every number), somewhere to look, not along the up axis
    ("camera: {position: [26, 12, 26], lookat: [26, 12, 26]}\n", 2, "camera.lookat", "same point as camera.position"),
    ("camera: {position: [26, 60, 26], lookat: [26, 12, 26]}\n", 2, "camera.lookat", "runs along the up (y) axis"),
    ("camera:\n  position: [26.5, -40, 26]\n  lookat: [26, 12, 26]\n", 4, "camera.lookat", "along the up (y) axis"),
    ("camera: {position: [26, .inf, 26]}\n", 2, "camera.position[1]", "expected a finite number"),
    ("camera: {lookat: [80, 40, 110]}\n", 2, "camera.lookat", "same point as camera.position"),  # the default position
]


@pytest.mark.parametrize("text, line, key, reason", DOMAIN, ids=[f"{d[2]}-{i}" for i, d in enumerate(DOMAIN)])
def test_checked_against_the_domain(tmp_path, text, line, key, reason):
    path = write(tmp_path, "name: t\n" + text)
    with pytest.raises(SceneError) as info:
        Scene.load(path)
    err = info.value
    assert (err.line, err.key) == (line, key), str(err)
    assert reason in err.reason, str(err)
    assert str(err) == f"{path}:{line}: {key}: {err.reason}"


@pytest.mark.parametrize("text", [
    "movers:\n  - {path: [[0, 12, 26], [52, 12, 26]], speed: 8, radius: 4}\n",       # spans periodic x face to face
    "movers:\n  - {path: [[0, 4, 0], [52, 28, 52]], speed: 8, radius: 4}\n",        # the sphere fits on y
    "domain: {sides: walls}\nmovers:\n  - {path: [[4, 4, 4], [48, 28, 48]], speed: 2, radius: 4}\n",
    "wind:\n  - {type: local, force: [1, 0, 0], box: {min: [-10, -10, -10], max: [0.5, 100, 100]}}\n",  # overlaps
    "wind:\n  - {type: local, force: [1, 0, 0], sphere: {center: [-5, 10, 10], radius: 5.5}}\n",
    "snow: {spawn: {min: [20, 2, 20], max: [27, 18, 30]}}\n"
    "buildings:\n  - {box: {min: [24, 0, 16], max: [28, 20, 36]}}\n",           # spawn partly inside
    "buildings:\n  - {box: {min: [0, 0, 0], max: [52, 8, 52]}}\n",                   # over the whole floor
    "camera: {position: [26, 60, 27], lookat: [26, 12, 26]}\n",                     # steep but not vertical
])
def test_extreme_but_legal_placements_load(tmp_path, text):
    Scene.load(write(tmp_path, "name: t\n" + text))


def test_extremes_matrix_scenes_stay_valid():
    """The extreme-but-legal scenes of tests/test_extremes.py load; the one reason allowed to refuse
    one is a spawn box with no room for snow (wholly inside a building)."""
    cases = __import__("tests.test_extremes", fromlist=["CASES"]).CASES
    for name, (spec, _steps, _special) in cases.items():
        try:
            Scene.from_dict(spec)
        except SceneError as e:
            assert e.key == "snow.spawn" and "wholly inside buildings" in e.reason, (name, str(e))


# ---------------------------------------------------------------- the watchdog section and to_dict


def test_watchdog_max_speed(tmp_path):
    assert Scene.from_dict({"name": "d"}).watchdog.max_speed is None
    s = Scene.load(write(tmp_path, "name: w\nwatchdog: {max_speed: 60}\n"))
    assert s.watchdog.max_speed == 60.0
    for text, reason in (("watchdog: {max_speed: 0}\n", "must be > 0"), ("watchdog: {max_sped: 3}\n", "did you mean"),
                         ("watchdog: 3\n", "expected a mapping")):
        with pytest.raises(SceneError, match=reason):
            Scene.load(write(tmp_path, "name: w\n" + text))


def _plain(v):
    """True if v is made only of dicts, lists, str, int, float, bool and None."""
    if isinstance(v, dict):
        return all(isinstance(k, str) and _plain(x) for k, x in v.items())
    if isinstance(v, list):
        return all(_plain(x) for x in v)
    return v is None or type(v) in (str, int, float, bool)


@pytest.mark.parametrize("path", SCENES + ["FULL"], ids=[p.name for p in SCENES] + ["FULL"])
def test_to_dict_round_trips(tmp_path, path):
    s = Scene.load(write(tmp_path, FULL) if path == "FULL" else path)
    d = s.to_dict()
    assert _plain(d)
    again = Scene.from_dict(d)
    assert again == s and again.to_dict() == d
    assert Scene.load(write(tmp_path, yaml.safe_dump(d), "again.yaml")) == s    # and through a file
    # it is a copy: changing it leaves the scene alone
    d["snow"]["count"] = 7
    assert s.snow.count != 7


def test_to_dict_leaves_derived_fields_to_be_derived_again():
    s = Scene.from_dict({"name": "d", "snow": {"drag": 0.5}, "watchdog": {"max_speed": 30},
                         "wind": [{"type": "local", "sphere": {"center": [1, 2, 3], "radius": 4}, "force": [1, 0, 0]}]})
    d = s.to_dict()
    assert "spawn" not in d["snow"] and "collision_distance" not in d["snow"] and "fall_speed" not in d["snow"]
    assert d["snow"]["drag"] == 0.5 and d["watchdog"] == {"max_speed": 30.0}
    assert d["wind"][0]["sphere"] == {"center": [1.0, 2.0, 3.0], "radius": 4.0} and "fraction" not in d["wind"][0]
    r = Scene.from_dict(d).replace(**{"domain.spacing": 2.0})
    assert r.snow.collision_distance == 1.0 and r.snow.spawn == Box([0, 14, 0], [26, 16, 26])
    assert Scene.from_dict(d) == s


def test_to_dict_is_plain_after_replace_with_numpy_values():
    s = Scene.from_dict({"name": "d"}).replace(**{"snow.count": np.int64(5), "time.dt": np.float32(0.5),
                                                 "seed": np.uint32(3)})
    d = s.to_dict()
    assert _plain(d) and (d["snow"]["count"], d["time"]["dt"], d["seed"]) == (5, 0.5, 3)
    assert Scene.from_dict(d) == s


def test_equality_ignores_where_a_scene_came_from(tmp_path):
    path = write(tmp_path, FULL)
    a, b = Scene.load(path), Scene.from_dict(yaml.safe_load(FULL))
    assert a.source == str(path) and b.source == "<dict>" and a == b
    assert a != b.replace(seed=8)


def test_every_name_imported_today_still_imports():
    import taichi_snow.scene as pkg
    for name in ("Scene", "SceneError", "Box", "Sphere", "TimeCfg", "DomainCfg", "AirCfg", "SnowCfg", "WindCfg",
                 "Gust", "BuildingCfg", "MoverCfg", "CameraCfg", "WatchdogCfg", "default_camera", "INTEGRATORS",
                 "SIDES", "LAYERS", "AIR_MODELS", "INITIAL", "WIND_TYPES", "QUALITIES", "MAX_WIND_SOURCES"):
        assert hasattr(pkg, name), name
    assert pkg.INTEGRATORS == ("paper", "stable") and pkg.QUALITIES == ("fast", "balanced", "accurate")


def test_load_with_overrides_validates_as_if_the_file_said_so(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("name: s\nair:\n  reach: 2\n  cell: 0.5\n", encoding="utf-8")
    grid = Scene.load(path, overrides={"air.model": "grid"})
    assert grid.air.model == "grid" and grid.air.cell == 0.5 and grid.air.advection == "semi-lagrangian"
    assert grid == Scene.from_dict({"name": "s", "air": {"model": "grid", "reach": 2, "cell": 0.5}})
    assert Scene.load(path).air.model == "particles"                   # the file is unchanged
    flat = tmp_path / "flat.yaml"                                      # no air section: one is made
    flat.write_text("name: flat\n", encoding="utf-8")
    assert Scene.load(flat, overrides={"air.model": "none", "seed": 4}).air.model == "none"
    assert Scene.load(flat, overrides={"seed": 4}).seed == 4
    with pytest.raises(SceneError) as info:                            # the override is checked too
        Scene.load(flat, overrides={"air.model": "fluid"})
    assert info.value.key == "air.model" and "unknown value 'fluid'" in info.value.reason
    bad = tmp_path / "bad.yaml"                                        # a malformed section stays an error
    bad.write_text("name: bad\nair: 3\n", encoding="utf-8")
    with pytest.raises(SceneError) as info:
        Scene.load(bad, overrides={"air.model": "grid"})
    assert str(info.value) == f"{bad}:2: air: expected a mapping, got 3"
