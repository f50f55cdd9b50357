"""Rendering as a user sees it: GGUI headless, the real window under Xvfb, videos, no display."""
import os
import shutil
import subprocess
import sys
import time

import imageio.v2 as imageio
import numpy as np
import pytest

from conftest import ROOT
from taichi_snow import Scene, Simulation
from taichi_snow.camera import Camera
from taichi_snow.render import vulkan_available

needs_vulkan = pytest.mark.skipif(not vulkan_available(), reason="no Vulkan device (apt-get install mesa-vulkan-drivers)")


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


@needs_vulkan
def test_ggui_headless_renders_the_building():
    from taichi_snow.canvas import RenderOptions
    from taichi_snow.ggui_view import BUILDING_COLOR, HeadlessGGUI
    scene = Scene.load(ROOT / "taichi_snow" / "scenes" / "building.yaml")
    sim = Simulation(scene)
    sim.step(24)
    cam = Camera.for_scene(scene)
    r = HeadlessGGUI(640, 360)
    try:
        img = r.render(sim, cam, RenderOptions())
    finally:
        r.close()
    assert img.shape == (360, 640, 3) and not_blank(img)
    assert white_pixels(img) > 50
    assert building_pixels(img, scene, cam, BUILDING_COLOR) > 0.5


@pytest.fixture(scope="module")
def xvfb():
    if shutil.which("Xvfb") is None:
        pytest.skip("Xvfb is not installed (apt-get install xvfb)")
    display = ":97"
    proc = subprocess.Popen(["Xvfb", display, "-screen", "0", "1600x900x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.5)
    yield display
    proc.terminate()
    proc.wait(timeout=10)


@needs_vulkan
def test_window_runs_and_saves_a_screenshot(xvfb, tmp_path):
    shot = tmp_path / "window.png"
    env = dict(os.environ, DISPLAY=xvfb)
    r = cli("run", "taichi_snow/scenes/building.yaml", "--max-frames", 30, "--screenshot", shot, "--size", "640x360", env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    img = imageio.imread(shot)
    assert not_blank(img) and white_pixels(img) > 50


def test_no_display_takes_the_headless_path(tmp_path):
    shot = tmp_path / "headless.png"
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = cli("run", "taichi_snow/scenes/calm.yaml", "--max-frames", 12, "--screenshot", shot, "--size", "320x180", env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "no display" in r.stderr and str(shot) in r.stdout
    assert not_blank(imageio.imread(shot))


@pytest.mark.parametrize("renderer", ["canvas", pytest.param("ggui", marks=needs_vulkan)])
@pytest.mark.parametrize("ext", ["gif", "mp4"])
def test_video_has_n_frames(tmp_path, renderer, ext):
    video, png = tmp_path / f"v.{ext}", tmp_path / "last.png"
    r = cli("render", "taichi_snow/scenes/mover.yaml", "--frames", 12, "--every", 3, "--video", video, "--out", png,
            "--renderer", renderer, "--size", "160x96")
    assert r.returncode == 0, r.stderr[-2000:]
    frames = imageio.mimread(video) if ext == "gif" else mp4_frames(video)
    assert len(frames) == 4
    assert all(not_blank(f) for f in frames)
    assert not_blank(imageio.imread(png))


def test_export_ply_and_npz(tmp_path):
    for fmt in ("ply", "npz"):
        r = cli("simulate", "taichi_snow/scenes/mover.yaml", "--steps", 6, "--export", tmp_path / fmt, "--format", fmt,
                "--every", 3, "--json")
        assert r.returncode == 0, r.stderr[-2000:]
    plys = sorted(os.listdir(tmp_path / "ply"))
    assert plys == [f"{k}_{n:06d}.ply" for k in ("air", "snow") for n in (0, 3, 6)]
    with open(tmp_path / "ply" / "snow_000006.ply", "rb") as f:
        head = f.read(400).decode("latin-1")
    assert "element vertex 1000" in head and "property float vx" in head and "property int kind" in head
    z = np.load(tmp_path / "npz" / "frame_00006.npz")
    assert z["snow_pos"].shape == (1000, 3) and set(np.unique(z["air_kind"])) == {0, 1, 3}
