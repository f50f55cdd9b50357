"""The watchdog: positions and velocities finite, particles inside the domain, speeds sane.

It runs on the device as the last phase of every substep (step.phases()) and only sets a flag
there: the first failing step, and for it the lowest failing index of each kind of particle and
quantity (atomic_min). The host reads the flag every READ_EVERY steps and at the end of each
step() call, and raises SimulationDiverged naming that first failing step. A failure is so
reported at most READ_EVERY - 1 steps after the step that failed (the state reported with it,
such as a position outside the domain, is the state when the flag was read).

The finiteness test reads the float's exponent bits, so fast_math cannot fold it away
(x != x is folded to False under fast_math).

A speed above the scene's bound (speed_bound) is a divergence too: a state that has blown up but
stayed finite (the paper integrator at dt = 2 s runs at 1000 m/s and more) is not a result.
"""
import math

import numpy as np
import taichi as ti

from . import runtime

QUANTITIES = ("position", "velocity", "position outside the domain", "speed")
NONE = 2 ** 31 - 1        # "no failure yet", for the atomic_min records
READ_EVERY = 16           # steps between host reads of the flag (and at the end of every step() call)
DOMAIN_SLACK = 1e-3       # m: a particle this far outside the box still counts as inside (rounding)
SPEED_FACTOR = 10.0       # the speed bound is this times the scene's largest speed scale ...
SPEED_FLOOR = 100.0       # m/s ... and at least this (bench stability's "diverged" line)


class SimulationDiverged(RuntimeError):
    """A particle's state became non-finite, left the domain, or moved absurdly fast."""

    def __init__(self, step, kind, index, quantity, value=None):
        self.step, self.kind, self.index, self.quantity, self.value = step, kind, index, quantity, value
        head = f"simulation diverged at step {step}: {kind} particle {index}"
        if kind.startswith("grid"):
            head = f"simulation diverged at step {step}: {kind}"
        if quantity == "speed":
            msg = f"{head} moved faster than the scene's speed bound" + (f" ({value})" if value is not None else "")
        elif "outside" in quantity:
            msg = f"{head} is outside the domain" + (f" ({value})" if value is not None else "")
        else:
            msg = f"{head} has a non-finite {quantity}"
        super().__init__(msg)


def speed_scales(scene, strength: float = 1.0, alpha=None, b=None) -> dict:
    """The speeds a scene sets, in m/s: each wind's velocity (or force x relax; a boundary layer's
    log law at the domain's top; with its gust,
    times `strength`), each mover's speed, the snow's fall speed (g / (b sigma); with no drag,
    free fall from the top), and the air model's own (its package's speed_scales: the particle
    air's waves). alpha and b: live values, else the scene's."""
    from . import air as air_models
    from .physics import GRAVITY, log_law, scene_drag, scene_sigma
    out = {}
    for k, w in enumerate(scene.wind):
        if w.type == "boundary_layer":     # the log law's fastest, at the domain's top
            v = w.vector() * float(log_law(scene.domain.size[1], w.height, w.roughness))
        else:
            v = w.velocity if w.velocity is not None else np.asarray(w.force) * w.relax
        amp = 1.0 + (abs(w.gust.amplitude) if w.gust is not None else 0.0)
        out[f"wind[{k}]"] = float(np.linalg.norm(v)) * amp * abs(float(strength))
    for k, m in enumerate(scene.movers):
        out[f"movers[{k}]"] = float(m.speed)
    b = scene_drag(scene) if b is None else float(b)
    height = float(scene.domain.size[1])
    out["fall"] = GRAVITY / (b * scene_sigma(scene)) if b > 0 else math.sqrt(2.0 * GRAVITY * height)
    out.update(air_models.spec(scene.air.model).speed_scales(scene, alpha))
    return out


def speed_bound(scene, strength: float = 1.0, alpha=None, b=None) -> float:
    """`watchdog.max_speed` if the scene sets it, else SPEED_FACTOR x the largest of
    speed_scales, and at least SPEED_FLOOR. Seed scene (building.yaml): 10 x 28.8 m/s, the air's
    wave speed at alpha 2 over 4 m spacing = 288 m/s."""
    cfg = getattr(scene, "watchdog", None)
    if cfg is not None and getattr(cfg, "max_speed", None) is not None:
        return float(cfg.max_speed)
    top = max(speed_scales(scene, strength, alpha, b).values(), default=0.0)
    return max(SPEED_FLOOR, SPEED_FACTOR * top)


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
        self.size = tuple(float(s) + DOMAIN_SLACK for s in sim.scene.domain.size)
        self.failed_step = runtime.field(ti.i32, ())    # the first failing step, NONE if none
        self.first = runtime.field(ti.i32, (2, len(QUANTITIES)))   # [air|snow, quantity] -> lowest index
        self.worst = runtime.field(float, (2, len(QUANTITIES)))   # in that step: top speed, or distance out
        self.max_speed = runtime.field(float, ())       # the speed bound, m/s
        self.peak = runtime.field(float, ())          # the flakes' top speed^2 in the last scan; -1: none yet
        self.step_now = runtime.field(ti.i32, ())     # the step the snow pass is checking its flakes for
        self.air = sim.air
        watched = sim.air.particles()      # the air's particles (pos, vel, count, moving), or None
        self.air_pos, self.air_vel, self.n_air, self.n_free = watched if watched is not None else (None, None, 0, 0)
        self.faces = tuple(sim.air.watched_faces())   # the air's face fields (a grid), or ()
        self.face_start = (0, 0, 0)        # where each axis's faces start in the flat index
        if self.faces:
            sizes = [int(np.prod(f.shape)) for f in self.faces]
            self.face_start = (0, sizes[0], sizes[0] + sizes[1])
        self.serial_faces = runtime.serial(sum(int(np.prod(f.shape)) for f in self.faces))
        self.serial = runtime.serial(self.n_air + sim.snow.count)
        self.bound = speed_bound(sim.scene)
        if sim.snow.count > 0:         # the flakes are checked in the snow pass (compiled in there)
            sim.snow.watchdog = self
        runtime.fill(self.failed_step, NONE)
        runtime.fill(self.first, np.full((2, len(QUANTITIES)), NONE, np.int32))
        runtime.fill(self.max_speed, self.bound)
        runtime.fill(self.peak, -1.0)

    def update_bound(self):
        """The derived bound for the live wind strength, alpha and b (sliders change them)."""
        sim = self.sim
        alpha = sim.air.wave_alpha()
        bound = speed_bound(sim.scene, sim.wind_strength, alpha, float(sim.snow.b[None]))
        if bound != self.bound:
            self.bound = bound
            self.max_speed[None] = bound

    @ti.func
    def verdict(self, p, v, moving):
        """(q, how bad): the first of QUANTITIES that the particle at p with velocity v fails, -1 if none."""
        q = -1
        how_bad = 0.0
        if not finite(p):
            q = 0
        elif not finite(v):
            q = 1
        else:
            out = 0.0
            for a in ti.static(range(3)):
                out = ti.max(out, ti.max(-DOMAIN_SLACK - p[a], p[a] - self.size[a]))
            if out > 0.0:
                q, how_bad = 2, out
            elif moving and v.norm_sqr() > self.max_speed[None] ** 2:
                q, how_bad = 3, v.norm()
        return q, how_bad

    @ti.func
    def record(self, who, q, index, how_bad, step):
        # steps only grow, and one launch is one step: so only the first failing step records
        if q >= 0 and step <= self.failed_step[None]:
            ti.atomic_min(self.failed_step[None], step)
            ti.atomic_min(self.first[who, q], index)
            ti.atomic_max(self.worst[who, q], how_bad)

    @ti.func
    def peak_of(self, v):
        """The flakes' top speed, for the stable step's CFL: atomics only when it grows."""
        v2 = v.norm_sqr()
        if v2 > self.peak[None]:
            ti.atomic_max(self.peak[None], v2)

    @ti.func
    def _scan(self, pos: ti.template(), vel: ti.template(), n, n_moving, who, step, flakes: ti.template()):
        if ti.static(flakes):
            self.peak[None] = 0.0
        ti.loop_config(serialize=self.serial)
        for i in range(n):
            p, v = pos[i], vel[i]
            if ti.static(flakes):
                self.peak_of(v)
            q, how_bad = self.verdict(p, v, i < n_moving)
            index = i
            if ti.static(flakes):                 # by original index: the slots move in sorts
                index = self.sim.snow.id[i]
            self.record(who, q, index, how_bad, step)

    # The flakes' checks run inside the snow pass (Snow.flake), on the state it has just written:
    # nothing after it in the substep moves a flake, and a separate scan read every flake again.
    @ti.func
    def begin_flakes(self, step):
        """Before the snow pass: the step its flakes' failures belong to, and the top speed anew."""
        self.step_now[None] = step
        self.peak[None] = 0.0

    @ti.func
    def flake(self, i, p, v):
        """Flake i's checks at its new state (p, v), from the snow pass."""
        self.peak_of(v)
        q, how_bad = self.verdict(p, v, True)
        if q >= 0:                                  # by original index: the slots move in sorts
            self.record(1, q, self.sim.snow.id[i], how_bad, self.step_now[None])

    @ti.func
    def _scan_faces(self, step):
        """The grid air: every face velocity finite and under the speed bound."""
        vmax = self.max_speed[None]
        for a in ti.static(range(len(self.faces))):
            f = ti.static(self.faces[a])
            ti.loop_config(serialize=self.serial_faces)
            for I in ti.grouped(ti.ndrange(*f.shape)):   # a range-for: a struct-for cannot be serial
                v = f[I]
                q = -1
                if not finite(ti.Vector([v, 0.0, 0.0])):
                    q = 1
                elif ti.abs(v) > vmax:
                    q = 3
                if q >= 0 and step <= self.failed_step[None]:
                    ti.atomic_min(self.failed_step[None], step)
                    index = self.face_start[a]
                    stride = 1
                    for d in ti.static(range(2, -1, -1)):
                        index += I[d] * stride
                        stride *= ti.static(f.shape[d])
                    ti.atomic_min(self.first[0, q], index)
                    ti.atomic_max(self.worst[0, q], ti.abs(v))

    @ti.func
    def scan(self, t, dt, sub, step):
        """The phase: flag step `step` if any air particle or face is non-finite, outside, or too
        fast (the flakes were checked in the snow pass)."""
        self._scan_air(step)

    @ti.func
    def _scan_air(self, step):
        if ti.static(len(self.faces) > 0):
            self._scan_faces(step)
        if ti.static(self.n_air > 0):
            self._scan(self.air_pos, self.air_vel, self.n_air, self.n_free, 0, step, False)

    @ti.kernel
    def _scan_now(self, step: ti.i32):
        self._scan_air(step)
        if ti.static(self.sim.snow.count > 0):
            self._scan(self.sim.snow.pos, self.sim.snow.vel, self.sim.snow.count, self.sim.snow.count, 1, step, True)

    def check(self):
        """Scan the state now (outside the step) and raise as poll() does."""
        self._scan_now(max(1, self.sim.steps_done))
        self.poll()

    def snow_speed(self):
        """The flakes' top speed at the last scan (the end of the last substep), or None before any."""
        v = float(self.peak[None])
        return None if v < 0.0 else v ** 0.5

    def poll(self):
        """Raise SimulationDiverged for the first failing step, if the device flagged one."""
        step = int(self.failed_step[None])      # one small read
        if step == NONE:
            self.update_bound()
            return
        first = self.first.to_numpy()
        for who, name in ((0, "air"), (1, "snow")):
            for q in range(len(QUANTITIES)):
                index = int(first[who, q])
                if index == NONE:
                    continue
                slot, kind = index, name
                if who == 1:                                    # the flake's slot now
                    slot = int(np.flatnonzero(self.sim.snow.order() == index)[0])
                elif self.faces:
                    worst = float(self.worst[who, q])
                    value = f"up to {worst:.4g} m/s in step {step}; bound {self.bound:.4g} m/s" if q == 3 else None
                    raise SimulationDiverged(step, self.air.describe(index), index, QUANTITIES[q], value)
                else:
                    kind = self.air.describe(index)
                worst = float(self.worst[who, q])
                value = None
                if q == 2:
                    field_p = self.air_pos if who == 0 else self.sim.snow.pos
                    value = (f"up to {worst:.3g} m out in step {step}; now at "
                             f"{np.round(field_p[slot].to_numpy(), 3).tolist()}")
                elif q == 3:
                    value = f"up to {worst:.4g} m/s in step {step}; bound {self.bound:.4g} m/s"
                raise SimulationDiverged(step, kind, index, QUANTITIES[q], value)
