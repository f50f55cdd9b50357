"""The substep, written once: an ordered table of phases (docs/model.md 2.5).

Each phase is a ti.func of (t, dt, sub, step): t the time at the start of the substep, dt its
length, sub the count of substeps before it (the respawns' random stream), step the 1-based step
it belongs to (the watchdog's record). The same table drives

  - the fused kernel, which runs every phase of a substep in one launch (the default), and
  - the profiled path, which launches each phase alone and charges its time to the phase's
    `cost` (air, binning, snow, reaction, cover, watchdog), for bench speed.

Both run the same ti.funcs in the same order, so they give the same bytes (tests/test_step.py).

A phase with `host=True` is a Python callable of the same arguments that launches kernels of
its own (the grid air's pressure solve iterates to a tolerance, which one kernel cannot do in
parallel). The fused step then runs each run of consecutive device phases as one kernel launch
and calls the host phases between them.
"""
from collections import namedtuple

import taichi as ti

Phase = namedtuple("Phase", "name cost func equations host", defaults=(False,))


def phases(sim) -> list:
    """The phases of one substep of `sim`, in order; what a scene does not use is left out."""
    snow, cfg = sim.snow, sim.config
    out = list(sim.air.phases())           # the air's own (air/base.py)
    if cfg.has_snow:
        out.append(Phase("snow", "snow", snow.advance,
                         "(2.11) u += dt (sum_j -b (u - u_j) w2 + g), (2.12) r += u dt; the flakes' reaction given to the air"))
        if sim.cover is not None:
            out.append(Phase("cover", "cover", sim.cover.update,
                             "the cover: snow steeper than its angle of repose slides downhill, the near-surface "
                             "wind lifts it above the threshold, the surfaces' level for the next landings "
                             "(cover/surface.py, erosion.py)"))
        out.extend(sim.air.reaction_phases())   # (2.13), applied in the next substep
    if sim.watchdog is not None:
        out.append(Phase("watchdog", "watchdog", sim.watchdog.scan,
                         "finite, inside the domain, under the speed bound: a flag on the device"))
    return out


def runs(table) -> list:
    """The table cut into runs: ("device", [k, ...]) of consecutive device phases, ("host", k)."""
    out = []
    for k, p in enumerate(table):
        if p.host:
            out.append(("host", k))
        elif out and out[-1][0] == "device":
            out[-1][1].append(k)
        else:
            out.append(("device", [k]))
    return [(kind, tuple(ks) if kind == "device" else ks) for kind, ks in out]


@ti.data_oriented
class Step:
    """Runs the table: `fused(t, dt, sub, step)` in as few launches as the host phases allow,
    or `phase(k, ...)` one at a time."""

    def __init__(self, table):
        self.table = list(table)
        self.index = {p.name: k for k, p in enumerate(self.table)}
        self.runs = runs(self.table)

    def fused(self, t, dt, sub, step):
        for kind, ks in self.runs:
            if kind == "host":
                self.table[ks].func(t, dt, sub, step)
            else:
                self._device_run(ks, t, dt, sub, step)

    @ti.kernel
    def _device_run(self, ks: ti.template(), t: float, dt: float, sub: ti.i32, step: ti.i32):
        for k in ti.static(ks):
            self.table[k].func(t, dt, sub, step)

    def phase(self, k, t, dt, sub, step):
        if self.table[k].host:
            self.table[k].func(t, dt, sub, step)
        else:
            self._device_run((k,), t, dt, sub, step)
