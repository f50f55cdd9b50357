"""One simulation: builds a Scene's air, snow and cover and runs the time step (docs/model.md 2.5).

Python only orchestrates here; every equation is computed in the kernels of the air model (air/),
snow.py, cover/ and wind.py, run in the order of step.phases().
"""
import json
import time

import numpy as np
import taichi as ti

from . import air as air_models, config, runtime
from . import snowfall
from .cover.budget import plan_for as cover_budget
from .limits import MAX_SUBSTEPS
from . import layout as layouts
from .layout import PUBLIC_KIND
from .runtime import fill
from .presets import resolve
from .snow import SORT_EVERY, Snow
from .step import Step, phases
from .watchdog import READ_EVERY, Watchdog
from .wind import Wind


CFL = 0.2              # stable: the largest displacement in a substep, in cells of the air (0.5 x 0.4)
CHECKPOINT_VERSION = 1


def _by_index(field, order):
    """A field's first len(order) rows, put back in the particles' original order, as float64."""
    out = np.empty((len(order), 3))
    out[order] = field.to_numpy()[: len(order)]
    return out


def _scene_dict(scene) -> dict:
    """The scene as a plain mapping that Scene.from_dict reads back, checked to round-trip."""
    from .scene import Scene
    d = scene.to_dict()
    if Scene.from_dict(json.loads(json.dumps(d)), source=scene.source) != scene:
        raise ValueError(f"scene {scene.name!r} does not round-trip through a checkpoint")
    return d


@ti.data_oriented
class Simulation:
    """One scene's particles and its time step, on one Taichi backend.

    Build it from a Scene (`Simulation(scene, arch, precision, seed)`), advance it with
    `step(n)`, read it with `snapshot()` and `stats()`, save and load it with `save(path)` and
    `Simulation.load(path)`, and free its fields with `close()` (or use it as a context manager).

    Each step is `substeps_for_step()` substeps (fixed for `paper`, adaptive for `stable`); each
    substep runs the phase table of step.py, fused into one kernel (or one kernel per phase when
    `profile` is a dict). The watchdog's flag is read every `watchdog_every` steps and at the end
    of each step() call; a divergence raises SimulationDiverged naming the first failing step.

    Live settings (the window's sliders) are `dt`, `substeps`, `air.alpha`, `snow.b`,
    `snow.alpha_b` and `set_wind(strength, turn)`; stats() reports what was actually simulated.
    """

    def __init__(self, scene, arch: str = "cpu", precision: str = "f32", seed=None,
                 watchdog_every: int = READ_EVERY, threads=None):
        if seed is not None:
            scene = scene.replace(seed=int(seed))
        scene = resolve(scene)            # the quality preset's knobs; unchanged when quality is None
        self.arch_requested = arch
        runtime.ensure(arch, precision, threads)   # threads None: the live runtime's
        self.arch = runtime.current_arch_name()
        self.precision = precision
        self.solids = None     # mesh buildings and terrain (geometry/solids.py), or None
        if scene.has_meshes or scene.terrain is not None:
            from .geometry.solids import Solids
            self.solids = Solids.build(scene)
        scene = snowfall.resolve(scene, self.solids)   # snow.reaction: the flakes' alpha_b
        self.scene = scene
        self.layout = layouts.build(scene, self.solids)
        self.config = config.build(scene, self.layout, on_cpu=runtime.on_cpu())
        cfg = self.config
        self.periodic = cfg.periodic
        self.stable = cfg.stable
        self.dt = float(scene.time.dt)
        self.substeps = int(scene.time.substeps)
        size = scene.domain.size
        self.features = config.features(scene, self.layout, cfg)   # a report; the step reads config
        with runtime.arena() as self._arena:   # one SNode tree, freed by close()
            self.solid_field = None
            if self.solids is not None:
                from .geometry.field import SolidField
                self.solid_field = SolidField(self.solids)
            self.wind = Wind(scene.wind, exact=cfg.stable) if cfg.moves_air else None
            self.air = air_models.build(scene, self.layout, cfg, self.wind, self.solids)   # air/base.py
            self.cover = self.erosion = None   # the snow cover (scene section cover:) and its erosion
            if scene.cover is not None:
                from .cover.surface import Cover
                self.cover = Cover(scene, cover_budget(scene, self._column_bases()), cfg.periodic, self.solid_field)
                if scene.cover.erosion is not None:
                    from .cover.erosion import Erosion
                    self.erosion = Erosion(scene, self.cover, self.air, scene.snow.count)
                    self.cover.attach(self.erosion)
            self.snow = Snow(scene, self.layout, self.air, cfg, self.cover, self.erosion, self.solid_field, self.wind)
            self.watchdog_every = int(watchdog_every)
            self.watchdog = Watchdog(self) if self.watchdog_every > 0 else None
        if self.cover is not None:
            self.cover.freeze()              # the first substep's landing surfaces
        self.phases = phases(self)
        self._step = Step(self.phases)
        self.steps_done = 0
        self.t = 0.0                         # simulated time, the sum of every substep's length
        self.substeps_taken = 0              # over all steps (the stable integrator adapts them)
        self.wind_strength, self.wind_turn = 1.0, 0.0
        self._wall = []       # seconds per step() call, with the step count
        self.profile = None   # set to {} to collect seconds per phase cost

    def _column_bases(self):
        """The cover columns' base heights from the terrain and the mesh roofs (None: flat ground)."""
        if self.solids is None:
            return None
        from .cover.budget import columns
        from .cover.surface import column_surfaces
        shape, cell = columns(self.scene.domain.size, self.scene.cover.cell)
        ground, tops = column_surfaces(self.solids, shape, cell)
        return np.maximum(ground, tops)

    def close(self):
        """Free this simulation's fields (a process can hold only so many); it is unusable after."""
        self._arena.destroy()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- the time step ------------------------------------------------------------------------
    def _substep(self, dt, sub):
        """One substep of length dt; sub counts the substeps before it in this step."""
        args = (self.t, dt, self.substeps_taken + sub, self.steps_done + 1)
        if self.profile is None:
            self._step.fused(*args)
        else:
            self._profiled_substep(args)
        self.t += dt

    def _profiled_substep(self, args):
        """The phases launched one by one, each one's time charged to its cost in self.profile."""
        ti.sync()
        last = time.perf_counter()
        for k, p in enumerate(self.phases):
            self._step.phase(k, *args)
            ti.sync()
            now = time.perf_counter()
            self.profile[p.cost] = self.profile.get(p.cost, 0.0) + now - last
            last = now

    def run_phase(self, name, dt=None):
        """Launch one phase alone, outside the step (bench: the repulsion's cost)."""
        self._step.phase(self._step.index[name], self.t, self.dt if dt is None else dt,
                         self.substeps_taken, self.steps_done + 1)

    def substeps_for_step(self) -> int:
        """`substeps`, or as many as the air's own limits ask (air.substeps: the grid's viscosity and
        CFL for either integrator; the particle air's stiffness and movers for the stable one), and
        for the stable integrator the CFL limit too: the largest displacement of air or snow in a
        substep under CFL x the air's cell. MAX_SUBSTEPS at most."""
        n = max(self.substeps, int(self.air.substeps(self.dt, self.stable)))
        if not self.stable:
            return int(min(n, MAX_SUBSTEPS))
        vmax = max(self.air.speed_now, self.snow_speed() if self.snow.count else 0.0)
        n = max(n, int(np.ceil(self.dt * vmax / (CFL * self.air.cfl_cell))))
        if not np.isfinite(n):
            return MAX_SUBSTEPS
        return int(min(n, MAX_SUBSTEPS))

    def snow_speed(self) -> float:
        """The flakes' top speed now: the watchdog's scan ended the last substep with it."""
        v = self.watchdog.snow_speed() if self.watchdog is not None else None
        return self.snow.max_speed() if v is None else v

    def step(self, n: int = 1):
        """Advance n steps of dt, each split into substeps (fixed, or adaptive when stable).

        The flakes are counting-sorted by cell every SORT_EVERY steps, and every step the air asks for
        one (needs_sort: the grid under heavy snow). The watchdog's flag is read
        every `watchdog_every` steps and after the last step."""
        t0 = time.perf_counter()
        n = int(n)
        for k in range(n):
            if self.steps_done % SORT_EVERY == 0 or self.air.needs_sort():
                if self.profile is not None:
                    ti.sync()
                    t_sort = time.perf_counter()
                self.snow.sort()                         # flakes in cell order, for locality
                if self.profile is not None:
                    ti.sync()
                    self.profile["sort"] = self.profile.get("sort", 0.0) + time.perf_counter() - t_sort
            subs = self.substeps_for_step()
            h = self.dt / subs
            for sub in range(subs):
                self._substep(h, sub)
            self.substeps_taken += subs
            self.steps_done += 1
            if self.watchdog is not None and (self.steps_done % self.watchdog_every == 0 or k == n - 1):
                self.watchdog.poll()
        ti.sync()
        self._wall.append((time.perf_counter() - t0, n))
        return self

    def set_wind(self, strength: float = 1.0, turn_degrees: float = 0.0):
        """Scale every wind source and turn it about the vertical axis (for sliders)."""
        w = self.wind
        if w is None or w.n == 0:
            return
        base = np.array([s.vector() for s in self.scene.wind], float)
        a = np.radians(turn_degrees)
        rot = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
        fill(w.vec, np.pad(base @ rot.T, ((0, w.vec.shape[0] - len(base)), (0, 0))))
        w.strength[None] = strength
        self.wind_strength, self.wind_turn = float(strength), float(turn_degrees)
        if self.watchdog is not None:
            self.watchdog.update_bound()

    # -- checkpoints --------------------------------------------------------------------------
    def _fields(self):
        """Every field whose value carries from one step to the next, by checkpoint name."""
        out = dict(self.air.fields())
        if self.wind is not None:
            out.update({"wind.vec": self.wind.vec, "wind.strength": self.wind.strength})
        if self.cover is not None:
            out.update(self.cover.fields())
        if self.erosion is not None:
            out.update(self.erosion.fields())
        out.update({"snow.pos": self.snow.pos, "snow.vel": self.snow.vel, "snow.id": self.snow.id,
                    "snow.b": self.snow.b, "snow.alpha_b": self.snow.alpha_b, "snow.respawned": self.snow.respawned,
                    "snow.left": self.snow.left})
        return out

    def save(self, path):
        """Write a checkpoint (.npz): the scene and everything a later step reads, in memory
        order (the flakes' sort order included), so that `Simulation.load(path)` continues bit
        for bit: positions, velocities, the carried reaction, t, the step and substep counters
        (the respawns' random stream), the respawn counts, the wind's strength and vectors, and
        the live dt, substeps, alpha, b and alpha_b."""
        ti.sync()
        data = {f"field:{k}": f.to_numpy() for k, f in self._fields().items()}
        data.update({
            "version": np.int64(CHECKPOINT_VERSION),
            "scene": np.array(json.dumps(_scene_dict(self.scene))),
            "scene_source": np.array(str(self.scene.source)),
            "precision": np.array(self.precision),
            "t": np.float64(self.t), "dt": np.float64(self.dt),
            "steps_done": np.int64(self.steps_done), "substeps_taken": np.int64(self.substeps_taken),
            "substeps": np.int64(self.substeps),
            "wind_strength": np.float64(self.wind_strength), "wind_turn": np.float64(self.wind_turn),
        })
        with open(path, "wb") as f:           # np.savez would add .npz to a name without it
            np.savez(f, **data)

    @classmethod
    def load(cls, path, arch: str = "cpu", precision=None, **kwargs):
        """A Simulation continuing the checkpoint at `path` (see save); precision defaults to
        the saved one, and a different one continues from the saved state, rounded."""
        from .scene import Scene
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
        if int(data.get("version", -1)) != CHECKPOINT_VERSION:
            raise ValueError(f"{path}: not a taichi-snow checkpoint (version {CHECKPOINT_VERSION})")
        scene = Scene.from_dict(json.loads(str(data["scene"])), source=str(data["scene_source"]))
        sim = cls(scene, arch=arch, precision=precision or str(data["precision"]), **kwargs)
        fields = sim._fields()
        for key, value in data.items():
            if key.startswith("field:"):
                name = key[len("field:"):]
                if name not in fields:
                    raise ValueError(f"{path}: {name} does not belong to this scene")
                fill(fields[name], value)
        sim.t, sim.dt = float(data["t"]), float(data["dt"])
        sim.steps_done, sim.substeps_taken = int(data["steps_done"]), int(data["substeps_taken"])
        sim.substeps = int(data["substeps"])
        sim.wind_strength, sim.wind_turn = float(data["wind_strength"]), float(data["wind_turn"])
        if sim.watchdog is not None:
            sim.watchdog.update_bound()
        return sim

    # -- reading the state --------------------------------------------------------------------
    def snapshot(self) -> dict:
        """NumPy copies of the state, in metres and m/s; air_kind: 0 free, 1 fixed, 2 building, 3 mover."""
        air = self.air.snapshot()     # air_pos, air_vel, air_force, and the model's own (grid_vel, ...)
        out = {k: air.pop(k) for k in ("air_pos", "air_vel", "air_force")}
        out["air_kind"] = PUBLIC_KIND[self.layout.air_kind[:len(out["air_pos"])]].astype(np.int32)
        ns = self.snow.count
        order = self.snow.order()                 # flakes by their original index
        for name, field in (("snow_pos", self.snow.pos), ("snow_vel", self.snow.vel)):
            out[name] = _by_index(field, order)
        out.update(air)
        if self.cover is not None:   # (m_x, m_z) columns over the footprint, metres
            out["cover_depth"], out["ground_depth"] = self.cover.depths()
            out["cover_base"] = self.cover.base.to_numpy().astype(np.float64)
        return out

    def restore(self, snap: dict):
        """Set positions and velocities from a snapshot (same scene, same particle order)."""
        if len(self.layout.air_pos):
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
        finite = all(bool(np.all(np.isfinite(v))) for v in snap.values() if v.dtype.kind == "f")
        air = self.air.stats(snap)      # air_max_speed, and the model's own (grid_cells, divergence, ...)
        ground, collision, left = (int(x) for x in self.snow.respawned.to_numpy())
        ground -= left                                # (a flake that left respawns as one that landed)
        mean_v = snap["snow_vel"].mean(axis=0) if self.snow.count else np.zeros(3)
        out = {
            "scene": self.scene.name,
            "air_model": self.scene.air.model,
            "steps": self.steps_done,
            "sim_time_s": self.t,                    # the substeps' lengths summed, dt changes and all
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
            "snow_left": left,                      # flakes out through an open side (with their snow)
            "air_max_speed": air.pop("air_max_speed"),
            "drag_b": float(self.snow.b[None]),       # the live b (the scene's, unless changed)
            "features": list(self.features),
            "finite": finite,
            "wall_ms_per_step": self.wall_ms_per_step(),
        }
        out.update(air)
        if self.cover is not None:
            out.update(self._cover_stats(snap))
        return out

    def cover_balance(self) -> dict:
        """The cover's mass balance in quanta (exact integers): `held` on the cover, `carried` by the
        flakes (and lifted, waiting for one), `left`: what the flakes out through an open side took
        with them, `delivered`: the laid snow (initial_depth) and the snowfall's (every flake's first
        load, and the new load of each flake that settled or left; none with snowfall false).
        held + carried + left == delivered."""
        c = self.cover
        renewed, _, out = (int(x) for x in self.snow.respawned.to_numpy())   # (renewed: landed or left)
        carried = self.snow.count * c.fresh if self.erosion is None else self.erosion.carried(self.snow.count)
        laid = c.laid * c.shape[0] * c.shape[1]
        left = int(self.snow.left.to_numpy())
        return {"held": c.quanta_held(), "carried": carried, "left": left,
                "delivered": laid + (self.snow.count + renewed) * c.fresh, "landed": renewed - out, "laid": laid}

    def _cover_stats(self, snap) -> dict:
        """The cover's depths and its mass balance (cover_balance)."""
        c, top = self.cover, snap["cover_depth"]
        b = self.cover_balance()
        held, carried, delivered, landed = b["held"], b["carried"], b["delivered"], b["landed"]
        lifted, blown = (0, 0) if self.erosion is None else (int(x) for x in self.erosion.counts.to_numpy())
        return {
            "cover_mean_depth_m": float(top[c.open].mean()) if c.open.any() else 0.0,
            "cover_max_depth_m": float(max(top.max(), snap["ground_depth"].max())),
            "cover_volume_m3": float(held * c.budget.quantum),
            "cover_mass_kg": float(held * c.budget.quantum * self.scene.cover.density),
            "cover_mass_error": float((held + carried + b["left"] - delivered) / max(delivered, 1)),
            "cover_left_kg": float(b["left"] * c.budget.quantum * self.scene.cover.density),
            "cover_columns": [int(n) for n in c.shape],
            "snow_deposited": landed,
            "snow_eroded": lifted,                  # flakes lifted off the cover by the wind
            "snow_blown": blown,                    # flakes the wind kept from settling, respawned with their snow
        }
