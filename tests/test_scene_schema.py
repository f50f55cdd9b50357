"""The scene schema is declared once: the README's key tables, the dataclasses' defaults and the
validator's defaults and bounds all come from taichi_snow/scene/schema.py, and agree with it."""
import re
from dataclasses import MISSING, fields
from pathlib import Path

import numpy as np
import pytest
import yaml

from taichi_snow.scene import (AirCfg, CameraCfg, DomainCfg, MoverCfg, Scene, SceneError, SnowCfg, TimeCfg,
                               WatchdogCfg, WindCfg, schema, tables)

README = Path(__file__).resolve().parents[1] / "scenes" / "README.md"
DATACLASSES = {"time": TimeCfg, "domain": DomainCfg, "air": AirCfg, "snow": SnowCfg, "wind": WindCfg,
               "movers": MoverCfg, "camera": CameraCfg, "watchdog": WatchdogCfg, "": Scene}


def readme_rows():
    """{section: {key: default cell}} from the README's marked tables."""
    text = README.read_text(encoding="utf-8")
    out = {}
    for m in re.finditer(r"<!-- keys:([a-z]*) -->\n(.*?)\n<!-- /keys -->", text, re.S):
        rows = [r.split(" | ") for r in m.group(2).splitlines()[2:]]
        out[m.group(1)] = {r[0].strip("| `"): r[2] for r in rows}
    return out


def test_readme_tables_are_the_schemas():
    text = README.read_text(encoding="utf-8")
    assert tables.fill_readme(text) == text, "run: python -m taichi_snow.scene.tables --write"


def test_readme_lists_every_key_with_its_real_default():
    rows = readme_rows()
    for section in schema.SECTIONS:
        if section in ("box", "sphere", "gust"):
            continue   # described in the prose ("A box is {min: [x, y, z], max: [x, y, z]}", gust's row)
        assert section in rows, f"scenes/README.md has no table for section {section!r}"
        assert rows[section] == {k.name: tables.default_text(k) for k in schema.SECTIONS[section]}, section
    # and the defaults are the real ones: the values a scene that gives nothing gets
    assert rows["time"]["integrator"] == "`stable`" and rows["snow"]["count"] == "`1000`"
    assert rows["domain"]["cells"] == "`[13, 8, 13]`" and rows["watchdog"]["max_speed"] == "derived from the scene"


def test_a_scene_that_gives_nothing_gets_the_schemas_defaults():
    s = Scene.from_dict({"name": "empty", "wind": [{"type": "global", "force": [1, 0, 0]}],
                         "movers": [{"path": [[0, 12, 8], [52, 12, 8]], "speed": 1}], "camera": {}})
    got = {"": s, "time": s.time, "domain": s.domain, "air": s.air, "snow": s.snow, "wind": s.wind[0],
           "movers": s.movers[0], "camera": s.camera, "watchdog": s.watchdog}
    for section, obj in got.items():
        for k in schema.SECTIONS[section]:
            if k.required or k.shown is not None or k.default is None:
                continue     # required, or derived from other keys (tested in test_scene.py)
            value = getattr(obj, k.name)
            assert (tuple(value) if isinstance(value, (tuple, np.ndarray)) else value) == k.default, (section, k.name)


def _outside(k):
    """A value just outside each bound of a number/integer key."""
    step = 1 if k.kind == "integer" else 1e-3
    for name, v in k.bounds().items():
        yield {"gt": v, "ge": v - step, "lt": v, "le": v + step}[name]


NUMBER_KEYS = [(section, k) for section in ("", "time", "domain", "air", "snow", "camera", "watchdog")
               for k in schema.SECTIONS[section] if k.kind in ("number", "integer") and k.bounds()]


@pytest.mark.parametrize("section, k", NUMBER_KEYS, ids=[f"{s}.{k.name}" for s, k in NUMBER_KEYS])
def test_the_validator_applies_the_schemas_bounds(section, k):
    for bad in _outside(k):
        data = {"name": "b", k.name: bad} if section == "" else {"name": "b", section: {k.name: bad}}
        with pytest.raises(SceneError, match="must be") as info:
            Scene.from_dict(data)
        assert info.value.key == (k.name if section == "" else f"{section}.{k.name}")


def test_every_section_and_key_is_accepted():
    for section in schema.TOP_SECTIONS:
        assert section in schema.SECTIONS
    text = README.read_text(encoding="utf-8")
    example = re.search(r"## A complete example\n\n```yaml\n(.*?)```", text, re.S).group(1)
    data = yaml.safe_load(example)
    # the example shows every section but terrain (which needs a file beside the scene)
    assert set(data) == set(schema.allowed("")) - {"quality", "terrain"}
    assert Scene.from_dict(data).to_dict()["watchdog"] == {"max_speed": 60.0}


def test_markdown_table_shape():
    t = tables.markdown("time").splitlines()
    assert t[0] == "| key | type | default | meaning |" and len(t) == 2 + len(schema.SECTIONS["time"])
    assert t[3].startswith("| `substeps` | integer in [1, 4096] | `1` |")


def test_the_readme_names_the_command_that_remakes_its_tables(capsys):
    assert "`python -m taichi_snow.scene.tables --write`" in README.read_text(encoding="utf-8")
    assert tables.main(["--markdown"]) == 0
    out = capsys.readouterr().out
    for section in schema.SECTIONS:
        assert tables.markdown(section) in out
