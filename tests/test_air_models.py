"""The one air interface (taichi_snow/air/): a new model needs its own module and one registration
line; every registered model has the interface's members; and outside the air models nothing asks
which model runs."""
import ast

import numpy as np
import pytest

from conftest import ROOT
from taichi_snow import Scene, Simulation, air
from taichi_snow.air.base import AirModel

# what the rest of the project calls on an air (air/base.py's contract); classmethods first
SPEC = ("configure", "feature_tags", "speed_scales", "estimate", "counts", "summary")   # the package's Taichi-free side
CLASS_MEMBERS = ("build",)
MEMBERS = ("sample", "deposit", "solid_at", "displace", "near_wind", "couple", "phases", "reaction_phases",
           "substeps", "max_speed", "snapshot", "stats", "fields", "particles", "watched_faces", "describe",
           "readout", "wind_field", "wave_alpha")
ATTRIBUTES = ("name", "uniform", "disperses", "sort_cell", "has_wind_field", "near_height", "near_cell", "cfl_cell")


def uniform_scene(integrator):
    return Scene.from_dict({"name": "uniform wind", "seed": 3, "time": {"integrator": integrator, "dt": 0.05},
                            "air": {"model": "uniform"}, "snow": {"count": 500, "fall_speed": 1.0},
                            "wind": [{"type": "global", "velocity": [3.0, 0.0, -1.5]}]})


@pytest.fixture
def uniform_model():
    air.register("uniform", "uniform_air")     # the one line a new model adds
    yield
    del air.MODELS["uniform"]


@pytest.mark.parametrize("integrator", ["paper", "stable"])
def test_a_new_model_is_its_own_module_and_one_registration_line(uniform_model, integrator):
    """Flakes in a uniform wind reach its velocity plus their still-air fall speed, down (2.11 at rest:
    du/dt = -b sigma (u - U) + g = 0): 3, -1, -1.5 m/s, to the drag's relaxation after 2 s (k = g / v = 9.81/s),
    except those that landed and respawned lately (they start again at the fall speed, with no wind)."""
    with Simulation(uniform_scene(integrator), threads=1) as sim:
        assert sim.air.name == "uniform" and sim.stats()["features"] == ["uniform_air"]
        sim.step(8)     # 0.4 s: spawned flakes start at the fall speed with no wind, so not yet there
        first = sim.snapshot()["snow_vel"].mean(axis=0)
        sim.step(32)
        v = sim.snapshot()["snow_vel"]
        st = sim.stats()
    assert abs(first[0] - 3.0) > 0.01
    target = np.array([3.0, -1.0, -1.5])
    near = np.linalg.norm(v - target, axis=1) < 1e-3
    assert near.mean() > 0.9        # all but those respawned in the last few steps (they start with no wind)
    assert np.allclose(np.median(v, axis=0), target, atol=1e-5)
    assert st["air_max_speed"] == 0.0 and st["finite"]


def test_an_unregistered_model_is_a_scene_error_naming_the_key():
    from taichi_snow import SceneError
    with pytest.raises(SceneError, match=r"air\.model.*unknown value 'uniform'"):
        uniform_scene("paper")


@pytest.mark.parametrize("name", list(air.MODELS))
def test_every_registered_model_has_the_interfaces_members(name):
    package = air.spec(name)
    for m in SPEC:
        assert callable(getattr(package, m, None)), (name, m)
    cls = air.model_class(name)
    assert issubclass(cls, AirModel)
    for m in CLASS_MEMBERS + MEMBERS:
        assert callable(getattr(cls, m, None)), (name, m)
    for m in ("sample", "solid_at", "near_wind", "build"):   # no default: each model's own
        assert m in cls.__dict__, (name, m)


@pytest.mark.parametrize("name", list(air.MODELS))
def test_every_model_runs_the_building_scene_and_reports_the_same_keys(name):
    scene = Scene.load(ROOT / "scenes" / "building.yaml", {"air.model": name, "snow.count": 200})
    with Simulation(scene, threads=1) as sim:
        for a in ATTRIBUTES:
            assert hasattr(sim.air, a), (name, a)
        sim.step(2)
        snap, st = sim.snapshot(), sim.stats()
    for k in ("air_pos", "air_vel", "air_force", "air_kind", "snow_pos", "snow_vel"):
        assert k in snap, (name, k)
    assert st["finite"] and st["air_model"] == name and np.isfinite(st["air_max_speed"])


# The modules outside the air models, whose code must not branch on which model runs (they may name
# a model to choose one: the command line's --air, the presets, the benches, the window's buttons).
NEUTRAL = ("snow.py", "simulation.py", "step.py", "watchdog.py", "config.py", "limits.py", "layout.py", "snowfall.py", "cover", "geometry",
           "render/canvas.py", "render/canvas_cover.py", "render/canvas_overlays.py", "render/canvas_solids.py",
           "render/ggui.py", "render/drawables.py", "render/wind_arrows.py", "render/cover_shape.py", "render/run.py")
MODEL_NAMES = {"particles", "grid", "none"}
MODEL_CLASSES = {"ParticleAir", "GridAir", "StillAir"}   # and the packages' names below


def _asks_which_model(tree):
    """Lines where the code compares something with a model's name or `air.model`, or names a model's class."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Compare):
            parts = [node.left] + node.comparators
            if any(isinstance(p, ast.Constant) and p.value in MODEL_NAMES for p in parts) or \
                    any(isinstance(p, ast.Attribute) and p.attr in ("model", "on_grid", "grid") for p in parts):
                out.append(node.lineno)
        elif isinstance(node, ast.Name) and node.id in MODEL_CLASSES:
            out.append(node.lineno)
        elif isinstance(node, ast.Attribute) and node.attr in ("on_grid", "has_air"):
            out.append(node.lineno)
        elif isinstance(node, ast.ImportFrom) and any(part in ("particles", "grid", "still") for part in (node.module or "").split(".")):
            out.append(node.lineno)
    return out


def test_nothing_outside_the_air_models_asks_which_model_runs():
    pkg = ROOT / "taichi_snow"
    files = []
    for entry in NEUTRAL:
        p = pkg / entry
        files += sorted(p.rglob("*.py")) if p.is_dir() else [p]
    assert len(files) > 20
    found = {str(f.relative_to(ROOT)): lines for f in files if (lines := _asks_which_model(ast.parse(f.read_text())))}
    assert found == {}


def test_the_check_would_catch_a_branch():
    assert _asks_which_model(ast.parse("if scene.air.model == 'grid':\n    pass\n")) == [1]
    assert _asks_which_model(ast.parse("x = GridAir(scene)\n")) == [1]
    assert _asks_which_model(ast.parse("if cfg.on_grid:\n    pass\n")) == [1]


def test_the_flake_reads_as_the_model():
    """Snow.flake is a short composition of the named steps, in the model's order, with no feature
    switch of its own (the ti.static switches sit inside the steps)."""
    src = (ROOT / "taichi_snow" / "snow.py").read_text()
    cls = next(n for n in ast.parse(src).body if isinstance(n, ast.ClassDef) and n.name == "Snow")
    flake = next(n for n in cls.body if isinstance(n, ast.FunctionDef) and n.name == "flake")
    calls = [n.func.attr for n in ast.walk(flake) if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)]
    steps = ["sample", "drag", "deposit", "displace", "move", "collide", "land", "respawn"]
    assert [c for c in calls if c in steps] == steps
    assert "static" not in calls
    assert flake.end_lineno - flake.lineno < 20
    for name in steps[1:]:
        if name in ("sample", "deposit", "displace"):
            continue
        doc = ast.get_docstring(next(n for n in cls.body if isinstance(n, ast.FunctionDef) and n.name == name))
        assert doc, name
    assert "(2.11)" in ast.get_docstring(next(n for n in cls.body if getattr(n, "name", "") == "drag"))
    assert "(2.12)" in ast.get_docstring(next(n for n in cls.body if getattr(n, "name", "") == "move"))
