"""The offscreen canvas: it draws what is there, where the camera says, the same way every time."""
import dataclasses
import pathlib
import tempfile

import imageio.v2 as imageio
import numpy as np
import pytest

from conftest import ROOT
from taichi_snow import Scene, Simulation
from taichi_snow.render import MAX_PIXELS, MAX_SIDE, Camera, RenderOptions
from taichi_snow.render import palette
from taichi_snow.render.canvas import CanvasRenderer

W, H = 320, 180
KEEP_TAICHI = True     # the module-scoped fixtures hold Simulations: no fresh runtime per test (conftest)
pytestmark = pytest.mark.xdist_group("canvas")   # ... and one worker builds them, once (--dist loadgroup)
OUT = pathlib.Path(tempfile.gettempdir())


def load(name):
    return Scene.load(ROOT / "scenes" / f"{name}.yaml")


def stepped(name, steps):
    """A scene advanced `steps` steps, with a canvas renderer and the scene's camera."""
    scene = load(name)
    sim = Simulation(scene)
    sim.step(steps)
    return scene, sim, CanvasRenderer(sim, W, H), Camera.for_scene(scene)


@pytest.fixture(scope="module")
def building():
    return stepped("building", 48)


@pytest.fixture(scope="module")
def mover():
    return stepped("mover", 30)


@pytest.fixture(scope="module")
def still():
    """Two flakes and no air, placed by hand with restore()."""
    scene = Scene.from_dict({"name": "still", "air": {"model": "none"}, "snow": {"count": 2}})
    sim = Simulation(scene)
    return scene, sim, CanvasRenderer(sim, W, H), Camera.for_scene(scene)


def place(sim, pos, vel=None):
    snap = sim.snapshot()
    snap["snow_pos"] = np.asarray(pos, float)
    snap["snow_vel"] = np.zeros_like(snap["snow_pos"]) if vel is None else np.asarray(vel, float)
    sim.restore(snap)


def white(img):
    return np.all(img > 220, axis=-1)


def lifted(img, bare, by=30):
    """Pixels brighter by `by` than in `bare` (the same frame without snow): the soft flakes."""
    return img.astype(float).mean(-1) - bare.astype(float).mean(-1) > by


def red(img):
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return (r > 180) & (g < 80) & (b < 80)


def brick(px):
    r, g, b = (int(v) for v in px)
    return r > g + 25 and r > b + 35 and r > 60


def orange(px):
    r, g, b = (int(v) for v in px)
    return r > 120 and b < 0.6 * r and 0.3 * r < g < 0.85 * r


def pixel(camera, point, w=W, h=H):
    x, y, z = camera.project(np.asarray(point, float)[None], w, h)
    assert z[0] > 0
    col, row = int(np.floor(x[0])), int(np.floor(y[0]))
    assert 0 <= col < w and 0 <= row < h
    return row, col


def window_share(img, row, col, test, half=3):
    """Share of the pixels around (row, col) that pass `test` (snowflakes may cover a few)."""
    win = img[max(row - half, 0): row + half + 1, max(col - half, 0): col + half + 1].reshape(-1, 3)
    return np.mean([test(p) for p in win])


def test_frame_shape_and_content(building):
    _, _, canvas, camera = building
    img = canvas.render(camera)
    assert img.shape == (H, W, 3) and img.dtype == np.uint8
    assert img.std() > 20                              # not uniform
    assert img.mean() > 40                             # not black
    bare = canvas.render(camera, RenderOptions(snow_size=0.0))
    assert lifted(img, bare).sum() > 50                # the snow shows (soft flakes) ...
    assert white(canvas.render(camera, RenderOptions(show_vectors=True))).sum() > 50   # ... or the seed's dots
    top, bottom = img[:3].reshape(-1, 3).mean(0), img[-3:].reshape(-1, 3).mean(0)
    assert top[2] > top[0] + 10                        # row 0 is the top: blue-grey sky
    assert not np.allclose(top, bottom, atol=10)       # ground and sky differ


def test_building_drawn_where_projected(building):
    scene, _, canvas, camera = building
    box = scene.buildings[0].box
    centre = 0.5 * (box.min + box.max)
    front = centre.copy()
    front[0] = box.max[0]                              # the +x face, which the default camera sees
    img = canvas.render(camera)
    for point in (centre, front):
        row, col = pixel(camera, point)
        assert window_share(img, row, col, brick) > 0.6
    hidden = canvas.render(camera, RenderOptions(show_buildings=False))
    row, col = pixel(camera, front)
    assert window_share(hidden, row, col, brick) < 0.2
    # nowhere else is brick: sky, ground and snow are told apart from it
    box_px = np.array([[brick(p) for p in r] for r in img[::4, ::4]])
    assert 0.005 < box_px.mean() < 0.2


def test_flake_lands_on_its_projected_pixel(still):
    scene, sim, canvas, camera = still
    p = 0.5 * scene.domain.size
    place(sim, [p, camera.position - camera.basis()[2]])       # the second one behind the camera
    img = canvas.render(camera, RenderOptions(snow_size=0.5, show_vectors=True))
    row, col = pixel(camera, p)
    assert white(img[row:row + 1, col:col + 1]).all()
    assert white(img).sum() < 40                       # one flake: a few pixels, not more
    soft = canvas.render(camera, RenderOptions(snow_size=0.5)).astype(float).mean(-1)
    soft -= canvas.render(camera, RenderOptions(snow_size=0.0)).astype(float).mean(-1)
    peak = np.unravel_index(np.argmax(soft), soft.shape)
    assert abs(peak[0] - row) <= 1 and abs(peak[1] - col) <= 1     # the soft flake is brightest there


def test_rendering_is_deterministic(building):
    _, sim, canvas, camera = building
    opts = RenderOptions(show_air=True, show_vectors=True)
    a = canvas.render(camera, opts)
    b = canvas.render(camera, opts)
    assert np.array_equal(a, b)
    c = CanvasRenderer(sim, W, H).render(camera, opts)
    assert np.array_equal(a, c)
    snap = sim.snapshot()
    plain = canvas.render(camera)
    sim.step(3)
    assert not np.array_equal(plain, canvas.render(camera))
    sim.restore(snap)
    assert np.array_equal(plain, canvas.render(camera))
    assert np.array_equal(a, canvas.render(camera, opts))


def test_background_reused_only_while_nothing_it_shows_changes(mover):
    """The opaque background is kept between frames; a moved camera, a moved mover sphere or
    hidden buildings redraw it, so every frame equals a fresh renderer's."""
    _, sim, canvas, camera = mover
    first = canvas.render(camera)
    moved = Camera.for_scene(sim.scene)
    moved.position = np.asarray(moved.position) + [8.0, 2.0, 0.0]
    for cam, opts in ((moved, RenderOptions()), (camera, RenderOptions(show_buildings=False)), (camera, RenderOptions())):
        assert np.array_equal(canvas.render(cam, opts), CanvasRenderer(sim, W, H).render(cam, opts))
    assert np.array_equal(canvas.render(camera), first)
    sim.step(6)                                        # the mover sphere moves
    assert np.array_equal(canvas.render(camera), CanvasRenderer(sim, W, H).render(camera))


def test_air_and_vectors_options(building):
    _, _, canvas, camera = building
    plain = canvas.render(camera)
    air = canvas.render(camera, RenderOptions(show_air=True))
    assert red(plain).sum() == 0
    assert red(air).sum() > 100
    vectors = canvas.render(camera, RenderOptions(show_vectors=True))
    assert not np.array_equal(plain, vectors)
    longer = canvas.render(camera, RenderOptions(show_vectors=True, vector_scale=2.0))
    assert np.abs(longer.astype(int) - plain).sum() > np.abs(vectors.astype(int) - plain).sum()
    bare = canvas.render(camera, RenderOptions(snow_size=0.0))
    big = canvas.render(camera, RenderOptions(snow_size=0.8))
    assert lifted(big, bare, 10).sum() > lifted(plain, bare, 10).sum()


def test_mover_sphere_drawn(mover):
    _, sim, canvas, camera = mover
    img = canvas.render(camera, RenderOptions(snow_size=0.05))   # small flakes hide less of it
    snap = sim.snapshot()
    centre = snap["air_pos"][snap["air_kind"] == 3]
    assert len(centre) == 1
    row, col = pixel(camera, centre[0])
    assert window_share(img, row, col, orange) > 0.6


def test_big_mover_one_sphere_per_mover():
    """A mover with a radius fills a sphere with many particles: one sphere at its path point."""
    scene = Scene.from_dict({"name": "big_mover", "snow": {"count": 200},
                             "movers": [{"path": [[0, 12, 26], [52, 12, 26]], "speed": 8.0, "radius": 8.0}]})
    sim = Simulation(scene)
    assert int(np.sum(sim.layout.air_kind == 3)) > 8       # not stepped: the movers sit at their start
    canvas = CanvasRenderer(sim, W, H)
    assert canvas.n_spheres == 1
    camera = Camera.for_scene(scene)
    img = canvas.render(camera, RenderOptions(snow_size=0.05))
    snap = sim.snapshot()
    centre = snap["air_pos"][(snap["air_kind"] == 3)][np.all(sim.layout.mover_offset[sim.layout.air_kind == 3] == 0, 1)]
    row, col = pixel(camera, centre[0])
    assert window_share(img, row, col, orange) > 0.6


def sky_like(img):
    """Blue well above red, as the sky (b - r of 30 to 41) and nothing else: the ground is 11 to 20."""
    sky_min = 255 * min(c[2] - c[0] for c in (palette.SKY_TOP, palette.SKY_HORIZON))
    ground_max = 255 * max(c[2] - c[0] for c in (palette.GROUND, palette.GROUND_GRID, palette.GROUND_OUTSIDE))
    assert sky_min > ground_max + 5
    return img[..., 2].astype(int) - img[..., 0] > 0.5 * (sky_min + ground_max)


def test_odd_cameras_show_what_is_there(building):
    """Cameras inside the domain, inside the block, looking up and below the ground each see what
    they should; with air and vectors on too, the frame is drawn and differs."""
    scene, _, canvas, _ = building
    box = scene.buildings[0].box

    def frame(position, lookat):
        cam = Camera(np.array(position), np.array(lookat), 60.0)
        plain = canvas.render(cam, RenderOptions(snow_size=0.05))
        busy = canvas.render(cam, RenderOptions(show_air=True, show_vectors=True))
        assert busy.shape == (H, W, 3) and not np.array_equal(plain, busy)
        return plain

    out = frame((26.0, 12.0, 26.0), (60.0, 12.0, 26.0))       # inside the domain, looking out along +x
    assert sky_like(out[:H // 4]).mean() > 0.8 and sky_like(out[-H // 4:]).mean() < 0.2
    assert box.min[1] < 10.0 < box.max[1] and box.min[0] < 26.0 < box.max[0]
    inside = frame((26.0, 10.0, 26.0), (26.0, 10.0, 0.0))      # inside the block: faces are one-sided,
    assert sky_like(inside[:H // 4]).mean() > 0.8               # so it sees out: sky above, ground below
    assert sky_like(inside[-H // 4:]).mean() < 0.2
    up = frame((26.0, 12.0, 80.0), (26.0, 60.0, 26.0))         # looking up: sky fills the top half
    assert sky_like(up[:H // 2]).mean() > 0.9
    below = frame((26.0, -5.0, 80.0), (26.0, 12.0, 26.0))      # below the ground: its underside above,
    assert below[:H // 4].mean() < 70                           # dark (no sun there), the sky below
    assert sky_like(below[-H // 8:]).mean() > 0.9


def test_frame_size_is_bounded(building):
    _, sim, _, _ = building
    for w, h in ((MAX_SIDE + 1, 16), (16, MAX_SIDE + 1), (MAX_SIDE, MAX_PIXELS // MAX_SIDE + 1), (0, 16),
                 (100000, 100000)):
        with pytest.raises(ValueError, match="frame size"):
            CanvasRenderer(sim, w, h)


def test_buffers_are_freed_on_close(building):
    """Each renderer's buffers are one SNode tree; closing it frees the tree for the next one, so
    building renderers in a loop does not run into Taichi's 512 trees per process."""
    import taichi as ti
    _, sim, _, camera = building
    prog = ti.lang.impl.get_runtime().prog
    CanvasRenderer(sim, 32, 16).close()
    before = prog.get_snode_tree_size()           # the high-water mark of tree ids; freed ids are reused
    for _ in range(20):
        c = CanvasRenderer(sim, 32, 16)
        c.close()
    assert prog.get_snode_tree_size() == before


def test_degenerate_camera_is_refused(building):
    _, _, canvas, _ = building
    with pytest.raises(ValueError, match="degenerate camera"):
        canvas.render(Camera(np.array([26.0, 40.0, 26.0]), np.array([26.0, 0.0, 26.0])))   # straight down


def test_flake_at_the_lens_is_drawn_capped(still):
    _, sim, canvas, camera = still
    f = camera.basis()[2]
    place(sim, [camera.position + 0.2 * f, camera.position - 1.0 * f])     # in front, behind
    img = canvas.render(camera, RenderOptions(show_vectors=True))
    row, col = H // 2, W // 2
    assert white(img[row - 2:row + 3, col - 2:col + 3]).all()
    assert white(img).mean() < 0.5


def test_nan_flake_draws_nothing(still):
    _, sim, canvas, camera = still
    behind = camera.position - camera.basis()[2]
    opts = RenderOptions(show_vectors=True)
    place(sim, [behind, behind])
    empty = canvas.render(camera, opts)
    place(sim, [[np.nan, 1.0, 1.0], behind], [[1.0, 0.0, 0.0], [np.inf, 0.0, 0.0]])
    assert np.array_equal(canvas.render(camera, opts), empty)


def test_save_full_size_frames(building, mover):
    """Headless screenshots at 1280x720, written for a person to look at (not compared)."""
    sealed = load("sealed")
    jobs = (("building", building[1], building[0], 240, RenderOptions()),
            ("sealed", Simulation(sealed), sealed, 240, RenderOptions(show_vectors=True)),
            ("mover", mover[1], mover[0], 120, RenderOptions(show_vectors=True)))
    for name, sim, scene, steps, opts in jobs:
        snap = sim.snapshot()
        sim.step(steps - sim.steps_done)
        canvas = CanvasRenderer(sim)
        img = canvas.render(Camera.for_scene(scene), opts)
        snow = white(img) if opts.show_vectors else \
            lifted(img, canvas.render(Camera.for_scene(scene), dataclasses.replace(opts, snow_size=0.0)))
        canvas.close()
        sim.restore(snap)                              # the module's fixtures keep their state
        assert img.shape == (720, 1280, 3)
        assert snow.sum() > 500 and img.std() > 20
        imageio.imwrite(OUT / f"canvas_{name}.png", img)


# ---------------------------------------------------------------- the grid wind on a slice
def block_grid(scene, shape=(13, 8, 13), wind=(-4.0, 0.0, 0.0), lee=0.5):
    """A synthetic grid snapshot over the scene's domain: a uniform wind, the buildings' cells solid
    (zero velocity), and `lee` x the wind in the 3 cells behind the block (x below it)."""
    size = np.asarray(scene.domain.size, float)
    h = size / np.array(shape, float)
    c = (np.indices(shape).transpose(1, 2, 3, 0) + 0.5) * h
    vel = np.broadcast_to(np.asarray(wind, float), shape + (3,)).copy()
    solid = np.zeros(shape, bool)
    for b in scene.buildings:
        box = b.box
        solid |= np.all((c >= box.min) & (c <= box.max), axis=-1)
        behind = (c[..., 0] < box.min[0]) & (c[..., 0] > box.min[0] - 3 * h[0]) & \
                 (c[..., 2] > box.min[2]) & (c[..., 2] < box.max[2])
        vel[behind] *= lee
    vel[solid] = 0.0
    return {"grid_vel": vel, "grid_solid": solid}


def windy(img):
    """Pixels of the wind's arrows: bright green (cyan to yellow ramp), not white snow or the frame."""
    g = img[..., 1].astype(int)
    return (g > 200) & (np.minimum(img[..., 0], img[..., 2]).astype(int) < 170)


def test_wind_slice_arrows_follow_the_cells():
    from taichi_snow.render import wind_arrows
    scene = load("building")
    grid = block_grid(scene)
    size = scene.domain.size
    h = size / np.array([13, 8, 13])
    assert wind_arrows.default_slice_height(scene) == pytest.approx(10.0)       # half the block's 20 m
    assert wind_arrows.default_slice_height(load("calm")) == pytest.approx(0.25 * load("calm").domain.size[1])
    ws = wind_arrows.wind_slice(grid, size, 10.0)
    assert ws["layer"] == 2 and ws["y"] == pytest.approx(2.5 * h[1]) and ws["stride"] == 1
    solid = grid["grid_solid"][:, 2]
    assert 0 < solid.sum() and ws["arrows"] == solid.size - solid.sum()   # one arrow per fluid cell
    seg = ws["segments"]
    assert seg.shape == (3 * ws["arrows"] + 4, 2, 3) and np.allclose(seg[..., 1], ws["y"])
    shafts = seg[:-4:3]
    mid = 0.5 * (shafts[:, 0] + shafts[:, 1])
    i, k = (np.rint(mid[:, a] / h[a] - 0.5).astype(int) for a in (0, 2))
    assert np.allclose(mid[:, 0], (i + 0.5) * h[0]) and np.allclose(mid[:, 2], (k + 0.5) * h[2])
    assert not solid[i, k].any()                                          # none in a solid cell
    d = shafts[:, 1] - shafts[:, 0]
    assert np.all(d[:, 0] < 0) and np.allclose(d[:, 1:], 0.0)             # all point along the wind, -x
    length = np.linalg.norm(d, axis=1)
    assert length.max() == pytest.approx(wind_arrows.ARROW_CELLS * h.min())      # the fastest: ~ a cell
    speed = np.linalg.norm(grid["grid_vel"][i, 2, k], axis=1)
    assert np.allclose(length / length.max(), speed / speed.max())        # lengths go as the speed
    assert np.allclose(ws["level"][:-4:3], speed / speed.max()) and np.all(ws["level"][-4:] == -1)
    barbs = seg[1:-4:3], seg[2:-4:3]
    for b in barbs:                                                        # the head sits at the tip,
        assert np.allclose(b[:, 0], shafts[:, 1])                         # its barbs back along +x
        assert np.all(b[:, 1, 0] > shafts[:, 1, 0])
    assert np.allclose(barbs[0][:, 1, 2] - shafts[:, 1, 2], -(barbs[1][:, 1, 2] - shafts[:, 1, 2]))
    assert wind_arrows.wind_slice(grid, size, -5.0)["layer"] == 0 and wind_arrows.wind_slice(grid, size, 1e9)["layer"] == 7
    grid["grid_vel"][0, 2, 0] = np.nan                                     # a blown-up cell: no arrow,
    assert wind_arrows.wind_slice(grid, size, 10.0)["arrows"] == ws["arrows"] - 1   # the rest as before
    still = {"grid_vel": np.zeros((4, 2, 4, 3)), "grid_solid": np.zeros((4, 2, 4), bool)}
    assert wind_arrows.wind_slice(still, size, 1.0)["arrows"] == 0                # no wind: the outline only


def test_wind_slice_fine_grid_is_block_averaged():
    from taichi_snow.render import wind_arrows
    rng = np.random.default_rng(3)
    shape = (100, 4, 60)
    vel = rng.normal(size=shape + (3,))
    solid = rng.random(shape) < 0.3
    solid[:3, 1, :3] = True                                               # a block wholly solid
    ws = wind_arrows.wind_slice({"grid_vel": vel, "grid_solid": solid}, (100.0, 4.0, 60.0), 1.2)
    s = ws["stride"]
    assert s == 3 and ws["layer"] == 1 and len(ws["segments"]) <= wind_arrows.capacity(shape)
    assert ws["arrows"] == 34 * 20 - 1                                    # ceil(100/3) x 60/3, less one
    shafts = ws["segments"][:-4:3]
    mid = 0.5 * (shafts[:, 0] + shafts[:, 1])
    d = shafts[:, 1] - shafts[:, 0]
    for q in (0, 17, len(mid) - 1):                                       # brute force, block by block
        bi, bk = int(mid[q, 0] // s), int(mid[q, 2] // s)
        cells = [(i, k) for i in range(bi * s, min(bi * s + s, 100)) for k in range(bk * s, bk * s + s)
                 if not solid[i, 1, k]]
        mean = np.mean([vel[i, 1, k] for i, k in cells], axis=0)
        assert np.allclose(d[q] / np.linalg.norm(d[q]), mean / np.linalg.norm(mean))


@pytest.fixture(scope="module")
def wind_canvas(building):
    """A canvas on the building scene whose grid wind is whatever holder["grid"] holds (one canvas:
    each new one compiles its kernels)."""
    scene, sim, _, camera = building
    holder = {"grid": block_grid(scene)}
    canvas = CanvasRenderer(sim, W, H, wind=lambda: holder["grid"])
    yield scene, canvas, camera, holder
    canvas.close()


def test_canvas_draws_the_grid_wind(building, wind_canvas):
    scene, canvas, camera, holder = wind_canvas
    holder["grid"] = block_grid(scene)
    opts = RenderOptions(snow_size=0.05)
    img = canvas.render(camera, opts)
    assert windy(img).sum() > 300
    assert windy(canvas.render(camera, RenderOptions(snow_size=0.05, show_wind=False))).sum() == 0
    assert building[2].wind_capacity == 0 and windy(building[2].render(camera, opts)).sum() == 0   # particles
    assert np.array_equal(img, canvas.render(camera, opts))               # the same bytes every time
    assert brick(img[pixel(camera, 0.5 * (scene.buildings[0].box.min + scene.buildings[0].box.max))])
    # the slider's height moves the slice: higher up the screen when higher in the world
    rows = {}
    for y in (3.0, 25.0):
        lit = windy(canvas.render(camera, RenderOptions(snow_size=0.05, slice_height=y)))
        rows[y] = np.nonzero(lit)[0].mean()
        assert canvas.last_slice["y"] == pytest.approx((np.floor(y / 4.0) + 0.5) * 4.0)
    assert rows[25.0] < rows[3.0] - 10


def test_canvas_wind_arrow_points_downwind(wind_canvas):
    """One arrow alone, seen from close by: its head (two barbs) is drawn at the downwind end, so
    more of it lies there."""
    scene, canvas, _, _ = wind_canvas
    shape = (13, 8, 13)
    centre = (np.array([3, 2, 3]) + 0.5) * scene.domain.size / np.array(shape)
    camera = Camera(centre + [0.0, 8.0, 7.0], centre, 45.0)
    for sign in (-1.0, 1.0):
        vel = np.zeros(shape + (3,))
        vel[3, 2, 3] = (sign * 3.0, 0.0, 0.0)
        holder = wind_canvas[3]
        holder["grid"] = {"grid_vel": vel, "grid_solid": np.zeros(shape, bool)}
        img = canvas.render(camera, RenderOptions(snow_size=0.01))
        tail, tip = canvas.last_slice["segments"][0]
        assert canvas.last_slice["arrows"] == 1 and np.sign(tip[0] - tail[0]) == sign
        lit = windy(img)
        near = []
        for end in (tail, tip):
            r, c = pixel(camera, end)
            near.append(lit[r - 6:r + 7, c - 6:c + 7].sum())
        assert near[1] > 1.5 * near[0] > 0, near


def test_canvas_draws_a_real_grid_wind():
    """The building scene on grid air: the canvas reads the Simulation's grid; the arrows blow
    toward -x, slower in the block's lee than upstream of it, scaled from the snapshot's own velocities."""
    scene = load("building").replace(**{"air.model": "grid"})
    with Simulation(scene) as sim:
        sim.step(48)
        canvas = CanvasRenderer(sim, W, H)
        try:
            camera = Camera.for_scene(scene)
            img = canvas.render(camera, RenderOptions(snow_size=0.05))
            ws = canvas.last_slice
            snap = sim.snapshot()
        finally:
            canvas.close()
    assert canvas.wind_capacity > 0 and windy(img).sum() > 200
    box = scene.buildings[0].box
    assert ws["layer"] == 2 and box.min[1] < ws["y"] < box.max[1]         # through the block
    shafts = ws["segments"][:-4:3]
    d = shafts[:, 1] - shafts[:, 0]
    mid = 0.5 * (shafts[:, 0] + shafts[:, 1])
    assert d[:, 0].mean() < 0                                              # the wind blows toward -x
    across = (mid[:, 2] > box.min[2]) & (mid[:, 2] < box.max[2])
    lee = across & (mid[:, 0] < box.min[0]) & (mid[:, 0] > box.min[0] - 12.0)
    upstream = across & (mid[:, 0] > box.max[0] + 12.0)
    speed = np.linalg.norm(d, axis=1)
    assert lee.sum() >= 5 and upstream.sum() >= 5
    assert speed[lee].mean() < 0.8 * speed[upstream].mean()
    v = snap["grid_vel"][:, ws["layer"]]                                   # the arrows are the snapshot's
    fastest = np.linalg.norm(v[~snap["grid_solid"][:, ws["layer"]]], axis=1).max()
    assert ws["max_speed"] == pytest.approx(fastest, rel=1e-9)


# ---------------------------------------------------------------- the snow cover and the snowfall look
COVERED = {"name": "covered", "air": {"model": "none"}, "domain": {"cells": [4, 3, 4], "spacing": 4.0},
           "snow": {"count": 3}, "buildings": [{"box": {"min": [8, 0, 6], "max": [12, 4, 10]}}],
           "cover": {"cell": 1.0}}
DRIFT_TOP = 0.6                      # m: the drift's crest, at x = 5, z = 8 (windward of the block)
ROOF = 0.25                          # m of snow on the block's roof
THIN = 0.005                         # m on the strip x > 13


def drift_depths(cover):
    """A hand-made cover: a drift, snow on the roof, a thin strip, bare ground elsewhere."""
    x = (np.arange(cover.shape[0]) + 0.5) * cover.cell[0]
    z = (np.arange(cover.shape[1]) + 0.5) * cover.cell[1]
    X, Z = np.meshgrid(x, z, indexing="ij")
    depth = DRIFT_TOP * np.exp(-((X - 5.0) ** 2 / 2.0 + (Z - 8.0) ** 2 / 6.0))
    depth[(X > 8) & (X < 12) & (Z > 6) & (Z < 10)] = ROOF
    depth[X > 13] = THIN
    return depth


def lay(sim, depth):
    c = sim.cover
    c.top.from_numpy(np.round(np.asarray(depth) / c.dq).astype(np.int32))


@pytest.fixture(scope="module")
def covered():
    scene = Scene.from_dict(COVERED)
    sim = Simulation(scene)
    camera = Camera.for_scene(scene)
    lay(sim, drift_depths(sim.cover))
    place(sim, [camera.position - camera.basis()[2] * (k + 1) for k in range(3)])   # the flakes behind the lens
    return scene, sim, CanvasRenderer(sim, W, H), camera


def brightness(img, camera, point):
    row, col = pixel(camera, point)
    return float(img[row, col].astype(float).mean())


def test_cover_is_drawn_on_the_ground_and_the_roofs(covered):
    """The drift's crest and the roof are white with the cover and not without; bare ground is the
    same either way; the drift stands in front of the ground (its depth is nearer)."""
    _, sim, canvas, camera = covered
    on = canvas.render(camera)
    depth_on = canvas.depth.to_numpy()
    off = canvas.render(camera, RenderOptions(show_cover=False))
    depth_off = canvas.depth.to_numpy()
    crest, roof, bare = [5.0, DRIFT_TOP, 8.0], [10.0, 4.0 + ROOF, 8.0], [2.0, 0.0, 14.5]
    for p in (crest, roof):
        assert brightness(on, camera, p) > brightness(off, camera, p) + 50
        row, col = pixel(camera, p)
        assert on[row, col].min() > 170 and not brick(on[row, col])
    row, col = pixel(camera, bare)
    assert np.array_equal(on[row, col], off[row, col])
    row, col = pixel(camera, crest)
    assert depth_on[row, col] < depth_off[row, col] - 0.1
    assert canvas.has_cover and len(canvas.cover_levels) == 2      # the ground and the roof


def test_thin_cover_lets_the_ground_show_through(covered):
    _, _, canvas, camera = covered
    on = canvas.render(camera)
    off = canvas.render(camera, RenderOptions(show_cover=False))
    strip, crest = [14.5, 0.0, 4.0], [5.0, DRIFT_TOP, 8.0]
    assert brightness(off, camera, strip) + 10 < brightness(on, camera, strip) < brightness(on, camera, crest) - 20


def test_cover_is_redrawn_as_it_changes(covered):
    """The cover is read every frame: a deeper drift draws another image, and the first cover again
    the first image (the background is kept only while the cover is unchanged)."""
    _, sim, canvas, camera = covered
    first = canvas.render(camera)
    depth = drift_depths(sim.cover)
    try:
        lay(sim, 2.0 * depth)
        deeper = canvas.render(camera)
        assert not np.array_equal(first, deeper)
        row, col = pixel(camera, [5.0, 2.0 * DRIFT_TOP, 8.0])
        assert deeper[row, col].min() > 170                        # the crest is higher on the screen
    finally:
        lay(sim, depth)
    assert np.array_equal(canvas.render(camera), first)


def test_scene_without_cover_ignores_the_cover_option(building):
    _, _, canvas, camera = building
    assert not canvas.has_cover
    assert np.array_equal(canvas.render(camera), canvas.render(camera, RenderOptions(show_cover=False)))


def test_soft_flakes_and_the_seed_dots(still):
    """The snowfall look draws a flake as a soft blob (brightest at its centre, fading outward, no
    pixel fully white); --vectors (show_vectors) draws the seed's hard white disc."""
    scene, sim, canvas, camera = still
    p = 0.5 * scene.domain.size
    place(sim, [p, camera.position - camera.basis()[2]])
    soft = canvas.render(camera, RenderOptions(snow_size=1.0)).astype(float).mean(-1)
    hard = canvas.render(camera, RenderOptions(snow_size=1.0, show_vectors=True)).astype(float).mean(-1)
    row, col = pixel(camera, p)
    assert hard[row, col] > 240 and soft[row, col] < hard[row, col] - 10
    line = soft[row, col - 8: col + 1][::-1]                        # from the centre leftward
    assert line[0] > line[3] > line[6] and np.all(np.diff(line) <= 1.0)
    ring = hard[row, col - 8: col + 1][::-1]
    assert np.abs(np.diff(ring)).max() > 60                         # a hard edge


def test_fast_flake_streaks_behind_it(still):
    scene, sim, canvas, camera = still
    p = 0.5 * scene.domain.size
    right = camera.basis()[0]
    place(sim, [p, camera.position - camera.basis()[2]], [150.0 * right, [0.0, 0.0, 0.0]])   # ~10 px in EXPOSURE
    img = canvas.render(camera, RenderOptions(snow_size=0.5)).astype(float).mean(-1)
    place(sim, [p, camera.position - camera.basis()[2]])
    row, col = pixel(camera, p)
    behind, ahead = img[row, col - 5], img[row, col + 5]           # moving right: the streak lies left
    assert behind > ahead + 10


def test_far_flakes_fade_into_the_haze(still):
    scene, sim, canvas, camera = still
    f = camera.basis()[2]
    near, far = camera.position + 12.0 * f, camera.position + 90.0 * f + 2.0 * camera.basis()[0]
    place(sim, [near, far])
    img = canvas.render(camera, RenderOptions(snow_size=0.3)).astype(float).mean(-1)
    bg = canvas.render(camera, RenderOptions(snow_size=0.0)).astype(float).mean(-1)
    lift = [img[r, c] - bg[r, c] for r, c in (pixel(camera, near), pixel(camera, far))]
    assert lift[0] > lift[1] + 20 and lift[1] >= 0


THREADS_SCRIPT = """
import sys, numpy as np
from taichi_snow import runtime
runtime.ensure("cpu", "f32", threads=int(sys.argv[1]))
from taichi_snow import Scene, Simulation
from taichi_snow.render import Camera, RenderOptions
from taichi_snow.render.canvas import CanvasRenderer
sys.path.insert(0, sys.argv[3])
from test_canvas import COVERED, drift_depths, lay
doc = dict(COVERED, snow={"count": 400})
scene = Scene.from_dict(doc)
sim = Simulation(scene)
lay(sim, drift_depths(sim.cover))
snap = sim.snapshot()
rng = np.random.default_rng(5)
snap["snow_pos"] = rng.uniform(0.0, 1.0, (400, 3)) * scene.domain.size
snap["snow_vel"] = rng.normal(0.0, 4.0, (400, 3))
sim.restore(snap)
img = CanvasRenderer(sim, 160, 90).render(Camera.for_scene(scene), RenderOptions(snow_size=0.6))
np.save(sys.argv[2], img)
"""


def test_cover_and_flakes_are_identical_on_any_thread_count(tmp_path):
    """The cover (per pixel) and the soft flakes (integer atomic max) give the same bytes on 1 and
    3 threads (two processes, run side by side)."""
    import subprocess
    import sys
    outs = [tmp_path / f"t{n}.npy" for n in (1, 3)]
    procs = [subprocess.Popen([sys.executable, "-c", THREADS_SCRIPT, str(n), str(o), str(ROOT / "tests")], cwd=ROOT,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for n, o in zip((1, 3), outs)]
    for p in procs:
        out, _ = p.communicate(timeout=600)
        assert p.returncode == 0, out[-2000:]
    a, b = (np.load(o) for o in outs)
    assert a.std() > 10 and np.array_equal(a, b)
