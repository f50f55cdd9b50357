"""`air.model: none`: no air to simulate. The conventional foil of the thesis (3.1): each flake drags
against a seeded random jitter of `air.jitter` m/s about still air, at the lattice's mean density.
Also the air of a particle scene whose lattice holds no air particle."""
import taichi as ti

from ..physics import scene_sigma
from ..rng import uniform3
from ..air.base import AirModel, in_boxes


@ti.data_oriented
class StillAir(AirModel):
    name = "none"

    @classmethod
    def build(cls, scene, layout, cfg, wind, solids=None):
        return cls(scene, cfg)

    def __init__(self, scene, cfg):
        self.make_sample()
        self.seed = int(scene.seed)
        self.jitter = float(scene.air.jitter)
        self.sigma = scene_sigma(scene)
        self.spacing = float(scene.domain.spacing)
        self.near_height = self.spacing
        self.near_cell = (self.spacing, self.spacing)
        self.boxes = scene.boxes() if scene.cover is None else []   # with a cover, the cover meets the boxes

    @ti.func
    def sample(self, i, p, v, sub):
        jit = (uniform3(self.snow.id[i], sub, 0, self.seed) * 2.0 - 1.0) * self.jitter
        return self.empty_sample(jit * self.sigma, self.sigma)

    @ti.func
    def solid_at(self, p, s):
        return in_boxes(self.boxes, p)

    @ti.func
    def near_wind(self, p):
        return 0.0
