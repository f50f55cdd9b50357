"""The grid reaction's sums over each chunk's slab of faces (grid/slab_sums.py): the same face sums
as one row summed by atomics, whether a flake's faces lie in its chunk's slab, in its outlier list
or in a row that went wide; nothing left in the rows after the take; and a slab's rows cover a
bounded share of the grid, not the whole of it."""
import numpy as np
import pytest

from taichi_snow import Scene, Simulation, limits
from taichi_snow.grid import slab_sums
from taichi_snow.grid.coupling import Coupling
from taichi_snow.runtime import fill

DT = 1 / 24
N = 8000


def scene(sides):
    """32 x 8 x 8 cells of 4 m, the flakes everywhere, a strong reaction."""
    return Scene.from_dict({"name": "slabs", "seed": 4, "domain": {"cells": [32, 8, 8], "sides": sides},
                            "air": {"model": "grid"},
                            "snow": {"count": N, "reaction": 0.3, "initial": "spawn",
                                     "spawn": {"min": [0, 6, 0], "max": [128, 30, 32]}}})


def passes(sc, atomic, monkeypatch, scatters=(0, 600)):
    """For each scatter, from the same seeded wind and flake velocities: the faces before and after one
    snow pass and its reaction, `scatter` flakes moved to random x after the sort (outliers of their
    chunks). Returns, per scatter, (u before, u after, outlier entries, wide chunks, rows left
    non-zero); and the slabs' mask and the chunks."""
    monkeypatch.setattr(Coupling, "force_atomic", atomic)
    out = []
    with Simulation(sc, watchdog_every=0) as sim:
        start = sim.snapshot()
        sums = sim.air.sums
        for scatter in scatters:
            rng = np.random.default_rng(8)
            for f in sim.air.fluid.u:
                fill(f, rng.normal(0.0, 2.0, f.shape))
            snap = dict(start, snow_vel=rng.normal(0.0, 1.0, (N, 3)))
            sim.restore(snap)
            sim.snow.sort()                                    # the slabs made from the sorted flakes
            pos = sim.snow.pos.to_numpy()
            moved = rng.choice(N, scatter, replace=False)
            pos[moved, 0] = rng.uniform(0.0, sc.domain.size[0], scatter)
            fill(sim.snow.pos, pos)
            before = [f.to_numpy().astype(np.float64) for f in sim.air.fluid.u]
            sim.run_phase("snow", DT)
            listed = int(sums.count.to_numpy().sum()) if sums.slabbed else 0
            wide = int(sums.wide.to_numpy().sum()) if sums.slabbed else 0
            sim.run_phase("reaction", DT)
            after = [f.to_numpy().astype(np.float64) for f in sim.air.fluid.u]
            left = int(np.count_nonzero(sums.rows.buf.to_numpy()))
            assert sim.snow.respawned.to_numpy().sum() == 0
            out.append((before, after, listed, wide, left))
        mask = sums.mask.to_numpy() if sums.slabbed else None
        return out, mask, sums.chunks


def assert_same_reaction(a, b):
    """The face changes of two passes agree to float rounding (f32 sums in another order)."""
    da = np.concatenate([(x1 - x0).ravel() for x0, x1 in zip(a[0], a[1])])
    db = np.concatenate([(x1 - x0).ravel() for x0, x1 in zip(b[0], b[1])])
    assert np.abs(da).max() > 1e-3                      # the flakes pushed the air
    assert np.abs(da - db).max() <= 1e-5 * np.abs(da).max() + 1e-6


def test_the_slabs_give_the_atomic_rows_sums_with_outliers_and_a_wide_chunk(monkeypatch):
    sc = scene("periodic")
    (ref,), _, chunks = passes(sc, True, monkeypatch, scatters=(600,))
    assert chunks == 1                                    # one atomic row, no slabs
    (still, moved), mask, chunks = passes(sc, False, monkeypatch)
    assert chunks == 16
    assert still[2] == still[3] == still[4] == 0          # unmoved since the sort: every face in its slab
    before, after, listed, wide, left = moved
    assert listed > 0 and wide == 0                       # the scattered flakes' faces went to the lists
    assert left == 0                                      # every row the flakes wrote was taken and cleared
    assert_same_reaction(ref, moved)
    # each x index is held by few chunks' rows: a chunk's slab is 2 cells of 32, grown by the halo,
    # cyclically (the slabs at the seam hold x = 0 and x = 31 both)
    bits = np.array([bin(int(m) & 0xFFFF).count("1") for m in mask])
    assert bits.mean() <= 16 * (2 + 2 * slab_sums.HALO + 1) / 32 and bits.min() >= 1
    assert mask[0] & mask[31] & 1 and mask[0] & mask[31] & (1 << 15)
    # lists too short for the outliers: the chunks go wide, and the sums are still the same
    monkeypatch.setattr(limits, "MIN_OUTLIERS", 1)
    monkeypatch.setattr(limits, "OUTLIER_SHARE", 10 ** 6)
    (tight,), _, _ = passes(sc, False, monkeypatch, scatters=(600,))
    assert tight[3] > 0 and tight[4] == 0
    assert_same_reaction(ref, tight)
