"""taichi_snow/bench/lee.py, the lee measurements of bench trade (NumPy only, no Simulation): the binned time means
against a brute-force loop, and the slice of a grid snapshot whose cells hold known velocities."""
import numpy as np

from taichi_snow import Scene
from taichi_snow.bench import lee
from conftest import SCENES


def test_binned_mean_is_the_mean_of_the_samples_in_each_bin():
    rng = np.random.default_rng(3)
    lo, hi, shape = np.array([1.0, 0.0, -2.0]), np.array([5.0, 3.0, 2.0]), (4, 3, 2)
    snaps = [(rng.uniform(-1, 6, (400, 3)), rng.normal(size=(400, 2))) for _ in range(3)]
    got = lee.binned_mean(snaps, lo, hi, shape)
    p = np.concatenate([s[0] for s in snaps])
    v = np.concatenate([s[1] for s in snaps])
    width = (hi - lo) / shape
    for idx in np.ndindex(*shape):
        a = lo + width * idx
        b = a + width
        m = np.all((p >= a) & (p < b), axis=1)
        if m.any():
            assert np.allclose(got[idx], v[m].mean(axis=0))
        else:
            assert np.all(np.isnan(got[idx]))


def _grid_snapshot(scene, cell):
    """A snapshot as a grid Simulation gives it: cells of `cell` m, u = (x, -y, 0) at the cell centres,
    the block's cells solid."""
    size = scene.domain.size
    shape = tuple(int(round(s / cell)) for s in size)
    centres = (np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1) + 0.5) * cell
    vel = np.stack([centres[..., 0], -centres[..., 1], np.zeros(shape)], -1)
    box = scene.buildings[0].box
    solid = np.all((centres >= box.min) & (centres <= box.max), axis=-1)
    return {"grid_vel": vel, "grid_solid": solid, "grid_size": size}, centres


def test_the_lee_slice_of_a_grid_is_its_cells_mean_and_blank_inside_the_block():
    sc = Scene.load(SCENES / "building.yaml")
    snap, _ = _grid_snapshot(sc, 1.0)
    sl = lee.lee_slice([snap, snap], sc.buildings[0].box, sc.domain.size)
    nx, ny = int(sc.domain.size[0] / lee.SLICE_BIN), int(sc.domain.size[1] / lee.SLICE_BIN)
    assert sl.shape == (nx, ny, 2)
    x = (np.arange(nx) + 0.5) * lee.SLICE_BIN           # the bins' centres: the mean of their cells' centres
    y = (np.arange(ny) + 0.5) * lee.SLICE_BIN
    box = sc.buildings[0].box
    inside = (x[:, None] > box.min[0]) & (x[:, None] < box.max[0]) & (y[None, :] < box.max[1])
    assert np.all(np.isnan(sl[inside]))
    fluid = ~inside
    assert np.allclose(sl[..., 0][fluid], np.broadcast_to(x[:, None], (nx, ny))[fluid])
    assert np.allclose(sl[..., 1][fluid], -np.broadcast_to(y[None, :], (nx, ny))[fluid])


def test_the_air_lee_field_reads_particles_and_grids_alike():
    """The same velocity field, as particles at the cell centres or as grid cells, gives the same lee field."""
    sc = Scene.load(SCENES / "building.yaml")
    grid, centres = _grid_snapshot(sc, 2.0)
    fluid = ~grid["grid_solid"]
    parts = {"air_pos": centres[fluid], "air_vel": grid["grid_vel"][fluid], "air_kind": np.zeros(fluid.sum(), int)}
    box = sc.buildings[0].box
    a, b = lee.lee_air_field([grid], box), lee.lee_air_field([parts], box)
    assert np.abs(a).max() > 1 and np.array_equal(a, b)
    assert lee.relative_error(a, b) == 0.0 and lee.relative_error(2 * a, a) == 1.0
