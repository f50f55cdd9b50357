"""The snow: each flake falls under gravity and the drag of the air (docs/model.md 2.11-2.12), meets
the solids and the ground (or the cover), and respawns; its reaction on the air (2.13) is given to
the air as it goes.

`flake` is the model in order, one named step each: the air it feels (`air.sample`), `drag`
(2.11), its reaction (`air.deposit`), `move` (2.12), `collide`, `land` and `respawn`. Which air
runs is the air's business (air/base.py): the snow asks only the interface, and the feature
switches (`ti.static`) sit inside the steps they switch.

The flakes are kept sorted by cell (a counting sort every SORT_EVERY steps), so that flakes next
in memory query the same air; `id` follows each flake, so snapshots, respawn randomness and the
watchdog's report name flakes by their original index, whatever the order in memory.
"""
import numpy as np
import taichi as ti

from . import runtime
from .bins import Bins, wrap
from .cover.erosion import BLOWN, SETTLE
from .cover.surface import LOW, TOP
from .physics import GRAVITY, log_law, scene_drag, scene_sigma
from .rng import uniform3
from .runtime import fill

SORT_EVERY = 16     # steps between counting sorts of the flakes (docs/results/speed.md)
DRAG_NS = 150       # per flake and step, ~27 air candidates (for choosing serial loops)
EXP_SERIES = 1e-6   # stable: below this k dt, (1 - exp(-k dt)) / k is taken as dt (its limit)
TINY_WEIGHT = 1e-30  # stable: a flake with no air in reach divides by this, not by 0


@ti.data_oriented
class Snow:
    force_atomic = False      # tests: run the GPU's atomic reaction sums on the CPU

    def __init__(self, scene, layout, air, cfg, cover=None, erosion=None, solids=None, wind=None):
        self.count = scene.snow.count
        self.air = air                                  # the air model (air/base.py)
        self.size = tuple(float(s) for s in scene.domain.size)
        self.periodic = tuple(cfg.periodic)
        self.open = scene.domain.sides == "open"        # a flake out through a side is gone with its snow
        self.seed = int(scene.seed)
        self.sigma = scene_sigma(scene)
        self.cover = cover                              # the snow cover (cover/surface.py), or None
        self.covers = cover is not None                 # then the cover, not the air, meets the boxes
        self.erosion = erosion                          # the wind lifting the cover (cover/erosion.py), or None
        self.erodes = erosion is not None
        self.solids = solids                            # mesh buildings and terrain (geometry/field.py), or None
        self.meshes = solids is not None and solids.meshes
        self.terrain = solids is not None and solids.terrain
        self.stable = cfg.stable                        # exact drag and reaction
        self.serial = runtime.serial(self.count, DRAG_NS)
        self.atomic = Snow.force_atomic or cfg.atomic   # the air's reaction sums by atomics (a GPU)
        n = max(1, self.count)
        self.pos = runtime.vector(3, float, n)
        self.vel = runtime.vector(3, float, n)
        self.id = runtime.field(ti.i32, n)                   # original index of the flake at each slot
        self.sorts = air.sort_cell is not None and self.count > 1
        if self.sorts:     # by the air's cells (its neighbour bins, or the grid's cells)
            self.bins = Bins(self.pos, self.count, self.size, air.sort_cell, cfg.periodic)
            self.tmp_vec = runtime.vector(3, float, n)
            self.tmp_id = runtime.field(ti.i32, n)
        else:
            self.bins = None
        self.b = runtime.field(float, ())
        self.alpha_b = runtime.field(float, ())
        # b dt and alpha_b b dt, made once per substep before the loops that use them: fast_math
        # lets the compiler regroup a product of loop invariants (b * w * dt as (b * dt) * w), and
        # how it does depends on the kernel around it, so the fused and the profiled step would
        # part in the last bit. A product read from a field has one grouping.
        self.rate_dt = runtime.vector(2, float, ())
        self.uniform_drag = runtime.vector(2, float, ())   # (e, frac) of exact_drag at k = b sigma, per substep
        # under a boundary-layer wind a flake starts (and starts again) moving with the layer's wind
        # at its height, as snow that falls into the domain from above does: at rest, every new flake
        # would take the wind's momentum from the air where it spawns (measured: with the drift
        # scene's snow that slowed the layer's top, and the flow rate's hold sped up its ground)
        self.wind = wind
        layer = [k for k, on in enumerate(wind.layered) if on] if wind is not None else []
        self.layer = layer[0] if layer else -1
        self.layered = bool(layer)
        self.layer_wind = runtime.vector(3, float, ())      # the layer's wind at its height this substep
        self.respawned = runtime.field(ti.i32, 3)           # [ground, collision, left through an open side]
        self.left = runtime.field(ti.i64, ())               # quanta of snow the flakes that left carried
        self.spawn_lo = runtime.vector(3, float, ())
        self.spawn_hi = runtime.vector(3, float, ())
        self.b0 = scene_drag(scene)
        fill(self.b, self.b0)
        fill(self.alpha_b, scene.snow.reaction)
        fill(self.spawn_lo, scene.snow.spawn.min)
        fill(self.spawn_hi, scene.snow.spawn.max)
        if self.count:
            fill(self.pos, layout.snow_pos)
            vel = np.tile(self.respawn_velocity(), (self.count, 1))
            if self.layered:
                w = scene.wind[self.layer]
                along = w.speed * np.asarray(w.direction, float) * log_law(layout.snow_pos[:, 1], w.height, w.roughness)[:, None]
                vel[:, [0, 2]] += along[:, [0, 2]]
            fill(self.vel, vel)
            fill(self.id, np.arange(self.count, dtype=np.int32))
        self.watchdog = None    # the Watchdog, which attaches itself: it checks each flake in this pass
        # the per-chunk sums the flakes add their reaction into (the air's), or None
        self.sums = air.couple(self)
        self.sums_reaction = self.sums is not None

    @property
    def checked(self) -> bool:
        """Whether a watchdog checks the flakes in this pass (compiled in)."""
        return self.watchdog is not None

    def respawn_velocity(self):
        """A new flake starts at its still-air fall speed, g / (b sigma)."""
        b = self.b0
        return np.array([0.0, -GRAVITY / (b * self.sigma) if b > 0 else 0.0, 0.0])

    # The phase: a ti.func of (t, dt, sub, step), run by step.phases().
    @ti.func
    def advance(self, t, dt, sub, step):
        """Every flake's substep (flake). With the reaction on, the flakes run chunk by chunk, so
        that their sums into the air keep a fixed order (chunk_sums.py)."""
        if ti.static(self.layered):
            self.layer_wind[None] = self.wind.source(self.layer, t)
        if ti.static(self.stable):
            self.rate_dt[None] = ti.Vector([self.b[None] * dt, self.alpha_b[None] * self.b[None] * dt])
            if ti.static(self.air.uniform):   # k = b sigma is the same for every flake: its exp once
                self.uniform_drag[None] = self.exact_drag(self.b[None] * self.sigma, self.rate_dt[None][0] * self.sigma, dt)
        if ti.static(self.checked):
            self.watchdog.begin_flakes(step)
        if ti.static(self.sums_reaction):
            self.sums.run(self.count, self.flake, sub, dt)
        else:
            ti.loop_config(serialize=self.serial)
            for i in range(self.count):
                self.flake(i, sub, dt)

    @ti.func
    def flake(self, i, sub, dt):
        """One flake's substep: the model, in order."""
        p0, u0 = self.pos[i], self.vel[i]
        s = self.air.sample(i, p0, u0, sub)               # the air it feels
        u = self.drag(u0, s, dt)                          # (2.11)
        self.air.deposit(i, s, u - u0 - ti.Vector([0.0, -GRAVITY, 0.0]) * dt)   # (2.13): the drag's impulse
        p = self.air.displace(i, p0, s, sub, dt)          # the air's unresolved eddies
        p, u = self.move(p, u, dt)                        # (2.12)
        hit = self.collide(p, s)
        ground, hit, blown, p, u = self.land(i, sub, p0, p, u, hit)
        if ground or hit or blown:
            p, u = self.respawn(i, sub, ground, hit)
        self.pos[i] = p
        self.vel[i] = u
        self.check(i, p, u)

    @ti.func
    def outside(self, p) -> bool:
        """Out through an open side (x or z)."""
        return p[0] < 0.0 or p[0] > self.size[0] or p[2] < 0.0 or p[2] > self.size[2]

    @ti.func
    def leave(self, i):
        """A flake out through an open side: counted, its snow with it (the budget's `left`); it then
        respawns as one that landed, with new snow."""
        ti.atomic_add(self.respawned[2], 1)
        if ti.static(self.covers):
            load = self.cover.fresh
            if ti.static(self.erodes):
                load = self.erosion.load_of(self.id[i])
            ti.atomic_add(self.left[None], ti.cast(load, ti.i64))

    @ti.func
    def check(self, i, p, u):
        """The watchdog's checks of the flake's new state (finite, inside, under the speed bound),
        here where the pass holds it, not in a scan of their own (watchdog.py)."""
        if ti.static(self.checked):
            self.watchdog.flake(i, p, u)

    @ti.func
    def drag(self, u, s, dt):
        """(2.11) du/dt = -b sum_j (u - u_j) w2 + g, from the air's sums s (su = sum w u_j, sw = sum w):
        explicit (paper), or integrated exactly over dt toward su / sw (stable; exact_drag)."""
        g = ti.Vector([0.0, -GRAVITY, 0.0])
        if ti.static(self.stable and self.air.uniform):   # the wind itself is the drag's target
            if s.mu > 0.0:                               # heavy snow around it (the air's EXCHANGE_FROM)
                u = self.exchange(u, s, dt)
            else:
                ef = self.uniform_drag[None]
                u = u + (s.wind - u) * ef[0] + g * ef[1]
        elif ti.static(self.stable):
            ef = self.exact_drag(self.b[None] * s.sw, self.rate_dt[None][0] * s.sw, dt)
            u_air = s.su / ti.max(s.sw, TINY_WEIGHT)
            u = u + (u_air - u) * ef[0] + g * ef[1]
        else:
            u = u + dt * (-self.b[None] * (u * s.sw - s.su) + g)
        return u

    @ti.func
    def exchange(self, u, s, dt):
        """The drag integrated exactly for the flake and the air it shares with the snow around it
        (the snow's mass mu times the air's there, s.mu): the two relax toward their common velocity
        at k (1 + mu), k = b sigma, while gravity pulls the snow, momentum kept:
            w = u - U -> w e' + g frac',  e' = exp(-k (1 + mu) dt),
            du = (mu g dt + w' - w) / (1 + mu),
        so the air, given the impulse back (deposit), never overshoots the snow however heavy the
        snow is (an explicit response of the air to each flake's exact drag grows without bound once
        mu (1 - exp(-k dt)) passes 1). mu -> 0 is the drag toward a fixed wind."""
        g = ti.Vector([0.0, -GRAVITY, 0.0])
        k = self.b[None] * self.sigma * (1.0 + s.mu)
        ef = self.exact_drag(k, self.rate_dt[None][0] * self.sigma * (1.0 + s.mu), dt)
        w = u - s.wind
        w1 = w * (1.0 - ef[0]) + g * ef[1]
        return u + (g * (s.mu * dt) + w1 - w) / (1.0 + s.mu)

    @ti.func
    def exact_drag(self, k, x, dt):
        """du/dt = -k (u - u_air) + g integrated exactly over dt (x = k dt): u += (u_air - u) e +
        g frac, with e = 1 - exp(-k dt) and frac = e / k (-> dt as k -> 0)."""
        e = -ti.math.exp(-x) + 1.0
        frac = dt
        if x > EXP_SERIES:
            frac = e / k
        return ti.Vector([e, frac])

    @ti.func
    def move(self, p, u, dt):
        """(2.12) r += u dt, then the domain's sides: a periodic axis wraps, a wall stops the flake
        against it (an open side lets it out: land() counts it as gone), and the top holds it under the lid."""
        p = p + u * dt
        for a in ti.static(range(3)):
            if ti.static(self.periodic[a]):
                p[a] = wrap(p[a], self.size[a])
            elif ti.static(a != 1 and not self.open):
                if p[a] < 0.0 or p[a] > self.size[a]:
                    p[a] = ti.min(ti.max(p[a], 0.0), self.size[a])
                    u[a] = 0.0
        if p[1] > self.size[1]:
            p[1] = self.size[1]
            u[1] = ti.min(u[1], 0.0)
        return p, u

    @ti.func
    def collide(self, p, s):
        """Whether the flake at p hit a solid: the air's (boxes, walls, movers), or a mesh building's
        surface (with a cover, the cover meets the boxes and the meshes instead: land)."""
        hit = self.air.solid_at(p, s)
        if ti.static(self.meshes and not self.covers):
            hit = hit or self.solids.distance(p) < 0.0
        return hit

    @ti.func
    def land(self, i, sub, p0, p, u, hit):
        """Under the ground (flat, or the terrain's), or with a cover: the roof, box face or snow
        surface it touches on its way from p0 (cover/surface.py), where it settles, is lifted or
        blown on by the wind (cover/erosion.py). Returns (ground, hit, blown, p, u). Out through an
        open side it has left (leave): ground, so that it respawns with new snow."""
        gone = False
        if ti.static(self.open):
            gone = self.outside(p)
            if gone:
                self.leave(i)
        floor = 0.0
        if ti.static(self.terrain):
            floor = self.solids.ground(p[0], p[2])
        ground = p[1] < floor
        blown = False
        if ti.static(self.covers):
            ground = False
            if not hit and not gone:
                where, c, side = 0, ti.Vector([0, 0]), 0
                where, c, side, p, u = self.cover.touch(p0, p, u)
                hit = side > 0
                if where != 0:
                    fate = SETTLE
                    if ti.static(self.erodes):    # the wind may keep it from settling
                        if where == TOP:          # (the sheltered ground under a roof keeps what lands)
                            fate, p, u = self.erosion.fate(self.id[i], sub, c, p, u)
                    if fate == SETTLE:
                        load = self.cover.fresh             # the quanta of snow it brings down
                        if ti.static(self.erodes):
                            load = self.erosion.load_of(self.id[i])
                        self.cover.deposit(p, c, load, where == LOW)
                        ground = True
                    blown = fate == BLOWN
        if gone:
            ground, hit, blown = True, False, False
        return ground, hit, blown, p, u

    @ti.func
    def respawn(self, i, sub, ground, hit):
        """A flake that landed, hit or left starts again in the spawn box at its still-air fall speed
        (and under a boundary-layer wind, the layer's wind at its height); one blown on by the wind
        too, keeping its snow. Counted as [ground, collision] (one that left, as ground)."""
        if ground or hit:
            ti.atomic_add(self.respawned[1 - ti.cast(ground, ti.i32)], 1)
        if ti.static(self.erodes):
            if ground:                          # a new flake brings new snow; one blown on keeps its own
                self.erosion.renew(self.id[i])
        vy0 = 0.0
        if self.b[None] > 0:
            vy0 = -GRAVITY / (self.b[None] * self.sigma)
        lo, hi = self.spawn_lo[None], self.spawn_hi[None]
        p = lo + uniform3(self.id[i], sub, 1, self.seed) * (hi - lo)
        u = ti.Vector([0.0, vy0, 0.0])
        if ti.static(self.layered):
            g = self.layer_wind[None] * self.wind.profile(self.layer, p[1])
            u = ti.Vector([g[0], vy0, g[2]])
        return p, u

    # -- keeping the flakes in cell order, for locality ------------------------------------------
    def sort(self):
        """Counting-sort the flakes by cell (stable, so deterministic)."""
        if self.sorts:
            self.bins.build()
            for f, tmp in ((self.pos, self.tmp_vec), (self.vel, self.tmp_vec), (self.id, self.tmp_id)):
                self.bins.reorder(f, tmp)
            self.air.sorted()

    def order(self):
        """The original index of the flake in each slot."""
        return self.id.to_numpy()[: self.count]

    def max_speed(self) -> float:
        return runtime.max_norm(self.vel, self.count)
