"""Rendering as a user sees it: GGUI headless, the real window under Xvfb, videos, no display."""
import os
import shutil
import subprocess
import sys
import time

import imageio.v2 as imageio
import numpy as np
import pytest
import taichi as ti

from conftest import ROOT
from taichi_snow import Scene, Simulation
from taichi_snow.render import VIDEO_EXTS, Camera, RenderOptions, palette, render_run, video_writer, vulkan_available

KEEP_TAICHI = True     # module-scoped fixtures hold Simulations: no fresh runtime per test (conftest)
pytestmark = pytest.mark.xdist_group("render")   # ... and one worker builds them, once (--dist loadgroup)

IN_CI = os.environ.get("CI") == "true"


def require(ok, what):
    """Skip for want of `what`; in CI (CI=true), which installs it, fail instead."""
    if not ok:
        (pytest.fail if IN_CI else pytest.skip)(f"{what} is missing" + (" in CI, which installs it" if IN_CI else ""))


def require_vulkan():
    require(vulkan_available(), "a Vulkan device (apt-get install mesa-vulkan-drivers)")


def cli(*args, env=None, timeout=900):
    return subprocess.run([sys.executable, "-m", "taichi_snow", *map(str, args)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


def mp4_frames(path):
    import imageio_ffmpeg
    gen = imageio_ffmpeg.read_frames(str(path))
    w, h = next(gen)["size"]
    return [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen]


def not_blank(img):
    img = np.asarray(img)[..., :3].astype(float)
    return img.std() > 8 and img.mean() > 20


def building_pixels(img, scene, cam, colour):
    """Fraction of a 7x7 grid over the block's camera-facing (+x) face that shows the block's colour."""
    b = scene.buildings[0].box
    t = np.linspace(0.15, 0.85, 7)
    pts = np.array([[b.max[0], b.min[1] + u * (b.max[1] - b.min[1]), b.min[2] + v * (b.max[2] - b.min[2])]
                    for u in t for v in t])
    h, w = img.shape[:2]
    x, y, _ = cam.project(pts, w, h)
    px = img[y.astype(int), x.astype(int)].astype(float) / 255
    warm = (px[:, 0] > px[:, 2] + 0.1) & (np.abs(px - np.asarray(colour)).max(axis=1) < 0.35)
    return warm.mean()


def white_pixels(img):
    return int(np.all(np.asarray(img)[..., :3] > 225, axis=-1).sum())


def colour_share(img, cam, points, colour, tol=0.2):
    """Share of the projected points whose pixel is within tol of colour (0..1 RGB), any brightness
    from 0.6x to 1.15x (GGUI lights surfaces)."""
    h, w = img.shape[:2]
    x, y, z = cam.project(np.asarray(points, float), w, h)
    assert np.all(z > 0) and np.all((0 <= x) & (x < w) & (0 <= y) & (y < h))
    px = img[y.astype(int), x.astype(int)].astype(float) / 255
    c = np.asarray(colour, float)
    ok = [any(np.abs(p - c * s).max() < tol for s in np.linspace(0.6, 1.15, 12)) for p in px]
    return float(np.mean(ok))


@pytest.mark.own_process
def test_ggui_headless_draws_what_the_canvas_draws():
    """The building scene: the block in brick; the mover scene: the mover's sphere in orange at the
    canvas's radius; the ground visible under the domain; a headless GGUI renderer frees its fields."""
    require_vulkan()
    from taichi_snow.render.ggui import HeadlessGGUI
    r = HeadlessGGUI(640, 360)
    try:
        scene = Scene.load(ROOT / "scenes" / "building.yaml")
        sim = Simulation(scene)
        sim.step(24)
        cam = Camera.for_scene(scene)
        img = r.render(sim, cam, RenderOptions(snow_size=0.05))
        assert img.shape == (360, 640, 3) and not_blank(img)
        assert building_pixels(img, scene, cam, palette.BUILDING) > 0.5
        size = scene.domain.size
        ground = [[u * size[0], 0.0, v * size[2]] for u in (0.55, 0.7, 0.85) for v in (0.1, 0.5, 0.9)]
        assert colour_share(img, cam, ground, palette.GROUND, tol=0.12) > 0.7      # the footprint's ground
        sky = (img[:10].reshape(-1, 3).astype(float) / 255).mean(0)
        assert np.abs(sky - palette.SKY_FLAT).max() < 0.03
        sim.close()

        scene = Scene.load(ROOT / "scenes" / "mover.yaml")
        sim = Simulation(scene)
        sim.step(12)
        cam = Camera.for_scene(scene)
        img = r.render(sim, cam, RenderOptions(snow_size=0.05))
        snap = sim.snapshot()
        centre = snap["air_pos"][snap["air_kind"] == 3][0]
        radius = scene.snow.reach * scene.domain.spacing
        r_, u_, _ = cam.basis()
        inside = [centre + 0.5 * radius * (a * r_ + b * u_) for a in (-1, 0, 1) for b in (-1, 0, 1)]
        assert colour_share(img, cam, inside, palette.MOVER) > 0.8               # a sphere, orange
        outside = [centre + 1.6 * radius * (a * r_ + b * u_) for a, b in ((1, 0), (-1, 0), (0, 1), (0, -1))]
        assert colour_share(img, cam, outside, palette.MOVER) < 0.3               # of the canvas's radius
        trees = ti.lang.impl.get_runtime().prog.get_snode_tree_size()
        for _ in range(3):                                                      # a new sim: the old drawer goes
            sim.close()
            sim = Simulation(scene)
            r.render(sim, cam, RenderOptions())
        assert ti.lang.impl.get_runtime().prog.get_snode_tree_size() <= trees + 1
        sim.close()
    finally:
        r.close()


@pytest.mark.own_process
def test_ggui_draws_the_grid_wind_where_the_canvas_does():
    """The same synthetic grid wind through both renderers: the arrows (cyan to yellow) cover the
    same part of the frame; hidden with show_wind off."""
    require_vulkan()
    from taichi_snow.render.canvas import CanvasRenderer
    from taichi_snow.render.ggui import GGUIDrawer, HeadlessGGUI
    from test_canvas import block_grid, windy
    scene = Scene.load(ROOT / "scenes" / "building.yaml")
    grid = block_grid(scene)
    cam = Camera.for_scene(scene)
    r = HeadlessGGUI(640, 360)
    with Simulation(scene) as sim:
        try:
            r.drawer = GGUIDrawer(sim, wind=lambda: grid)
            opts = RenderOptions(snow_size=0.02)
            img = r.render(sim, cam, opts)
            assert r.drawer.last_slice["arrows"] > 100
            off = r.render(sim, cam, RenderOptions(snow_size=0.02, show_wind=False))
            canvas = CanvasRenderer(sim, 640, 360, wind=lambda: grid)
            ref = canvas.render(cam, opts)
            canvas.close()
        finally:
            r.close()
    lit, ref_lit = windy(img), windy(ref)
    assert lit.sum() > 500 and windy(off).sum() == 0
    assert 1.0 < lit.sum() / ref_lit.sum() < 3.5          # GGUI's lines are 2 px wide (WIND_WIDTH), the canvas's ~1
    for axis in (0, 1):                                      # the same place on the screen, to a few pixels
        assert abs(np.nonzero(lit)[axis].mean() - np.nonzero(ref_lit)[axis].mean()) < 6


@pytest.mark.own_process
def test_ggui_draws_the_cover_and_both_snow_looks():
    """The hand-made cover of test_canvas: the drift's crest and the roof white with the cover and
    not without, bare ground alike; the seed's look (show_vectors) draws a moving flake's vector in
    dark blue, the snowfall look draws none but the flake, soft, where it is."""
    require_vulkan()
    from taichi_snow.render.ggui import HeadlessGGUI
    from test_canvas import COVERED, DRIFT_TOP, ROOF, drift_depths, lay
    scene = Scene.from_dict(COVERED)
    cam = Camera.for_scene(scene)
    r = HeadlessGGUI(320, 180)
    with Simulation(scene) as sim:
        try:
            lay(sim, drift_depths(sim.cover))
            snap = sim.snapshot()
            behind = cam.position - cam.basis()[2]
            snap["snow_pos"] = np.array([behind, behind, behind])
            snap["snow_vel"] = np.zeros((3, 3))
            sim.restore(snap)
            on = r.render(sim, cam, RenderOptions())
            off = r.render(sim, cam, RenderOptions(show_cover=False))
            flake = np.array([4.0, 8.0, 12.0])
            snap["snow_pos"] = np.array([flake, behind, behind])
            snap["snow_vel"] = np.array([[0.0, -8.0, 0.0], [0.0] * 3, [0.0] * 3])
            sim.restore(snap)
            soft = r.render(sim, cam, RenderOptions(snow_size=0.3))
            seed = r.render(sim, cam, RenderOptions(snow_size=0.3, show_vectors=True, vector_scale=1.0))
        finally:
            r.close()

    def at(img, p):
        x, y, _ = cam.project(np.asarray([p], float), 320, 180)
        return img[int(y[0]), int(x[0])].astype(float)
    for p in ([5.0, DRIFT_TOP, 8.0], [10.0, 4.0 + ROOF, 8.0]):
        assert at(on, p).mean() > at(off, p).mean() + 40 and at(on, p).min() > 150
    assert np.abs(at(on, [2.0, 0.0, 14.5]) - at(off, [2.0, 0.0, 14.5])).max() <= 3
    blue = lambda img: (img[..., 2].astype(int) > img[..., 0].astype(int) + 40) & (img[..., 0] < 90)
    assert blue(seed).sum() > blue(on).sum() + 3 and blue(soft).sum() <= blue(on).sum()
    assert at(soft, flake).mean() > at(on, flake).mean() + 20


@pytest.fixture(scope="module")
def xvfb():
    require(shutil.which("Xvfb") is not None, "Xvfb (apt-get install xvfb)")
    display = ":97"
    proc = subprocess.Popen(["Xvfb", display, "-screen", "0", "1600x900x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.5)
    yield display
    proc.terminate()
    proc.wait(timeout=10)


def test_window_runs_and_saves_a_screenshot(xvfb, tmp_path):
    require_vulkan()
    shot = tmp_path / "window.png"
    env = dict(os.environ, DISPLAY=xvfb)
    r = cli("run", "scenes/building.yaml", "--max-frames", 30, "--screenshot", shot, "--size", "640x360", env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    img = imageio.imread(shot)
    assert not_blank(img) and white_pixels(img) > 50


def test_no_display_takes_the_headless_path(tmp_path):
    shot = tmp_path / "headless.png"
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = cli("run", "scenes/calm.yaml", "--max-frames", 12, "--screenshot", shot, "--size", "320x180", env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "no display" in r.stderr and str(shot) in r.stdout
    assert not_blank(imageio.imread(shot))


@pytest.mark.parametrize("renderer", ["canvas", "ggui"])
@pytest.mark.parametrize("ext", ["gif", "mp4"])
def test_video_has_n_frames(tmp_path, renderer, ext):
    if renderer == "ggui":
        require_vulkan()
    video, png = tmp_path / f"v.{ext}", tmp_path / "last.png"
    r = cli("render", "scenes/mover.yaml", "--frames", 12, "--every", 3, "--video", video, "--out", png,
            "--renderer", renderer, "--size", "160x96")
    assert r.returncode == 0, r.stderr[-2000:]
    frames = imageio.mimread(video) if ext == "gif" else mp4_frames(video)
    assert len(frames) == 4
    assert all(not_blank(f) for f in frames)
    assert not_blank(imageio.imread(png))


def test_export_ply_and_npz(tmp_path):
    for fmt in ("ply", "npz"):
        r = cli("simulate", "scenes/mover.yaml", "--steps", 6, "--export", tmp_path / fmt, "--format", fmt,
                "--every", 3, "--json")
        assert r.returncode == 0, r.stderr[-2000:]
    plys = sorted(os.listdir(tmp_path / "ply"))
    assert plys == [f"{k}_{n:06d}.ply" for k in ("air", "snow") for n in (0, 3, 6)]
    with open(tmp_path / "ply" / "snow_000006.ply", "rb") as f:
        head = f.read(400).decode("latin-1")
    assert "element vertex 1000" in head and "property float vx" in head and "property int kind" in head
    z = np.load(tmp_path / "npz" / "frame_00006.npz")
    assert z["snow_pos"].shape == (1000, 3) and set(np.unique(z["air_kind"])) == {0, 1, 3}


def test_bad_video_and_size_refused_before_stepping(tmp_path):
    """A video suffix other than VIDEO_EXTS, or a frame beyond the bound, is a ValueError that names
    the cause, raised before the simulation takes a step."""
    assert VIDEO_EXTS == (".gif", ".mp4")
    scene = Scene.from_dict({"name": "tiny", "domain": {"cells": [4, 4, 4], "spacing": 1.0}, "snow": {"count": 5}})
    with Simulation(scene) as sim:
        cam = Camera.for_scene(scene)
        with pytest.raises(ValueError, match=r"\.gif or \.mp4, not '\.avi'"):
            render_run(sim, cam, RenderOptions(), 3, video=tmp_path / "x.avi", renderer="canvas", size=(32, 32))
        with pytest.raises(ValueError, match="frame size 100000x100000"):
            render_run(sim, cam, RenderOptions(), 3, out_png=tmp_path / "x.png", renderer="canvas",
                       size=(100000, 100000))
        assert sim.steps_done == 0
        assert not (tmp_path / "x.avi").exists()
    with pytest.raises(ValueError, match="no suffix"):
        video_writer(tmp_path / "video", 24)


def test_ci_fails_where_a_desktop_skips(monkeypatch):
    here = sys.modules[__name__]
    monkeypatch.setattr(here, "IN_CI", False)
    with pytest.raises(pytest.skip.Exception):
        require(False, "a thing")
    monkeypatch.setattr(here, "IN_CI", True)
    with pytest.raises(pytest.fail.Exception, match="missing in CI"):
        require(False, "a thing")
    require(True, "a thing")
