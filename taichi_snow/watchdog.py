"""The watchdog: positions and velocities finite, particles inside the domain.

The finiteness test reads the float's exponent bits, so fast_math cannot fold it away
(x != x is folded to False under fast_math).
"""
import numpy as np
import taichi as ti

from . import runtime

QUANTITIES = ("position", "velocity", "position outside the domain")
_NONE = 2 ** 31 - 1


class SimulationDiverged(RuntimeError):
    """A particle's state became non-finite or left the domain."""

    def __init__(self, step, kind, index, quantity, value=None):
        self.step, self.kind, self.index, self.quantity, self.value = step, kind, index, quantity, value
        super().__init__(f"simulation diverged at step {step}: {kind} particle {index} has a non-finite "
                         f"{quantity}" if "outside" not in quantity else
                         f"simulation diverged at step {step}: {kind} particle {index} is outside the domain"
                         + (f" ({value})" if value is not None else ""))


@ti.func
def finite(x):
    ok = True
    for k in ti.static(range(3)):
        if ti.static(ti.lang.impl.get_runtime().default_fp == ti.f64):
            bits = ti.bit_cast(ti.cast(x[k], ti.f64), ti.u64)
            ok = ok and (bits & ti.u64(0x7FF0000000000000)) != ti.u64(0x7FF0000000000000)
        else:
            bits = ti.bit_cast(ti.cast(x[k], ti.f32), ti.u32)
            ok = ok and (bits & ti.u32(0x7F800000)) != ti.u32(0x7F800000)
    return ok


@ti.data_oriented
class Watchdog:
    def __init__(self, sim):
        self.sim = sim
        self.size = tuple(float(s) + 1e-3 for s in sim.scene.domain.size)
        self.first = runtime.field(ti.i32, (2, 3))   # [air|snow, quantity] -> lowest bad index
        self.n_air = sim.air.count if sim.air is not None else 0
        self.air = sim.air
        self.serial = runtime.serial(self.n_air + sim.snow.count)

    @ti.func
    def scan(self, pos: ti.template(), vel: ti.template(), n, who):
        ti.loop_config(serialize=self.serial)
        for i in range(n):
            p, v = pos[i], vel[i]
            if not finite(p):
                ti.atomic_min(self.first[who, 0], i)
            elif not finite(v):
                ti.atomic_min(self.first[who, 1], i)
            else:
                inside = True
                for a in ti.static(range(3)):
                    inside = inside and -1e-3 <= p[a] <= self.size[a]
                if not inside:
                    ti.atomic_min(self.first[who, 2], i)

    @ti.kernel
    def check_kernel(self) -> ti.i32:
        """Record the first bad particle of each kind and quantity; return whether there is one."""
        ti.loop_config(serialize=True)
        for w in range(2):
            for q in range(3):
                self.first[w, q] = _NONE
        if ti.static(self.n_air > 0):
            self.scan(self.air.pos, self.air.vel, self.n_air, 0)
        self.scan(self.sim.snow.pos, self.sim.snow.vel, self.sim.snow.count, 1)
        bad = 0
        ti.loop_config(serialize=True)
        for w in range(2):
            for q in range(3):
                if self.first[w, q] != _NONE:
                    bad += 1
        return bad

    def check(self):
        """Raise SimulationDiverged naming the first bad particle, if any."""
        if not self.check_kernel():      # one launch, one int back: cheap enough for every step
            return
        first = self.first.to_numpy()
        for who, name in ((0, "air"), (1, "snow")):
            for q in range(3):
                i = int(first[who, q])
                if i != _NONE:
                    slot, kind = i, name
                    if who == 1:
                        i = int(self.sim.snow.id[slot])      # the flake's original index
                    if who == 0:
                        kind = ("free air", "fixed air", "building", "mover", "wall")[int(self.sim.layout.air_kind[i])]
                    value = None
                    if q == 2:
                        field = self.air.pos if who == 0 else self.sim.snow.pos
                        value = np.round(field[slot].to_numpy(), 3).tolist()
                    raise SimulationDiverged(self.sim.steps_done, kind, i, QUANTITIES[q], value)
