"""The particle air's movers: bodies under outside control that follow their paths (paths.py).

`Movers` extends `Paths` with the mover particles: air particles that feel no repulsion (seed 3.2.5)
but push the free air and collide with snow, placed on their paths every substep.
"""
import numpy as np
import taichi as ti

from .. import runtime
from ..bins import wrap
from ..paths import Paths
from ..runtime import fill


@ti.data_oriented
class Movers(Paths):
    def __init__(self, movers, layout, first: int, size, periodic, pos, vel):
        super().__init__(movers)
        self.pos, self.vel = pos, vel            # the air's fields; movers are its last particles
        self.first = first                      # index of the first mover particle in the air arrays
        self.count = len(layout.air_pos) - first
        self.size, self.periodic = tuple(size), tuple(periodic)
        self.serial = runtime.serial(self.count, 100)
        self.who = runtime.field(ti.i32, self.count)
        self.offset = runtime.vector(3, float, self.count)
        fill(self.who, layout.mover_id[first:])
        fill(self.offset, layout.mover_offset[first:])

    @ti.func
    def place(self, t, dt, sub, step):
        """The phase: every mover particle at its path point for the end of the substep, t + dt."""
        ti.loop_config(serialize=self.serial)
        for q in range(self.count):
            p, v = self.path_at(self.who[q], t + dt)
            p += self.offset[q]
            for a in ti.static(range(3)):
                if ti.static(self.periodic[a]):
                    p[a] = wrap(p[a], self.size[a])
            self.pos[self.first + q] = p
            self.vel[self.first + q] = v
