"""The one interface of the air models: what the snow, the cover, the step and the readouts ask of
an air, whichever runs (`air.model`: particles, grid or none).

An air model is a `ti.data_oriented` class that subclasses `AirModel` and is registered in
air/__init__.py. The rest of the project calls only the members below; none of it asks which
model runs.

For the flake (ti.funcs, called once per flake and substep from snow.Snow.flake):
  - `sample(i, p, v, sub) -> Sample`: the air that flake i at p (velocity v, before this substep)
    drags against: `su` = sum_j w_j u_j and `sw` = sum_j w_j (2.11), so that the drag's target is
    su / sw; `wind`, the air's velocity itself where the model has it without dividing (then
    `uniform` is True: sw is the same for every flake); `hit`, whether solid air is within the
    collision distance; `idx`, `frac`, the model's interpolation stencil, handed back to `deposit`;
    `mu`, the snow's mass over the air's around the flake where the air integrates the exchange
    with the flakes exactly (the grid under the stable integrator; else 0, see snow.Snow.exchange).
  - `deposit(i, s, J)`: flake i's reaction (2.13), its velocity change J by the drag alone, given
    back to the air (the particle air sums it over the same pairs inside `sample` instead).
  - `solid_at(p, s) -> bool`: whether a flake that moved to p collides with a solid (a building,
    a wall, a mover), as this air sees the solids.
  - `displace(i, p, s, sub, dt)`: the flake at p, whose `sample` was s, moved by the air's
    unresolved eddies (p itself unless `disperses`).
For the cover's erosion:
  - `near_wind(p)`: the horizontal wind speed at p, over the snow's surface (a ti.func);
    `near_height`, how high over the surface it is read, m; `near_cell`, the (x, z) spacing
    the air resolves, m (the wind map is no finer).
For the step:
  - `phases()`: the air's phases before the snow; `reaction_phases()`: after the snow and the
    cover (the reaction applied); `couple(snow)`: called once by the snow, returns the per-chunk
    sums its flakes add their reaction into (chunk_sums.ChunkSums), or None.
  - `sort_cell`: the cell by which the flakes are sorted for locality, or None (not sorted);
    `sorted()`: called (host) after each sort, for what the air keeps of the flakes' order;
    `needs_sort()`: whether the next step sorts the flakes whatever SORT_EVERY says (host).
  - `substeps(dt, stable) -> int`: the least substeps this air needs for a step of dt;
    `max_speed()`: its fastest speed now, m/s.
For the readouts:
  - `snapshot() -> dict`, `stats(snap) -> dict`, `fields() -> dict` (the checkpoint's fields);
    `readout()`: one line for the window's panel; `wind_field()`: the wind on cells for the
    renderers' arrows, or None (`has_wind_field` says which without computing it);
  - `particles()`: the air's particles `(pos, vel, count, moving)` (the watchdog scans them, the renderers draw them), or None;
    `watched_faces()`: a tuple of face fields, or (); `describe(index)`: a failing face's name;
  - `wave_alpha()`: the live repulsion strength for the speed bound (the particle air's), or None;
    `cfl_cell`: the cell of the stable step's CFL limit, m; `speed_now`: the speed substeps() saw.
"""
import numpy as np
import taichi as ti


def sample_type():
    """The struct that `sample` returns (made after ti.init, in the runtime's precision)."""
    return ti.types.struct(su=ti.types.vector(3, float), sw=float, wind=ti.types.vector(3, float), hit=ti.i32,
                           idx=ti.types.matrix(3, 6, ti.i32), frac=ti.types.matrix(3, 3, float), mu=float)


@ti.func
def in_boxes(boxes: ti.template(), p):
    """Whether p lies in one of the boxes [(lo, hi), ...] (static)."""
    hit = False
    for k in ti.static(range(len(boxes))):
        lo, hi = ti.static(boxes[k])
        if lo[0] <= p[0] <= hi[0] and lo[1] <= p[1] <= hi[1] and lo[2] <= p[2] <= hi[2]:
            hit = True
    return hit


class AirModel:
    """Defaults for the members an air model may leave out; see the module's doc for the contract."""
    name = "?"
    uniform = False        # sample's sw is the same for every flake and its `wind` is the air's velocity
    disperses = False      # displace() moves flakes
    sort_cell = None
    has_wind_field = False  # wind_field() gives the wind on cells
    sums = None            # the snow's reaction sums (couple)
    speed_now = 0.0        # the fastest speed at the last substeps() call, m/s

    def make_sample(self):
        self.Sample = sample_type()

    @ti.func
    def empty_sample(self, su, sw):
        return self.Sample(su=su, sw=sw, wind=ti.Vector([0.0, 0.0, 0.0]), hit=0,
                           idx=ti.Matrix.zero(ti.i32, 3, 6), frac=ti.Matrix.zero(float, 3, 3), mu=0.0)

    @ti.func
    def deposit(self, i, s, J):
        pass

    @ti.func
    def displace(self, i, p, s, sub, dt):
        return p

    def couple(self, snow):
        self.snow = snow
        return None

    def sorted(self):
        pass

    def needs_sort(self) -> bool:
        return False

    def phases(self) -> list:
        return []

    def reaction_phases(self) -> list:
        return []

    def substeps(self, dt, stable) -> int:
        return 1

    def max_speed(self) -> float:
        return 0.0

    def wave_alpha(self):
        """The live repulsion strength, for the watchdog's speed bound (None: no repulsion)."""
        return None

    @property
    def cfl_cell(self) -> float:
        return self.spacing

    def snapshot(self) -> dict:
        return {"air_pos": np.zeros((0, 3)), "air_vel": np.zeros((0, 3)), "air_force": np.zeros((0, 3))}

    def stats(self, snap) -> dict:
        return {"air_max_speed": 0.0}

    def fields(self) -> dict:
        return {}

    def particles(self):
        return None

    def wind_field(self):
        """{"grid_vel", "grid_solid"}: the wind on cells, for the renderers' arrows (has_wind_field), or None."""
        return None

    def readout(self) -> str:
        """One line for the window's panel."""
        return f"air: {self.name}"

    def watched_faces(self):
        return ()

    def describe(self, index) -> str:
        return f"air {index}"
