"""The grid's neighbour sets equal brute force, in every awkward case."""
import os
import subprocess
import sys

import numpy as np
import pytest
import taichi as ti

from taichi_snow.bins import SCAN_BLOCK, Bins as Grid
from taichi_snow.runtime import fill

MAXN = 256


@ti.data_oriented
class Probe:
    """Collects, for each query point, the ids the grid reports within `radius`."""

    def __init__(self, points, queries, size, radius, periodic):
        self.pos = ti.Vector.field(3, float, max(1, len(points)))
        self.q = ti.Vector.field(3, float, len(queries))
        self.found = ti.field(ti.i32, (len(queries), MAXN))
        self.n = ti.field(ti.i32, len(queries))
        if len(points):
            fill(self.pos, points)
        fill(self.q, queries)
        self.radius = radius
        self.grid = Grid(self.pos, len(points), size, radius, periodic)

    @ti.func
    def record(self, i, j, d, r, acc: ti.template()):
        k = ti.atomic_add(self.n[i], 1)
        if k < MAXN:
            self.found[i, k] = j

    @ti.kernel
    def query(self):
        for i in self.q:
            dummy = 0
            self.look(i, dummy)

    @ti.func
    def look(self, i, dummy: ti.template()):
        self.grid.for_each_neighbor(i, self.q[i], self.radius, self.record, dummy)

    def run(self):
        self.grid.build()
        self.n.fill(0)
        self.query()
        n, f = self.n.to_numpy(), self.found.to_numpy()
        assert n.max(initial=0) <= MAXN
        return [sorted(f[i, : n[i]].tolist()) for i in range(len(n))]


def brute(points, queries, size, radius, periodic):
    out = []
    for q in queries:
        d = points - q
        for a in range(3):
            if periodic[a]:
                d[:, a] -= size[a] * np.round(d[:, a] / size[a])
        r = np.sqrt((d * d).sum(1))
        out.append(sorted(np.flatnonzero(r <= radius).tolist()))
    return out


def check(points, queries, size, radius, periodic):
    points = np.asarray(points, np.float32).astype(np.float64).reshape(-1, 3)
    queries = np.asarray(queries, np.float32).astype(np.float64).reshape(-1, 3)
    got = Probe(points, queries, size, radius, periodic).run()
    want = brute(points, queries, size, radius, periodic)
    # A pair exactly at the radius may round either way in f32; allow only those.
    for g, w, q in zip(got, want, queries):
        if g != w:
            diff = set(g) ^ set(w)
            d = points[list(diff)] - q
            for a in range(3):
                if periodic[a]:
                    d[:, a] -= size[a] * np.round(d[:, a] / size[a])
            assert np.allclose(np.sqrt((d * d).sum(1)), radius, rtol=1e-5), (g, w)
    return got


def test_random_points_periodic():
    rng = np.random.default_rng(0)
    size = (20.0, 12.0, 16.0)
    pts = rng.random((600, 3)) * size
    q = rng.random((200, 3)) * size
    got = check(pts, q, size, 3.0, (True, False, True))
    assert sum(len(g) for g in got) > 200  # the test would be empty otherwise


def test_odd_sizes_mixed_axes_and_queries_just_outside():
    """Cells that do not divide the box, a periodic y, and queries a little outside closed faces."""
    rng = np.random.default_rng(3)
    size = (10.0, 7.0, 9.0)
    pts = rng.random((500, 3)) * size
    q = rng.random((150, 3)) * (np.array(size) + 1.0) - 0.5
    q[:, 1] %= size[1]
    got = check(pts, q, size, 1.7, (False, True, False))
    assert sum(len(g) for g in got) > 150


def test_all_points_in_one_cell():
    rng = np.random.default_rng(1)
    pts = 5.0 + rng.random((200, 3)) * 0.5
    got = check(pts, pts[:20], (20.0, 20.0, 20.0), 2.0, (True, False, True))
    assert all(len(g) == 200 for g in got)


def test_across_periodic_faces():
    size = (12.0, 12.0, 12.0)
    pts = [[0.1, 6, 0.1], [11.9, 6, 11.9], [6, 6, 11.95], [11.99, 0.2, 6]]
    q = [[0.0, 6, 0.0], [11.95, 6, 0.05], [6, 6, 0.0], [0.01, 0.2, 6]]
    got = check(pts, q, size, 1.0, (True, False, True))
    assert got[0] == [0, 1] and got[3] == [3]


def test_points_exactly_on_the_periodic_faces():
    """A wrapped coordinate can round to exactly 0 or exactly `size`; both faces must see it."""
    size = (12.0, 12.0, 12.0)
    pts = [[12.0, 6, 6], [0.0, 6, 6], [6, 6, 12.0], [6, 6, 0.0], [12.0, 6, 12.0]]
    q = [[11.9, 6, 6], [0.1, 6, 6], [6, 6, 11.9], [6, 6, 0.1], [0.05, 6, 0.05]]
    got = check(pts, q, size, 0.5, (True, False, True))
    assert got == [[0, 1], [0, 1], [2, 3], [2, 3], [4]]


def test_no_wrap_across_closed_axis():
    size = (12.0, 12.0, 12.0)
    got = check([[6, 0.1, 6]], [[6, 11.9, 6]], size, 1.0, (True, False, True))
    assert got == [[]]


def test_points_exactly_on_cell_faces():
    size = (16.0, 16.0, 16.0)
    g = np.arange(0, 16, 2.0)  # cell size 2 with radius 2: every point on a face
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    got = check(pts, pts[::7], size, 2.0, (True, True, True))
    assert all(len(x) >= 7 for x in got)


def test_empty_set():
    got = check(np.zeros((0, 3)), [[1, 1, 1], [3, 3, 3]], (8.0, 8.0, 8.0), 2.0, (True, False, True))
    assert got == [[], []]


def test_thin_periodic_axis_uses_minimum_image():
    size = (12.0, 12.0, 3.0)  # thinner than twice the radius: one cell, nearest image only
    rng = np.random.default_rng(2)
    pts = rng.random((100, 3)) * size
    check(pts, pts[:30], size, 2.0, (True, False, True))


def test_parallel_scan_and_scatter_bin_like_the_serial_ones(monkeypatch):
    """The GPU's path (blocked parallel scan, atomic scatter), run here on the CPU: the same cell
    ranges, the same particles in each cell (in some order), and the same neighbours."""
    rng = np.random.default_rng(5)
    size = (40.0, 20.0, 36.0)                       # 80 x 40 x 72 cells: the scan spans many blocks
    pts = rng.random((3000, 3)) * size
    pts[:200] = pts[0]                              # and one crowded cell
    binned = []
    for parallel in (False, True):
        monkeypatch.setattr(Grid, "force_parallel", parallel)
        probe = Probe(pts, pts[:50], size, 0.5, (True, False, True))
        assert probe.grid.parallel == parallel and probe.grid.n_cells > 100 * SCAN_BLOCK
        probe.grid.build()
        start, ids = probe.grid.cell_start.to_numpy(), probe.grid.ids.to_numpy()
        binned.append((start, [sorted(ids[a:b]) for a, b in zip(start[:-1], start[1:]) if b > a]))
        check(pts, pts[:50], size, 0.5, (True, False, True))   # neighbours equal brute force
    assert np.array_equal(binned[0][0], binned[1][0]) and binned[0][1] == binned[1][1]
    assert binned[0][0][-1] == len(pts)


@ti.data_oriented
class PairProbe(Probe):
    """From every binned particle, the pairs for_each_pair_once reports (never j == i)."""

    def __init__(self, points, size, radius, periodic):
        super().__init__(points, points, size, radius, periodic)

    @ti.func
    def look(self, i, dummy: ti.template()):
        self.grid.for_each_pair_once(i, self.q[i], self.radius, self.record, dummy)

    def pairs(self):
        return [tuple(sorted((i, j))) for i, row in enumerate(self.run()) for j in row]


@pytest.mark.parametrize("size,periodic,radius", [
    ((20.0, 12.0, 16.0), (True, False, True), 3.0),
    ((12.0, 12.0, 9.0), (True, True, True), 2.9),        # 3 cells a side: +1 and -1 are distinct
    ((12.0, 12.0, 3.0), (True, False, True), 2.0),       # one cell along z: minimum image
    ((10.0, 7.0, 9.0), (False, False, False), 1.7)])
def test_pairs_once_meets_every_pair_exactly_once(size, periodic, radius):
    rng = np.random.default_rng(7)
    pts = (rng.random((300, 3)) * size).astype(np.float32).astype(np.float64)
    pts[:20] = pts[0]                                     # a crowded cell
    got = PairProbe(pts, size, radius, periodic).pairs()
    assert len(got) == len(set(got))                       # no pair twice
    want = set()
    for i, row in enumerate(brute(pts, pts, size, radius, periodic)):
        want |= {(i, j) for j in row if j > i}
    diff = set(got) ^ want
    for i, j in diff:                                      # only pairs at the radius may differ
        d = pts[j] - pts[i]
        for a in range(3):
            if periodic[a]:
                d[a] -= size[a] * np.round(d[a] / size[a])
        assert np.isclose(np.linalg.norm(d), radius, rtol=1e-5), (i, j)
    assert len(want) > 300


@pytest.mark.skipif(os.environ.get("TAICHI_SNOW_DEBUG") == "1", reason="already in debug mode")
def test_binning_again_in_debug_mode():
    """Release mode corrupts memory silently on an out-of-bounds write; debug mode checks."""
    env = dict(os.environ, TAICHI_SNOW_DEBUG="1")
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", __file__],
                       env=env, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
