"""A fourth air model for tests/test_air_models.py, written as a user would add one: this file (its
package) and one registration line (air.register), nothing else in the project. The air is a uniform
wind, the scene's first wind source's velocity, everywhere and always (no dynamics, no reaction)."""
import numpy as np
import taichi as ti

from taichi_snow import runtime
from taichi_snow.air.base import AirModel
from taichi_snow.config import StepConfig, common
from taichi_snow.physics import scene_sigma


IMPLEMENTATION = "uniform_air:UniformAir"
LATTICE = False


def configure(scene, layout, on_cpu):
    return StepConfig(moves_air=False, has_movers=False, viscous=False, collides=False, reacts=False,
                      **common(scene, on_cpu))


def feature_tags(scene):
    return ["uniform_air"]


def speed_scales(scene, alpha=None):
    return {}


@ti.data_oriented
class UniformAir(AirModel):
    name = "uniform"
    uniform = True

    @classmethod
    def build(cls, scene, layout, cfg, wind, solids=None):
        return cls(scene)

    def __init__(self, scene):
        self.make_sample()
        self.spacing = float(scene.domain.spacing)
        self.near_height = self.spacing
        self.near_cell = (self.spacing, self.spacing)
        self.sigma = scene_sigma(scene)
        self.u = runtime.vector(3, float, ())
        runtime.fill(self.u, np.asarray(scene.wind[0].velocity, float))

    @ti.func
    def sample(self, i, p, v, sub):
        s = self.empty_sample(self.u[None] * self.sigma, self.sigma)
        s.wind = self.u[None]
        return s

    @ti.func
    def solid_at(self, p, s):
        return False

    @ti.func
    def near_wind(self, p):
        u = self.u[None]
        return ti.sqrt(u[0] * u[0] + u[2] * u[2])


def estimate(**_):
    return {}


def counts(**_):
    return {}
LAYERS_NOTE = ""


def summary(scene, counts):
    return "air: a uniform wind"
