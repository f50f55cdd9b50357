"""The grid fluid (taichi_snow/grid): projection, pressure against a direct solve, advection
accuracy, viscosity against the analytic decay, solids, and thread-count independence."""
import hashlib
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import taichi as ti
from taichi_snow import runtime
from taichi_snow.grid import levels as levels_mod
from taichi_snow.grid import pressure as pressure_mod
from taichi_snow.grid.fluid import Fluid, grid_shape

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(autouse=True)
def _cpu():
    runtime.ensure("cpu", "f32")


def make(shape, size, periodic, **kw):
    with runtime.arena():
        f = Fluid(shape, size, periodic, **kw)
    return f


def set_faces(f, faces):
    for a in range(3):
        f.u[a].from_numpy(np.ascontiguousarray(faces[a], dtype=np.float32))


def block_mask(shape):
    m = np.zeros(shape, np.int32)
    nx, ny, nz = shape
    m[nx // 3: nx // 2 + 1, : ny // 2, nz // 3: nz // 2 + 1] = 1
    return m


def random_faces(f, seed):
    rng = np.random.default_rng(seed)
    return [rng.standard_normal(s) for s in f.face_shapes]


def direct_projection(f, faces, solid):
    """The projected faces by a sparse direct solve of the same discrete Poisson problem."""
    n = f.shape
    idx = np.arange(np.prod(n)).reshape(n)
    fluid = solid == 0
    rows, cols, vals = [], [], []
    div = np.zeros(n)
    for a in range(3):
        u = faces[a]
        hi = np.roll(u, -1, axis=a) if f.periodic[a] else np.take(u, range(1, n[a] + 1), axis=a)
        div += (hi - np.take(u, range(n[a]), axis=a)) / f.h[a]
        # open faces between cell I - e_a and I
        lo_idx = np.roll(idx, 1, axis=a)
        lo_fluid = np.roll(fluid, 1, axis=a)
        open_ = fluid & lo_fluid
        if not f.periodic[a]:
            sl = [slice(None)] * 3
            sl[a] = 0
            open_[tuple(sl)] = False
        if f.periodic[a] and n[a] == 1:
            open_[:] = False
        c = 1.0 / f.h[a] ** 2
        i, j = idx[open_], lo_idx[open_]
        rows += [i, j, i, j]
        cols += [i, j, j, i]
        vals += [np.full(i.size, c), np.full(i.size, c), np.full(i.size, -c), np.full(i.size, -c)]
    N = idx.size
    A = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(N, N))
    act = np.flatnonzero(np.asarray(A.diagonal()) > 0)
    Aa = A[act][:, act]
    b = -div.ravel()[act]
    b -= b.mean()
    # pin the null space: one connected region here, so phi[0] = 0 fixes it
    Aa = Aa.tolil()
    Aa[0, :] = 0
    Aa[0, 0] = 1.0
    b[0] = 0.0
    phi = np.zeros(N)
    phi[act] = spla.spsolve(Aa.tocsr(), b)
    phi = phi.reshape(n)
    out = []
    for a in range(3):
        u = faces[a].copy()
        lo = np.roll(phi, 1, axis=a)
        grad = (phi - lo) / f.h[a]
        free = fluid & np.roll(fluid, 1, axis=a)
        if not f.periodic[a]:
            g = np.zeros(f.face_shapes[a])
            fr = np.zeros(f.face_shapes[a], bool)
            sl = [slice(None)] * 3
            sl[a] = slice(1, n[a])
            g[tuple(sl)] = np.take(grad, range(1, n[a]), axis=a)
            fr[tuple(sl)] = np.take(free, range(1, n[a]), axis=a)
            grad, free = g, fr
        u[free] -= grad[free]
        out.append(u)
    return out


@pytest.mark.parametrize("periodic", [(True, False, True), (False, False, False)])
def test_projection_meets_tolerance_with_solids(periodic):
    shape = (12, 8, 10)
    f = make(shape, (12.0, 6.0, 10.0), periodic, tolerance=1e-3, max_iterations=300)
    f.solid.from_numpy(block_mask(shape))
    set_faces(f, random_faces(f, 1))
    f._enforce()
    before = f.divergence()[0]
    n = f.project()
    dmax, drms = f.divergence()
    assert before > 1.0
    assert 0 < n < 300
    assert dmax <= 1e-3 * 1.05, (dmax, n)
    assert drms <= dmax


def test_pressure_equals_direct_sparse_solve():
    shape = (12, 8, 10)
    periodic = (True, False, True)
    f = make(shape, (12.0, 6.0, 10.0), periodic, tolerance=1e-5, max_iterations=500)
    solid = block_mask(shape)
    f.solid.from_numpy(solid)
    set_faces(f, random_faces(f, 2))
    f._enforce()
    err, scale, _ = projected_error(f, solid)
    assert err <= 2e-4 * scale, err


def projected_error(f, solid):
    """max |projected - direct| over the faces the solve sets, and the scale of the faces."""
    faces = f.faces_numpy()
    want = direct_projection(f, faces, solid)
    n = f.project()
    got = f.faces_numpy()
    err = 0.0
    for a in range(3):   # faces inside a solid are sampling ghosts, not part of the solve
        inside = (solid != 0) & (np.roll(solid, 1, axis=a) != 0)
        if not f.periodic[a]:
            inside = np.concatenate([inside, np.take(inside, [0], axis=a) & False], axis=a)
        err = max(err, np.abs(got[a] - want[a])[~inside].max())
    return err, max(np.abs(w).max() for w in want), n


def test_one_launch_solve_rebuilds_coefficients_when_solids_move():
    shape = (12, 8, 10)
    f = make(shape, (12.0, 6.0, 10.0), (True, False, True), tolerance=1e-5, max_iterations=500)
    assert f.pressure.one
    for shift, seed in ((0, 3), (4, 4)):     # the block moves 4 cells along x between the solves
        solid = np.roll(block_mask(shape), shift, axis=0)
        f.solid.from_numpy(solid)
        set_faces(f, random_faces(f, seed))
        f._enforce()
        err, scale, n = projected_error(f, solid)
        assert 0 < n < 500
        assert err <= 2e-4 * scale, (shift, err)


@pytest.mark.parametrize("shape,periodic", [((10, 6, 14), (True, False, True)), ((12, 8, 10), (False, False, False))])
def test_each_launch_strategy_solves_the_poisson_problem(shape, periodic):
    """The MGPCG's two launch strategies (one serial launch; host-iterated kernels) each meet the
    tolerance and match a sparse direct solve of the same problem, and they agree with each other.
    (10, 6, 14) periodic in x and z has odd periodic axes on its coarse levels, where red-black does
    not hold (serial sweeps, the full residual restricted); (12, 8, 10) has walls on every side."""
    tol = 1e-5
    out = []
    for one_launch in (True, False):
        with runtime.arena():
            f = Fluid(shape, tuple(float(n) for n in shape), periodic, tolerance=tol, max_iterations=500)
            f.pressure = pressure_mod.Pressure(f, tol, 500, "mg", one_launch=one_launch)
        assert f.pressure.one == one_launch and f.pressure.levels == 3
        solid = block_mask(shape)
        f.solid.from_numpy(solid)
        set_faces(f, random_faces(f, 6))
        f._enforce()
        err, scale, n = projected_error(f, solid)
        assert 0 < n < 500
        assert f.projected_divergence()[0] <= tol
        assert f.divergence()[0] <= 1.05 * tol
        assert err <= 2e-4 * scale, (one_launch, err)
        out.append((n, f.faces_numpy()))
    (n1, a), (n2, b) = out
    assert abs(n1 - n2) <= 1, (n1, n2)
    assert max(np.abs(x - y).max() for x, y in zip(a, b)) <= 2e-4 * scale


def test_flat_levels_list_each_cell_once_with_its_parent_and_children():
    """levels.flat_layout: colours in contiguous runs, neighbours wrapped or clamped, each fine cell
    a child of its parent exactly once, the children ascending (the gathers' order)."""
    shape, periodic = (10, 6, 14), (True, False, True)
    shapes = levels_mod.level_shapes(shape)
    assert shapes == [(10, 6, 14), (5, 3, 7), (3, 2, 4)]
    lay = levels_mod.flat_layout(shapes, periodic)
    off, mid, nb, par, kids, order = lay["off"], lay["mid"], lay["nb"], lay["par"], lay["kids"], lay["order"]
    assert list(off) == [0, 840, 945, 969] and list(lay["colourable"]) == [1, 0, 0]
    assert sorted(order.ravel()) == list(range(840))
    I = np.indices(shape)
    colour = (I[0] + I[1] + I[2]) & 1
    assert (order[colour == 0] < mid[0]).all() and (order[colour == 1] >= mid[0]).all()
    assert (lay["cell"][order.ravel()] == I.reshape(3, -1).T).all()
    assert nb[order[9, 0, 0]][0] == order[0, 0, 0] and nb[order[0, 0, 0]][1] == order[9, 0, 0]   # x wraps
    assert nb[order[0, 5, 0]][2] == order[0, 5, 0] and nb[order[0, 0, 0]][3] == order[0, 0, 0]   # y walls
    assert nb[order[0, 4, 0]][2] == order[0, 5, 0]
    assert (par[off[2]:] == -1).all()
    for l in (1, 2):
        listed = []
        for j in range(off[l], off[l + 1]):
            ch = kids[j - off[1]]
            ch = ch[ch >= 0]
            assert len(ch) >= 1 and (np.diff(ch) > 0).all() and (par[ch] == j).all()
            if l == 1:                                   # one 2 x 2 x 2 block of the grid
                assert len({tuple(c) for c in lay["cell"][ch] // 2}) == 1
            listed += list(ch)
        assert sorted(listed) == list(range(off[l - 1], off[l]))      # every fine cell once


# One configuration for the advection tests (each configuration compiles its own kernels).
LINE = dict(shape=(32, 4, 4), size=(32.0, 4.0, 4.0), periodic=(True, False, True), solids=False)


@pytest.mark.parametrize("advection", ["semi-lagrangian", "maccormack"])
def test_free_stream_preserved(advection):
    f = make(LINE["shape"], LINE["size"], LINE["periodic"], advection=advection, solids=False)
    wind = np.array([3.0, 0.0, -1.5])
    set_faces(f, [np.full(s, wind[a]) for a, s in enumerate(f.face_shapes)])
    f._enforce()
    for _ in range(200):
        f.step(0.05)
    v = f.cell_velocity()
    rel = np.abs(v - wind).max() / np.linalg.norm(wind)
    assert rel <= 1e-5, rel


def translated_error(advection, steps=40):
    """Error of u_z = sin(2 pi x / L) carried by a uniform u_x = U after one period."""
    n, L, U = 32, 32.0, 1.0
    f = make(LINE["shape"], LINE["size"], LINE["periodic"], advection=advection, solids=False)
    x = np.arange(n) + 0.5                      # u[2] faces sit at cell centres in x
    faces = [np.full(f.face_shapes[0], U), np.zeros(f.face_shapes[1]),
             np.broadcast_to(np.sin(2 * np.pi * x / L)[:, None, None], f.face_shapes[2]).copy()]
    set_faces(f, faces)
    dt = L / U / steps * 0.25                   # a quarter of the way, CFL 0.2
    for _ in range(steps):
        f.step(dt)
    t = steps * dt
    exact = np.sin(2 * np.pi * (x - U * t) / L)
    return np.abs(f.u[2].to_numpy()[:, 0, 0] - exact).max()


def test_maccormack_more_accurate_than_semi_lagrangian():
    e_sl = translated_error("semi-lagrangian")
    e_mc = translated_error("maccormack")
    assert e_mc < 0.25 * e_sl, (e_mc, e_sl)
    assert e_sl > 1e-3         # the profile moved far enough for SL's diffusion to show


def test_viscous_shear_mode_decays_at_the_analytic_rate():
    n, L, nu = 32, 32.0, 0.5
    f = make(LINE["shape"], LINE["size"], LINE["periodic"], viscosity=nu, solids=False)
    k = 2 * np.pi / L
    x = np.arange(n) + 0.5
    faces = [np.zeros(s) for s in f.face_shapes]
    faces[2][:] = np.sin(k * x)[:, None, None]
    set_faces(f, faces)
    dt = 0.5 * f.max_stable_dt()
    assert f.max_stable_dt() == pytest.approx(1.0 / (6 * nu))
    steps = int(round(20.0 / dt))
    for _ in range(steps):
        f.step(dt)
    amp = f.u[2].to_numpy()[:, 1, 1] @ np.sin(k * x) / (np.sin(k * x) @ np.sin(k * x))
    want = np.exp(-nu * k * k * steps * dt)
    assert amp == pytest.approx(want, rel=0.03), (amp, want)


def test_no_flow_through_a_solid_block():
    shape = (16, 8, 12)
    f = make(shape, (32.0, 16.0, 24.0), (True, False, True), slip="no-slip")
    solid = block_mask(shape)
    f.solid.from_numpy(solid)
    faces = [np.full(f.face_shapes[0], 4.0), np.zeros(f.face_shapes[1]), np.zeros(f.face_shapes[2])]
    set_faces(f, faces)
    f._enforce()
    for _ in range(8):
        f.step(0.2)
    got = f.faces_numpy()
    crossed = 0
    for a in range(3):
        s_hi = solid != 0
        s_lo = np.roll(s_hi, 1, axis=a)
        boundary = s_hi ^ s_lo                   # one cell solid, the other fluid
        if not f.periodic[a]:                    # u[a] has one more face; faces 0 and n are walls
            boundary = np.concatenate([boundary, np.zeros_like(np.take(boundary, [0], axis=a))], axis=a)
            sl = [slice(None)] * 3
            sl[a] = 0
            boundary[tuple(sl)] = False
        assert boundary.any()
        assert np.abs(got[a][boundary]).max() == 0.0, a
        crossed += int(boundary.sum())
    assert crossed > 20
    assert f.divergence()[0] <= 1e-3 * 1.05
    v = f.cell_velocity()
    assert v[..., 0][solid == 0].mean() > 3.0


def test_grid_shape_rounds_the_domain_into_cells():
    class S:   # the two attributes grid_shape reads
        class air:
            cell = 3.0

        class domain:
            spacing = 2.0
            size = np.array([26.0, 16.0, 4.0])
    assert grid_shape(S) == (9, 5, 1)
    S.air.cell = None
    assert grid_shape(S) == (13, 8, 2)


CHILD = textwrap.dedent("""
    import hashlib, sys
    import numpy as np
    from taichi_snow import runtime
    runtime.ensure("cpu", "f32", threads=int(sys.argv[1]))
    from taichi_snow.grid import pressure
    pressure.SMALL_CELLS = 0     # the kernel-per-iteration path, with its chunked dot products
    from taichi_snow.grid.fluid import Fluid
    shape = (32, 16, 32)
    with runtime.arena():
        f = Fluid(shape, (64.0, 32.0, 64.0), (True, False, True), tolerance=1e-4)
    m = np.zeros(shape, np.int32); m[10:16, :6, 12:18] = 1
    f.solid.from_numpy(m)
    rng = np.random.default_rng(5)
    for a in range(3):
        f.u[a].from_numpy(rng.standard_normal(f.face_shapes[a]).astype(np.float32))
    f._enforce()
    its = [f.step(0.1) for _ in range(2)]
    h = hashlib.sha256()
    for a in range(3):
        h.update(f.u[a].to_numpy().tobytes())
    h.update(f.pressure.phi.to_numpy().tobytes())
    print("RESULT", its, h.hexdigest())
""")


@pytest.mark.slow   # two child processes compile the 32x16x32 kernels (~100 s on the 2-core machine)
def test_same_bytes_on_one_and_two_threads():
    out = []
    for threads in (1, 2):
        r = subprocess.run([sys.executable, "-c", CHILD, str(threads)], cwd=ROOT, capture_output=True,
                           text=True, timeout=600, env=dict(os.environ, PYTHONPATH=ROOT))
        line = [l for l in r.stdout.splitlines() if l.startswith("RESULT")]
        assert line, r.stderr[-2000:]
        out.append(line[0])
    assert out[0] == out[1]
