"""The substep, written once: an ordered table of phases (docs/model.md 2.5).

Each phase is a ti.func of (t, dt, sub, step): t the time at the start of the substep, dt its
length, sub the count of substeps before it (the respawns' random stream), step the 1-based step
it belongs to (the watchdog's record). The same table drives

  - the fused kernel, which runs every phase of a substep in one launch (the default), and
  - the profiled path, which launches each phase alone and charges its time to the phase's
    `cost` (air, binning, snow, reaction, watchdog), for bench speed.

Both run the same ti.funcs in the same order, so they give the same bytes (tests/test_step.py).
"""
from collections import namedtuple

import taichi as ti

Phase = namedtuple("Phase", "name cost func equations")


def phases(sim) -> list:
    """The phases of one substep of `sim`, in order; what a scene does not use is left out."""
    air, snow, cfg = sim.air, sim.snow, sim.config
    out = []
    if air is not None:
        out.append(Phase("forcing", "air", air.forcing,
                         "(2.6) u* = u + f dt, (2.7) r* = r + u* dt; f = wind + the carried reaction"))
        if sim.movers is not None:
            out.append(Phase("movers", "air", sim.movers.place, "movers at their path points at t + dt"))
        out.append(Phase("bin r*", "binning", air.grid.rebuild, "bins of r* for the repulsion"))
        out.append(Phase("repulsion", "air", air.repulsion,
                         "(2.8) u-hat = dt sum_j -alpha (r*_j - r*_i) w1 (and the viscosity)"))
        out.append(Phase("correct", "air", air.correct, "(2.9) u = u* + u-hat, (2.10) r = r* + u-hat dt"))
        if cfg.has_snow:
            out.append(Phase("bin r", "binning", air.fine.rebuild, "bins of r^{n+1} for the snow"))
    if cfg.has_snow:
        out.append(Phase("snow", "snow", snow.advance,
                         "(2.11) u += dt (sum_j -b (u - u_j) w2 + g), (2.12) r += u dt; the sums of (2.13)"))
        if snow.sums_reaction:
            out.append(Phase("reaction", "reaction", snow.reaction,
                             "(2.13) f_j = sum_i -alpha_b b (u_j - u_i) w2, applied in the next substep"))
    if sim.watchdog is not None:
        out.append(Phase("watchdog", "watchdog", sim.watchdog.scan,
                         "finite, inside the domain, under the speed bound: a flag on the device"))
    return out


@ti.data_oriented
class Step:
    """Runs the table: `fused(t, dt, sub, step)` in one launch, or `phase(k, ...)` one at a time."""

    def __init__(self, table):
        self.table = list(table)
        self.index = {p.name: k for k, p in enumerate(self.table)}

    @ti.kernel
    def fused(self, t: float, dt: float, sub: ti.i32, step: ti.i32):
        for p in ti.static(self.table):
            p.func(t, dt, sub, step)

    @ti.kernel
    def phase(self, k: ti.template(), t: float, dt: float, sub: ti.i32, step: ti.i32):
        self.table[k].func(t, dt, sub, step)
