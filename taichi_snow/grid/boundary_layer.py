"""The boundary-layer wind on the grid: its flow rate held by a body force, and rough walls.

A `boundary_layer` wind (wind.py) blows the log law U(y) = speed ln((y + z0)/z0) / ln((height +
z0)/z0) along its direction. On the grid with open sides (`domain.sides: open`):

- `sides` (after the wall stress and the eddies, before the projection): each side face of a fluid
  cell is an inflow where the wind's direction enters through it (the profile's normal component
  imposed), an outflow where it leaves (zero normal gradient: the next face inside, never inward),
  and a symmetry plane (0) where the wind runs along it. The outflow faces then share the
  difference between the inflow's and the outflow's flux (a uniform outward velocity over their
  area), so the projection's Neumann problem is compatible and the domain holds its mass. The faces
  are visited by one thread in a fixed order (a few thousand: serial beats a launch). The lid stays
  a free-slip symmetry plane, so it carries the speed the inflow brings at the top.

With periodic sides:

- the faces start at the profile (no spin-up from rest);
- `hold` (after the wall stress and the eddies, before the projection): a body force, uniform
  over the fluid, keeps the mean of each horizontal component over
  its free faces at the profile's mean over those faces times the direction (a constant flow
  rate, as in a channel driven at constant flux): each substep every free face of u_a moves by
  (target_a - mean_a), the means summed in a fixed order (the same bytes on any thread count);
- `rough`: a wall function. A free face next to a solid across a transverse axis b (the ground
  under the lowest cells, a roof, a building's side, the terrain's cells) feels the log law's
  wall stress at its centre, half a cell h_b / 2 from the wall:

      tau = rho u*^2,  u* = kappa |U_t| / ln((h_b / 2 + z0) / z0),
      du_a/dt = -C_d |U_t| u_a / h_b,  C_d = (kappa / ln((h_b / 2 + z0) / z0))^2,

  with U_t the velocity along the wall (the face's own component and the 4-face mean of the
  other tangential one), integrated implicitly: u_a /= 1 + dt sum_walls C_d |U_t| / h_b, stable
  at any step. The domain's side walls and its lid stay free-slip (the lid is the layer's top, a
  symmetry plane).

So the near-wall shear exists at the few cells per building that real time affords, where a
no-slip wall would need the viscous sublayer resolved.
"""

import numpy as np
import taichi as ti

from .. import runtime
from ..limits import CHUNKS
from ..runtime import fill
from ..physics import log_law, wall_drag

def wall_sides(solid: np.ndarray, face_shapes, periodic):
    """(bits, free), per component a an array over its faces: bits (i32), bit 2 b + s set when the
    face's two cells have solid cells (or, for b = y and s = 0, the ground) next to them on side s
    (0 low, 1 high) of transverse axis b; free (bool), the faces the fluid moves (not a wall face,
    both cells fluid), the only ones with bits."""
    out, frees = [], []
    shape = solid.shape
    for a in range(3):
        fs = face_shapes[a]
        idx = np.stack(np.meshgrid(*[np.arange(n) for n in fs], indexing="ij"), -1).reshape(-1, 3)
        hi_cell = idx.copy()
        lo_cell = idx.copy()
        lo_cell[:, a] -= 1

        def solid_at(c, ground_below=False):
            """Solid at cells c (n, 3): periodic axes wrapped; off a wall axis: the ground (y low) or open."""
            c = c.copy()
            off = np.zeros(len(c), bool)
            ground = np.zeros(len(c), bool)
            for b in range(3):
                if periodic[b]:
                    c[:, b] %= shape[b]
                else:
                    low, high = c[:, b] < 0, c[:, b] >= shape[b]
                    if b == 1:
                        ground |= low
                    off |= low | high
                    c[:, b] = np.clip(c[:, b], 0, shape[b] - 1)
            s = solid[c[:, 0], c[:, 1], c[:, 2]] & ~off
            return s | ground

        inside = np.ones(len(idx), bool)
        if not periodic[a]:
            inside = (idx[:, a] > 0) & (idx[:, a] < shape[a])       # wall faces are not free
        free = inside & ~solid_at(lo_cell) & ~solid_at(hi_cell)
        bits = np.zeros(len(idx), np.int32)
        for b in range(3):
            if b == a:
                continue
            for s, step in ((0, -1), (1, 1)):
                e = np.zeros(3, int)
                e[b] = step
                wall = solid_at(lo_cell + e) & solid_at(hi_cell + e)
                bits |= np.where(free & wall, np.int32(1 << (2 * b + s)), np.int32(0))
        out.append(bits.reshape(fs))
        frees.append(free.reshape(fs))
    return out, frees


@ti.data_oriented
class BoundaryLayer:
    def __init__(self, fluid, wind, source: int, solid: np.ndarray, serial: bool):
        """fluid: the grid's Fluid; wind: the Wind; source: the boundary_layer source's index;
        solid: the static solid cells (bool, the grid's shape), for the free faces and the walls."""
        self.f = fluid
        self.wind = wind
        self.w = int(source)
        self.serial = bool(serial)
        self.cpu = runtime.on_cpu()
        self.height, z0 = wind.law[source]
        self.roughness = z0
        self.cd = tuple(wall_drag(0.5 * h, z0) for h in fluid.h)   # across each axis' wall
        shapes = fluid.face_shapes
        self.walls = tuple(runtime.field(ti.i32, s) for s in shapes)
        bits, frees = wall_sides(solid, shapes, fluid.periodic)
        self.free_count = []
        self.shape_mean = []   # per component: the profile's mean over its free faces, U / speed
        for a in range(3):
            fill(self.walls[a], bits[a])
            free = frees[a]
            y = (np.arange(shapes[a][1]) + (0.0 if a == 1 else 0.5)) * fluid.h[1]
            prof = np.broadcast_to(log_law(y, self.height, self.roughness)[None, :, None], shapes[a])
            self.free_count.append(int(free.sum()))
            self.shape_mean.append(float(prof[free].mean()) if free.any() else 0.0)
        self.open = fluid.open_sides
        self.held = () if self.open else tuple(a for a in (0, 2) if self.free_count[a] > 0)
        self.chunk_len = tuple(-(-max(1, int(np.prod(shapes[a]))) // CHUNKS) for a in range(3))
        self.partial = runtime.field(float, (3, CHUNKS))
        self.mean = runtime.field(float, 3)

    def initial_faces(self, speed_direction) -> list:
        """The faces' start: the profile along the direction on every free face (NumPy, per component)."""
        out = []
        for a in range(3):
            fs = self.f.face_shapes[a]
            y = (np.arange(fs[1]) + (0.0 if a == 1 else 0.5)) * self.f.h[1]
            u = np.broadcast_to(log_law(y, self.height, self.roughness)[None, :, None] * speed_direction[a], fs)
            out.append(np.ascontiguousarray(u))
        return out

    # -- the phases ----------------------------------------------------------------------------
    @ti.func
    def hold(self, t, dt, sub, step):
        """Every free face of u_0 and u_2 moved by (target - mean): the profile's flow rate held."""
        f = self.f
        g = self.wind.source(self.w, t)
        for a in ti.static(self.held):
            n = ti.static(f.face_shapes[a])
            L = ti.static(self.chunk_len[a])
            total = ti.static(n[0] * n[1] * n[2])
            if ti.static(self.cpu):      # CHUNKS fixed runs, each serial, added in order
                for v in range(CHUNKS * runtime.CPU_BLOCK):
                    if v % runtime.CPU_BLOCK == 0:
                        c = v // runtime.CPU_BLOCK
                        s = 0.0
                        for k in range(c * L, ti.min((c + 1) * L, total)):
                            I = ti.Vector([k // (n[1] * n[2]), (k // n[2]) % n[1], k % n[2]])
                            if f.face_free(a, I):
                                s += f.u[a][I]
                        self.partial[a, c] = s
            else:
                for _ in range(1):
                    for c in range(CHUNKS):
                        self.partial[a, c] = 0.0
                for I in ti.grouped(ti.ndrange(*n)):
                    if f.face_free(a, I):
                        self.partial[a, 0] += f.u[a][I]
            for _ in range(1):
                s = 0.0
                for c in range(CHUNKS):
                    s += self.partial[a, c]
                self.mean[a] = g[a] * ti.static(self.shape_mean[a]) - s * ti.static(1.0 / self.free_count[a])
            ti.loop_config(serialize=self.serial)
            for I in ti.grouped(ti.ndrange(*n)):
                if f.face_free(a, I):
                    f.u[a][I] = f.u[a][I] + self.mean[a]

    @ti.func
    def side_face(self, a: ti.template(), end: ti.template(), j, k):
        """Side face (a, end) at (y index j, index k along the other horizontal axis): the face's
        index, its fluid cell's index and whether that cell is fluid."""
        c = ti.static(2 - a)
        I = ti.Vector([0, 0, 0])
        I[1], I[c] = j, k
        I[a] = end * ti.static(self.f.shape[a])
        cell = I
        cell[a] = end * ti.static(self.f.shape[a] - 1)
        return I, self.f.cell_fluid(cell)

    @ti.func
    def sides(self, t, dt, sub, step):
        """The open sides' inflow, outflow and symmetry faces, the outflow's flux balanced to the inflow's."""
        f = self.f
        g = self.wind.source(self.w, t)
        eps = 1e-6 * g.norm()
        for _ in range(1):                     # one thread: the sums in a fixed order
            q_in, q_out, a_out = 0.0, 0.0, 0.0
            for a in ti.static((0, 2)):
                c = ti.static(2 - a)
                area = ti.static(f.h[1] * f.h[c])
                for end in ti.static((0, 1)):
                    s = ti.static(2 * end - 1)           # the outward normal's sign
                    inward = -s * g[a]
                    for j, k in ti.ndrange(f.shape[1], f.shape[c]):
                        I, fluid = self.side_face(a, end, j, k)
                        v = 0.0
                        if fluid:
                            if inward > eps:            # inflow: the profile
                                v = g[a] * self.wind.profile(self.w, (j + 0.5) * ti.static(f.h[1]))
                                q_in += -s * v * area
                            elif inward < -eps:         # outflow: the next face in, never inward
                                J = I
                                J[a] = 1 + end * ti.static(f.shape[a] - 2)
                                o = 0.0
                                if f.face_free(a, J):
                                    o = ti.max(s * f.u[a][J], 0.0)
                                v = s * o
                                q_out += o * area
                                a_out += area
                        f.u[a][I] = v
            if a_out > 0.0:
                d = (q_in - q_out) / a_out
                for a in ti.static((0, 2)):
                    c = ti.static(2 - a)
                    for end in ti.static((0, 1)):
                        s = ti.static(2 * end - 1)
                        if s * g[a] > eps:
                            for j, k in ti.ndrange(f.shape[1], f.shape[c]):
                                I, fluid = self.side_face(a, end, j, k)
                                if fluid:
                                    f.u[a][I] = f.u[a][I] + s * d

    @ti.func
    def rough(self, t, dt, sub, step):
        """The wall function on the faces next to the ground and the solids (implicit)."""
        f = self.f
        for a in ti.static(range(3)):
            ti.loop_config(serialize=self.serial)
            for I in ti.grouped(ti.ndrange(*f.face_shapes[a])):
                bits = self.walls[a][I]
                if bits != 0:
                    v = f.face_velocity(a, I)
                    rate = 0.0
                    for b in ti.static(range(3)):
                        if ti.static(b != a):
                            if bits & ti.static(3 << (2 * b)):
                                c = ti.static(3 - a - b)            # the other tangential axis
                                speed = ti.sqrt(v[a] * v[a] + v[c] * v[c])
                                n_walls = ((bits >> (2 * b)) & 1) + ((bits >> (2 * b + 1)) & 1)
                                rate += n_walls * ti.static(self.cd[b] / f.h[b]) * speed
                    f.u[a][I] = f.u[a][I] / (1.0 + dt * rate)

    def phases(self, Phase) -> list:
        """The wall stress, then the hold (so the substep ends at the profile's flow rate), or on open
        sides the inflow and the balanced outflow."""
        out = [Phase("rough walls", "air", self.rough,
                     "u_a /= 1 + dt C_d |U_t| / h: the log law's wall stress at the first cell")]
        if self.open:
            out.append(Phase("open sides", "air", self.sides,
                             "inflow faces at the profile, outflow faces at the next face in, their flux balanced"))
        elif self.held:
            out.append(Phase("layer hold", "air", self.hold,
                             "u_a += target_a - mean_a on free faces (the log law's flow rate, a uniform body force)"))
        return out
