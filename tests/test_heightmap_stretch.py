"""A heightmap of any aspect ratio is stretched over the domain's footprint, each axis on its own,
as terrain tools' square maps are (geometry/terrain.py), and `check` says how many metres a pixel
covers along x and z, with a warning where one is over twice the other."""
import imageio.v3 as iio
import numpy as np
import pytest
import taichi as ti

from taichi_snow import cli, runtime
from taichi_snow.geometry.field import SolidField
from taichi_snow.geometry.solids import Solids
from taichi_snow.scene import Scene

LX, LZ, H = 48.0, 42.0, 4.0          # the footprint (24 x 21 cells of 2 m) and the height of white
SCENE = ("name: stretched\ndomain: {cells: [24, 12, 21], spacing: 2.0}\nsnow: {count: 10}\n"
         "terrain: {heightmap: map.png, height: 4.0}\n")


def scene_with(tmp_path, img) -> str:
    iio.imwrite(tmp_path / "map.png", img)
    path = tmp_path / "scene.yaml"
    path.write_text(SCENE)
    return str(path)


def ramp_image(nx, nz):
    """16-bit, nx pixels wide (x) by nz tall (z up the image): half a ramp 0 -> 1 along x (first
    column to last) plus half a ramp along z (bottom row to top)."""
    u = np.arange(nx) / (nx - 1)
    w = np.arange(nz) / (nz - 1)
    value = 0.5 * (u[None, :] + w[::-1, None])      # row 0 is the image's top: the largest z
    return np.rint(value * 65535).astype(np.uint16)


def ramp_height(x, z, nx, nz):
    """The ground the ramp image makes when stretched over LX x LZ: pixel centres, a pixel being
    LX / nx by LZ / nz m, carry the ramps, the ground is linear between the first and the last
    centre on each axis and level beyond them."""
    x0, x1 = 0.5 * LX / nx, LX - 0.5 * LX / nx
    z0, z1 = 0.5 * LZ / nz, LZ - 0.5 * LZ / nz
    u = np.clip((x - x0) / (x1 - x0), 0.0, 1.0)
    w = np.clip((z - z0) / (z1 - z0), 0.0, 1.0)
    return H * 0.5 * (u + w)


POINTS = np.array([[0.2, 0.3], [1.0, 41.9], [10.0, 5.0], [24.0, 21.0], [30.5, 12.25], [40.0, 38.0],
                   [47.0, 2.0], [47.9, 41.8], [6.0, 33.0]])


def test_a_square_map_on_a_footprint_of_another_aspect_loads(tmp_path):
    """The issue's case: a 128 x 128 map on a 48 x 42 m footprint (aspect 1.14) was refused."""
    s = Scene.load(scene_with(tmp_path, np.zeros((128, 128), np.uint16)))
    assert s.terrain is not None and tuple(s.domain.size[[0, 2]]) == (LX, LZ)
    Scene.load(scene_with(tmp_path, np.zeros((8, 64), np.uint8)))     # 8:1 the other way: loads too


@pytest.mark.parametrize("nx, nz", [(32, 16), (16, 32), (65, 65)], ids=["2:1", "1:2", "unity-65"])
def test_the_ground_is_the_map_stretched_over_the_footprint(tmp_path, nx, nz):
    solids = Solids.build(Scene.load(scene_with(tmp_path, ramp_image(nx, nz))))
    want = ramp_height(POINTS[:, 0], POINTS[:, 1], nx, nz)
    assert solids.ground(POINTS[:, 0], POINTS[:, 1]) == pytest.approx(want, abs=1e-4)
    assert ramp_height(LX, LZ, nx, nz) == pytest.approx(H) and ramp_height(0, 0, nx, nz) == 0   # the corners

    field = SolidField(solids)                           # and the simulation's own (Taichi) ground
    xz = runtime.field(ti.math.vec2, len(POINTS))
    out = runtime.field(float, len(POINTS))
    xz.from_numpy(POINTS.astype(np.float32))

    @ti.kernel
    def sample():
        for i in xz:
            out[i] = field.ground(xz[i][0], xz[i][1])

    sample()
    assert out.to_numpy() == pytest.approx(want, abs=1e-4)


def check_output(tmp_path, capsys, nx, nz):
    code = cli.main(["check", scene_with(tmp_path, np.zeros((nz, nx), np.uint8))])
    out = capsys.readouterr()
    assert code == 0, out.err
    return out.out


def test_check_reports_the_metres_per_pixel_on_each_axis(tmp_path, capsys):
    out = check_output(tmp_path, capsys, 32, 16)      # 48 / 32 = 1.5 m, 42 / 16 = 2.625 m: 1.75 times
    assert "32 x 16 pixels (x by z) over 48 x 42 m: 1.5 m per pixel along x, 2.625 m along z" in out
    assert "warning" not in out
    out = check_output(tmp_path, capsys, 32, 14)      # 1.5 m and 3 m: exactly twice is not over
    assert "1.5 m per pixel along x, 3 m along z" in out and "warning" not in out


def test_check_warns_where_a_pixel_is_over_twice_as_long_one_way(tmp_path, capsys):
    out = check_output(tmp_path, capsys, 64, 8)       # 0.75 m along x, 5.25 m along z: 7 times
    assert "0.75 m per pixel along x, 5.25 m along z" in out
    warning = [line for line in out.splitlines() if "warning" in line]
    assert len(warning) == 1 and "7 times longer along z than along x" in warning[0]
    out = check_output(tmp_path, capsys, 8, 64)       # 6 m along x, 0.656 m along z: 9.14 times
    assert "6 m per pixel along x, 0.6562 m along z" in out and "9.14 times longer along x" in out
