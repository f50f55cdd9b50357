"""A scene's mesh buildings and terrain in both renderers: drawn where the camera says, shaded per
face, casting shadows, hiding what stands behind a hill, and carrying the snow cover.

One hand-made scene (no air): a house mesh with a 22 degree roof (the village's house_low) in front
of a ridge that is 3 m high at the left and 1 m at the right, with a box behind each end of it.
"""
import imageio.v2 as imageio
import numpy as np
import pytest

from conftest import ROOT
from taichi_snow import Scene, Simulation
from taichi_snow.render import Camera, RenderOptions
from taichi_snow.render.canvas import CanvasRenderer
from taichi_snow.render.shapes import Shapes

W, H = 320, 180
KEEP_TAICHI = True     # the module-scoped fixtures hold Simulations: no fresh runtime per test (conftest)
pytestmark = pytest.mark.xdist_group("meshes")   # ... and one worker builds them, once (--dist loadgroup)

SIZE = 32.0
RIDGE_Z, HIGH, LOW = 18.0, 3.0, 1.0      # the ridge's crest line, its height at x < 10 and x > 22
HOUSE = ROOT / "scenes" / "village" / "house_low.obj"   # 10 x 7 m, walls 3.5 m, 22 degrees
HOUSE_AT = (16.0, 0.0, 8.0)              # its front wall (facing -z) at z = 4.5, its ridge at y = 4.91
BEHIND_HIGH = {"min": [0.5, 0, 24], "max": [3.5, 2.5, 27]}
BEHIND_LOW = {"min": [28.5, 0, 24], "max": [31.5, 2.5, 27]}
HIGH_VIEW = Camera(np.array([34.0, 24.0, -10.0]), np.array([16.0, 2.0, 12.0]), 45.0)   # both roof slopes
FRONT_VIEW = Camera(np.array([16.0, 18.0, -14.0]), np.array([16.0, 2.0, 12.0]), 45.0)  # the shadow's side
LOW_VIEW = Camera(np.array([16.0, 1.5, -12.0]), np.array([16.0, 1.5, 20.0]), 60.0)
ROOF_SNOW, GROUND_SNOW = 0.10, 0.10      # m, laid by hand


def ridge(x, z):
    amp = np.interp(x, [10.0, 22.0], [HIGH, LOW])
    return amp * np.exp(-((z - RIDGE_Z) ** 2) / 8.0)


def write_heightmap(path):
    c = (np.arange(64) + 0.5) * SIZE / 64
    X, Z = np.meshgrid(c, c, indexing="ij")
    img = np.rint(ridge(X, Z) / HIGH * 65535).astype(np.uint16).T[::-1]    # x right, z up the image
    imageio.imwrite(path, img)


def scene(tmp):
    hm = tmp / "ridge.png"
    write_heightmap(hm)
    return Scene.from_dict({
        "name": "meshes", "air": {"model": "none"}, "snow": {"count": 3},
        "domain": {"cells": [16, 6, 16], "spacing": 2.0},
        "terrain": {"heightmap": str(hm), "height": HIGH},
        "buildings": [{"mesh": str(HOUSE), "position": list(HOUSE_AT)}, {"box": BEHIND_HIGH}, {"box": BEHIND_LOW}],
        "cover": {"cell": 1.0},
        "camera": {"position": HIGH_VIEW.position.tolist(), "lookat": HIGH_VIEW.lookat.tolist(), "fov": 45}})


def lay_cover(sim):
    """Snow everywhere; the columns under the house stand on its roof (as a cover that knows the
    meshes has them), the rest at base 0 under the ridge (the renderers lift them onto it)."""
    c = sim.cover
    m, n = c.shape
    X, Z = np.meshgrid((np.arange(m) + 0.5) * c.cell[0], (np.arange(n) + 0.5) * c.cell[1], indexing="ij")
    top = Shapes(sim.scene).mesh_top(X, Z)
    base = c.base.to_numpy()
    c.base.from_numpy(np.where(np.isfinite(top), top, base).astype(base.dtype))
    c.top.from_numpy(np.full((m, n), round(GROUND_SNOW / c.dq), np.int32))


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    sc = scene(tmp_path_factory.mktemp("meshes"))
    sim = Simulation(sc)
    lay_cover(sim)
    snap = sim.snapshot()
    snap["snow_pos"][:] = LOW_VIEW.position - 5.0 * LOW_VIEW.basis()[2]    # behind both lenses
    sim.restore(snap)
    canvas = CanvasRenderer(sim, W, H)
    yield sc, sim, canvas
    canvas.close()


def at(img, cam, p):
    x, y, z = cam.project(np.asarray([p], float), W, H)
    assert z[0] > 0 and 0 <= x[0] < W and 0 <= y[0] < H
    return img[int(y[0]), int(x[0])].astype(float)


def pixel(cam, p):
    x, y, _ = cam.project(np.asarray([p], float), W, H)
    return int(y[0]), int(x[0])


def brick(px):
    """The buildings' warm colour, lit or in their own shade (the ground, sky and snow are cool)."""
    r, g, b = px
    return r > g + 15 and r > b + 20 and r > 50


def sky_like(px):
    return px.mean() > 140 and px[2] >= px[0]


NO_SNOW = RenderOptions(show_cover=False, snow_size=0.0)
WALL = [HOUSE_AT[0] + 5.0, 1.75, HOUSE_AT[2]]            # the middle of the gable wall facing +x
FRONT_GROUND = [24.0, 0.0, 1.5]                          # open ground in front of the house
ROOF_FRONT = [16.0, 3.5 + 0.7, HOUSE_AT[2] - 1.75]       # halfway up the slope facing -z
ROOF_BACK = [16.0, 3.5 + 0.7, HOUSE_AT[2] + 1.75]        # ... and the one facing +z (towards the sun)


def test_mesh_building_drawn_where_projected(world):
    """The house's wall is brick where it projects, and not with the buildings hidden; the open
    ground in front of it is not brick either way."""
    _, _, canvas = world
    img = canvas.render(HIGH_VIEW, NO_SNOW)
    hidden = canvas.render(HIGH_VIEW, RenderOptions(show_cover=False, snow_size=0.0, show_buildings=False))
    assert canvas.solid and canvas.has_terrain
    assert brick(at(img, HIGH_VIEW, WALL)) and not brick(at(hidden, HIGH_VIEW, WALL))
    assert not brick(at(img, HIGH_VIEW, FRONT_GROUND))
    assert np.array_equal(at(img, HIGH_VIEW, FRONT_GROUND), at(hidden, HIGH_VIEW, FRONT_GROUND))


def test_pitched_roof_shades_by_its_faces(world):
    """The slope facing the sun's side (+z) is brighter than the one facing away: per-face normals."""
    _, _, canvas = world
    img = canvas.render(HIGH_VIEW, NO_SNOW)
    front, back = at(img, HIGH_VIEW, ROOF_FRONT), at(img, HIGH_VIEW, ROOF_BACK)
    assert brick(front) and brick(back)
    assert back.mean() > front.mean() + 6


def test_mesh_casts_a_shadow_on_the_terrain(world):
    """The sun stands at +x: the ground just beyond the house's -x wall is in its shadow, the
    ground in front of it is not (the surface id carries the shadow bit) and is brighter."""
    _, _, canvas = world
    img = canvas.render(FRONT_VIEW, NO_SNOW)
    surface = canvas.surface.to_numpy()
    shaded, open_ = [9.5, 0.0, 7.0], [9.5, 0.0, 1.0]     # (off the grid's lines)
    assert surface[pixel(FRONT_VIEW, shaded)] & (1 << 24)
    assert not surface[pixel(FRONT_VIEW, open_)] & (1 << 24)
    assert at(img, FRONT_VIEW, open_).mean() > at(img, FRONT_VIEW, shaded).mean() + 10


def test_terrain_silhouette_follows_its_heights(world):
    """Seen from low down, the ridge's outline stands at its crest: 3 m high at the left, 1 m at the
    right (ground below the crest, sky above it); the box behind the high end is hidden, the top
    of the one behind the low end shows over it."""
    _, _, canvas = world
    img = canvas.render(LOW_VIEW, NO_SNOW)
    for x, h in ((3.0, HIGH), (29.0, LOW)):
        crest = [x, float(ridge(x, RIDGE_Z)), RIDGE_Z]
        assert abs(crest[1] - h) < 0.05
        row, col = pixel(LOW_VIEW, crest)
        below, above = img[row + 3, col].astype(float), img[row - 4, col].astype(float)
        assert not sky_like(below) and not brick(below), (x, below)
        if h == HIGH:
            assert sky_like(above), (x, above)
    assert not brick(at(img, LOW_VIEW, [2.0, 1.25, 25.5]))         # behind the 3 m end: hidden
    assert brick(at(img, LOW_VIEW, [30.0, 2.2, 24.0]))             # over the 1 m end: seen


def test_cover_lies_on_the_terrain_and_the_roof(world):
    """The snow is white on the ridge's crest (its columns' base 0, lifted onto the terrain) and on
    the roof (its columns' base the roof's height), and neither is white without the cover; the
    walls keep their brick."""
    _, _, canvas = world
    on = canvas.render(HIGH_VIEW, RenderOptions(snow_size=0.0))
    off = canvas.render(HIGH_VIEW, NO_SNOW)
    for p in ([3.0, HIGH, RIDGE_Z], ROOF_FRONT):
        assert at(on, HIGH_VIEW, p).min() > 170 and at(on, HIGH_VIEW, p).mean() > at(off, HIGH_VIEW, p).mean() + 40, p
    assert brick(at(on, HIGH_VIEW, WALL))


def test_scene_without_meshes_compiles_none_of_it():
    """Shapes.of is None for a scene with boxes only, so the canvas compiles the path of before."""
    sc = Scene.load(ROOT / "scenes" / "building.yaml")
    assert Shapes.of(type("S", (), {"scene": sc})()) is None


# ---------------------------------------------------------------- GGUI
@pytest.mark.own_process
def test_ggui_draws_the_mesh_terrain_and_cover(world):
    """GGUI: the house's wall is brick and differs from the frame with buildings hidden, while the
    ground in front of it does not; the roof's two slopes shade apart; the ridge hides the box
    behind its high end; the cover is white on the crest and the roof."""
    from test_render import require_vulkan
    require_vulkan()
    from taichi_snow.render.ggui import HeadlessGGUI
    _, sim, _ = world
    r = HeadlessGGUI(W, H)
    try:
        img = r.render(sim, HIGH_VIEW, NO_SNOW)
        hidden = r.render(sim, HIGH_VIEW, RenderOptions(show_cover=False, snow_size=0.0, show_buildings=False))
        low = r.render(sim, LOW_VIEW, NO_SNOW)
        on = r.render(sim, HIGH_VIEW, RenderOptions(snow_size=0.0))
    finally:
        r.close()
    assert brick(at(img, HIGH_VIEW, WALL)) and not brick(at(hidden, HIGH_VIEW, WALL))
    assert np.abs(at(img, HIGH_VIEW, FRONT_GROUND) - at(hidden, HIGH_VIEW, FRONT_GROUND)).max() <= 3
    x, y, _ = HIGH_VIEW.project(np.array([WALL]), W, H)
    changed = np.abs(img.astype(int) - hidden.astype(int)).max(-1) > 20
    rows, cols = np.nonzero(changed)
    assert abs(rows.mean() - y[0]) < 25 and abs(cols.mean() - x[0]) < 25     # where the house projects
    assert at(img, HIGH_VIEW, ROOF_BACK).mean() > at(img, HIGH_VIEW, ROOF_FRONT).mean() + 6
    assert not brick(at(low, LOW_VIEW, [2.0, 1.25, 25.5])) and brick(at(low, LOW_VIEW, [30.0, 2.2, 24.0]))
    for p in ([3.0, HIGH, RIDGE_Z], ROOF_FRONT):      # (GGUI's one ambient light greys the slopes off the sun)
        assert at(on, HIGH_VIEW, p).min() > 120 and at(on, HIGH_VIEW, p).mean() > at(img, HIGH_VIEW, p).mean() + 30, p
