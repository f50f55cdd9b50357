"""One simulation: builds the particles of a Scene and runs the seed's time step (MODEL.md 2.5).

Python only orchestrates here; every equation is computed in the kernels of air.py,
snow.py, wind.py and movers.py.
"""
import time

import numpy as np
import taichi as ti

from . import lattice, runtime
from .air import Air
from .lattice import PUBLIC_KIND
from .runtime import fill
from .movers import Movers
from .snow import SORT_EVERY, Snow, drag_coefficient
from .watchdog import Watchdog
from .wind import Wind


CFL = 0.2             # stable: the largest displacement in a substep, in spacings (0.5 x 0.4)
MAX_SUBSTEPS = 4096


def _by_index(field, order):
    """A field's first len(order) rows, put back in the particles' original order, as float64."""
    out = np.empty((len(order), 3))
    out[order] = field.to_numpy()[: len(order)]
    return out


@ti.data_oriented
class Simulation:
    def __init__(self, scene, arch: str = "cpu", precision: str = "f32", seed=None, watchdog_every: int = 1):
        if seed is not None:
            scene = scene.replace(seed=int(seed))
        if scene.quality is not None:
            from .presets import apply
            scene = apply(scene, scene.quality)
        self.scene = scene
        self.arch_requested = arch
        runtime.ensure(arch, precision)
        self.arch = runtime.current_arch_name()
        self.precision = precision
        self.layout = lattice.build(scene)
        self.periodic = lattice.periodic_axes(scene)
        self.dt = float(scene.time.dt)
        self.substeps = int(scene.time.substeps)
        size = scene.domain.size
        self.features = lattice.features(scene, self.layout)
        has_air = scene.air.model == "particles" and len(self.layout.air_pos) > 0
        with runtime.arena() as self._arena:   # one SNode tree, freed by close()
            self.wind = Wind(scene.wind, exact=scene.time.integrator == "stable") if has_air else None
            snow_query = max(scene.snow.reach * scene.domain.spacing, scene.snow.collision_distance)
            self.air = Air(scene, self.layout, self.wind, snow_query, self.periodic) if has_air else None
            first_mover = int(np.searchsorted(self.layout.air_kind, lattice.MOVER)) if has_air else 0
            self.movers = (Movers(scene.movers, self.layout, first_mover, size, self.periodic)
                           if has_air and scene.movers else None)
            self.snow = Snow(scene, self.layout, self.air, self.periodic, self.features)
            self.watchdog_every = int(watchdog_every)
            self.watchdog = Watchdog(self) if self.watchdog_every > 0 else None
        self.stable = scene.time.integrator == "stable"
        self._has_air, self._has_movers = self.air is not None, self.movers is not None
        self._has_snow = self.snow.count > 0
        self.steps_done = 0
        self.t = 0.0
        self.substeps_taken = 0              # over all steps (the stable integrator adapts them)
        self._wall = []       # seconds per step() call, with the step count
        self.profile = None   # set to {} to collect seconds per phase

    def close(self):
        """Free this simulation's fields (a process can hold only so many); it is unusable after."""
        self._arena.destroy()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- the time step ------------------------------------------------------------------------
    def _start_marks(self):
        ti.sync()
        self._last_mark = time.perf_counter()

    def _mark(self, phase):
        """Charge the time since the last mark (or _start_marks) to phase, in self.profile."""
        ti.sync()
        now = time.perf_counter()
        self.profile[phase] = self.profile.get(phase, 0.0) + now - self._last_mark
        self._last_mark = now

    @ti.kernel
    def _fused_substep(self, t: float, dt: float, step: int):
        """One substep in one launch: the phases of _profiled_substep, in the same order."""
        if ti.static(self._has_air):
            self.air._forcing(t, dt)
            if ti.static(self._has_movers):
                self.movers._place(self.air.pos, self.air.vel, t + dt)
            self.air.grid._build()
            self.air._repulsion(dt)
            self.air._correct(dt)
            if ti.static(self._has_snow):
                self.air.fine._build()
        if ti.static(self._has_snow):
            self.snow._advance(step, dt)
            if ti.static(self.snow.sums_reaction):
                self.snow._reaction(dt)

    def _substep(self, dt):
        if self.profile is None:
            self._fused_substep(self.t, dt, self.substeps_taken + self._sub)
            self.t += dt
        else:
            self._profiled_substep(dt)

    def _profiled_substep(self, dt):
        """The phases launched one by one, with the time of each charged to self.profile."""
        air, snow = self.air, self.snow
        self._start_marks()
        if air is not None:
            air.forcing(self.t, dt)                     # 1. (2.6), (2.7)
            if self.movers is not None:
                self.movers.place(air.pos, air.vel, self.t + dt)
            self._mark("air")
            air.grid.build()                             # 2. (2.8)-(2.10) on r*
            self._mark("binning")
            air.repulsion(dt)
            air.correct(dt)
            self._mark("air")
            if snow.count:
                air.fine.build()                         # bins of r^{n+1} for the snow
                self._mark("binning")
        if snow.count:
            snow.advance(self.substeps_taken + self._sub, dt)   # 3. (2.11), (2.12), sums of (2.13)
            self._mark("snow")
            if snow.sums_reaction:
                snow.reaction(dt)                        # 4. (2.13), applied in the next step
                self._mark("reaction")
        self.t += dt

    def substeps_for_step(self) -> int:
        """`substeps`, or for the stable integrator as many as its limits ask (MAX_SUBSTEPS at most):
        CFL, the largest displacement in a substep under CFL x spacing; and the repulsion's
        stiffness, omega h under 1/2 with omega^2 ~ alpha x 26 neighbours."""
        n = self.substeps
        if not self.stable:
            return n
        s = float(self.scene.domain.spacing)
        vmax = max(self.air.max_speed() if self.air is not None else 0.0,
                   self.snow.max_speed() if self.snow.count else 0.0)
        n = max(n, int(np.ceil(self.dt * vmax / (CFL * s))))
        if self.movers is not None:   # no tunnelling: a mover moves at most the collision distance
            vm = max(m.speed for m in self.scene.movers)
            n = max(n, int(np.ceil(self.dt * vm / max(self.scene.snow.collision_distance, 1e-3 * s))))
        if self.air is not None:
            omega = np.sqrt(max(float(self.air.alpha[None]), 0.0) * 26.0)
            n = max(n, int(np.ceil(self.dt * omega / 0.5)), int(np.ceil(self.dt * self.scene.air.viscosity / 0.5)))
        if not np.isfinite(n):
            return MAX_SUBSTEPS
        return int(min(n, MAX_SUBSTEPS))

    def step(self, n: int = 1):
        """Advance n steps of dt, each split into substeps (fixed, or adaptive when stable)."""
        t0 = time.perf_counter()
        for _ in range(int(n)):
            if self.steps_done % SORT_EVERY == 0:
                if self.profile is not None:
                    self._start_marks()
                self.snow.sort()                         # flakes in cell order, for locality
                if self.profile is not None:
                    self._mark("sort")
            k = self.substeps_for_step()
            h = self.dt / k
            for self._sub in range(k):
                self._substep(h)
            self.substeps_taken += k
            self.steps_done += 1
            if self.watchdog is not None and self.steps_done % self.watchdog_every == 0:
                self.watchdog.check()
        ti.sync()
        self._wall.append((time.perf_counter() - t0, int(n)))
        return self

    def set_wind(self, strength: float = 1.0, turn_degrees: float = 0.0):
        """Scale every wind source and turn it about the vertical axis (for sliders)."""
        w = self.wind
        if w is None or w.n == 0:
            return
        base = np.array([s.velocity if s.velocity is not None else s.force for s in self.scene.wind], float)
        a = np.radians(turn_degrees)
        rot = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
        fill(w.vec, np.pad(base @ rot.T, ((0, w.vec.shape[0] - len(base)), (0, 0))))
        w.strength[None] = strength

    # -- reading the state --------------------------------------------------------------------
    def snapshot(self) -> dict:
        """NumPy copies of the state, in metres and m/s; air_kind: 0 free, 1 fixed, 2 building, 3 mover."""
        out = {}
        na = len(self.layout.air_pos) if self.air is not None else 0
        if self.air is not None:
            out["air_pos"] = self.air.pos.to_numpy()[:na].astype(np.float64)
            out["air_vel"] = self.air.vel.to_numpy()[:na].astype(np.float64)
            out["air_force"] = self.air.force.to_numpy()[:na].astype(np.float64)
        else:
            out["air_pos"] = np.zeros((0, 3))
            out["air_vel"] = np.zeros((0, 3))
            out["air_force"] = np.zeros((0, 3))
        out["air_kind"] = PUBLIC_KIND[self.layout.air_kind[:na]].astype(np.int32)
        ns = self.snow.count
        order = self.snow.order()                 # flakes by their original index
        for name, field in (("snow_pos", self.snow.pos), ("snow_vel", self.snow.vel)):
            out[name] = _by_index(field, order)
        return out

    def restore(self, snap: dict):
        """Set positions and velocities from a snapshot (same scene, same particle order)."""
        if self.air is not None:
            n = len(self.layout.air_pos)
            for name, field in (("air_pos", self.air.pos), ("air_vel", self.air.vel), ("air_force", self.air.force)):
                if name not in snap:
                    continue
                a = field.to_numpy()
                a[:n] = snap[name]
                fill(field, a)
        if self.snow.count:
            fill(self.snow.pos, np.asarray(snap["snow_pos"]))
            fill(self.snow.vel, np.asarray(snap["snow_vel"]))
            fill(self.snow.id, np.arange(self.snow.count, dtype=np.int32))
        return self

    def wall_ms_per_step(self) -> float:
        """Mean wall time per step, leaving out the first call (it includes compilation)."""
        calls = self._wall[1:] if len(self._wall) > 1 else self._wall
        steps = sum(n for _, n in calls)
        return 1000.0 * sum(s for s, _ in calls) / steps if steps else 0.0

    def stats(self) -> dict:
        snap = self.snapshot()
        finite = all(bool(np.all(np.isfinite(v))) for v in snap.values())
        free = snap["air_kind"] == 0
        speeds = np.linalg.norm(snap["air_vel"][free], axis=1) if free.any() else np.zeros(1)
        ground, collision = (int(x) for x in self.snow.respawned.to_numpy())
        mean_v = snap["snow_vel"].mean(axis=0) if self.snow.count else np.zeros(3)
        return {
            "scene": self.scene.name,
            "steps": self.steps_done,
            "sim_time_s": self.steps_done * self.dt,
            "dt": self.dt,
            "substeps": self.substeps,
            "integrator": self.scene.time.integrator,
            "substeps_mean": self.substeps_taken / self.steps_done if self.steps_done else float(self.substeps),
            "arch": self.arch,
            "air_particles": self.layout.counts(),
            "snow_particles": int(self.snow.count),
            "snow_mean_velocity": [float(x) for x in mean_v],
            "snow_respawned_ground": ground,
            "snow_respawned_collision": collision,
            "air_max_speed": float(np.max(speeds)),
            "drag_b": float(drag_coefficient(self.scene)),
            "features": list(self.features),
            "finite": finite,
            "wall_ms_per_step": self.wall_ms_per_step(),
        }
