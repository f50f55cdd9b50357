"""Scene files: YAML text -> validated dataclasses (no Taichi needed here).

``Scene.load(path)`` parses a scene file (format in ``scenes/README.md``),
``Scene.from_dict(data)`` validates an already-parsed mapping, ``Scene.to_dict()`` gives one
back. Every problem is reported as a ``SceneError`` that names the file, the 1-based line, the
dotted key (``snow.spawn.min``, ``wind[1].force``) and the reason, on one line.

Units: lengths in metres, times in seconds, accelerations in m/s^2. The domain is the box
[0, cells * spacing] on each axis; y is up. A key set to ``null`` counts as omitted.

The package: ``schema.py`` declares every key once (type, default, bounds, meaning),
``reader.py`` reads YAML with the line of every key, ``validate.py`` checks a mapping against the
schema and the domain, ``solid_files.py`` checks its mesh and heightmap files, ``model.py`` holds
the dataclasses, ``errors.py`` the one error, ``tables.py`` writes the key tables of the scenes'
README, and ``json_schema.py`` makes the JSON Schema that editors check scene files with
(``taichi-snow schema``).
"""
from .errors import SceneError
from .model import (AirCfg, BuildingCfg, Box, CameraCfg, DomainCfg, Gust, MoverCfg, Scene, SnowCfg, Sphere,
                    TerrainCfg, TimeCfg, WatchdogCfg, WindCfg, default_camera)
from .schema import (ADVECTIONS, AIR_MODELS, INITIAL, INTEGRATORS, LAYERS, MAX_WIND_SOURCES, QUALITIES, SIDES, SLIPS,
                     WIND_TYPES)

__all__ = ["SceneError", "Scene", "Box", "Sphere", "TimeCfg", "DomainCfg", "AirCfg", "SnowCfg", "WindCfg", "Gust",
           "BuildingCfg", "TerrainCfg", "MoverCfg", "CameraCfg", "WatchdogCfg", "default_camera", "INTEGRATORS", "SIDES",
           "LAYERS", "AIR_MODELS", "INITIAL", "WIND_TYPES", "QUALITIES", "MAX_WIND_SOURCES",
           "ADVECTIONS", "SLIPS"]
