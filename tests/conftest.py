"""Taichi is initialised once per test session, on the CPU, with the offline cache on."""
import pathlib

import pytest

from taichi_snow import runtime

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCENES = ROOT / "taichi_snow" / "scenes"


def pytest_configure(config):
    runtime.ensure("cpu", "f32")


@pytest.fixture
def scene_path():
    return lambda name: SCENES / f"{name}.yaml"
