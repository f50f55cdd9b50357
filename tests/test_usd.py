"""USD export (taichi_snow/export/usd.py, `simulate --export DIR --format usd`) and `--cover-obj`:
the stage opened with pxr holds the snow (and the free air) as time-sampled points equal to the
snapshots, the buildings and terrain as static meshes on the scene's boxes, the cover as a
time-sampled height grid at base + depth, the camera, and metres with y up."""
import json
import subprocess
import sys

import numpy as np
import pytest

from pxr import Gf, Usd, UsdGeom  # noqa: E402   the extra usd (installed by the test extra)

from conftest import ROOT  # noqa: E402
from taichi_snow import cli  # noqa: E402
from taichi_snow.export.usd import FLAKE_WIDTH, UsdWriter, write_cover_obj  # noqa: E402
from taichi_snow.scene import Scene  # noqa: E402
from taichi_snow.simulation import Simulation  # noqa: E402

KEEP_TAICHI = True     # a module-scoped fixture holds a Simulation: no fresh runtime per test (conftest)
pytestmark = pytest.mark.xdist_group("usd")   # ... and one worker builds it, once (--dist loadgroup)

BOXES = [([8, 0, 8], [20, 12, 20]), ([30, 0, 28], [44, 6, 40])]
SCENE = {
    "name": "usd-small", "seed": 4,
    "time": {"dt": 0.1},
    "snow": {"count": 300, "fall_speed": 3.0},
    "buildings": [{"box": {"min": lo, "max": hi}} for lo, hi in BOXES],
    "cover": {"cell": 4.0, "accelerate": 36000},
    "camera": {"position": [70, 30, 90], "lookat": [26, 6, 26], "fov": 40},
}
STEPS = (0, 2, 4, 6)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The small scene (particle air, two boxes, a cover) written at steps 0, 2, 4, 6 with the air."""
    scene = Scene.from_dict(SCENE)
    path = tmp_path_factory.mktemp("usd") / "run.usd"
    snaps = {}
    with Simulation(scene) as sim:
        writer = UsdWriter(path, scene, sim.dt, export_air=True)
        for k, step in enumerate(STEPS):
            if k:
                sim.step(step - sim.steps_done)
            snaps[step] = sim.snapshot()
            writer.add_frame(step, snaps[step])
        writer.close()
    stage = Usd.Stage.Open(str(path))
    return scene, snaps, stage, path


def _array(attr, t=None):
    return np.array(attr.Get() if t is None else attr.Get(Usd.TimeCode(t)))


def test_the_stage_is_binary_in_metres_with_y_up_and_plays_in_real_time(run):
    scene, _, stage, path = run
    assert path.read_bytes()[:8] == b"PXR-USDC"                     # the binary crate
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert UsdGeom.GetStageUpAxis(stage) == "Y"
    assert stage.GetDefaultPrim().GetPath() == "/World"
    assert stage.GetTimeCodesPerSecond() == pytest.approx(1.0 / scene.time.dt)
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (STEPS[0], STEPS[-1])
    kinds = {str(p.GetPath()): p.GetTypeName() for p in stage.Traverse()}
    assert kinds == {"/World": "Xform", "/World/Buildings": "Scope", "/World/Buildings/building_0": "Mesh",
                     "/World/Buildings/building_1": "Mesh", "/World/Terrain": "Mesh", "/World/Camera": "Camera",
                     "/World/Snow": "Points", "/World/Air": "Points", "/World/Cover": "Mesh"}


@pytest.mark.parametrize("name", ["Snow", "Air"])
def test_points_are_the_snapshots_at_every_sample(run, name):
    """One sample per frame written; each holds every flake (free air particle), equal to that step's
    snapshot in float32; the extent, authored and computed, holds them and lies in the domain."""
    scene, snaps, stage, _ = run
    pts = UsdGeom.Points(stage.GetPrimAtPath(f"/World/{name}"))
    attr = pts.GetPointsAttr()
    assert attr.GetTimeSamples() == list(STEPS)
    assert pts.GetVelocitiesAttr().GetTimeSamples() == list(STEPS)
    size = np.asarray(scene.domain.size)
    for step, snap in snaps.items():
        if name == "Snow":
            pos, vel = snap["snow_pos"], snap["snow_vel"]
            assert len(pos) == scene.snow.count
        else:
            free = snap["air_kind"] == 0
            pos, vel = snap["air_pos"][free], snap["air_vel"][free]
            assert 0 < len(pos) < len(snap["air_kind"])              # free air only
        p = _array(attr, step)
        assert p.dtype == np.float32 and p.shape == pos.shape
        assert np.array_equal(p, pos.astype(np.float32))
        assert np.array_equal(_array(pts.GetVelocitiesAttr(), step), vel.astype(np.float32))
        widths = _array(pts.GetWidthsAttr(), step)
        assert widths.shape == (len(pos),)
        half = 0.5 * widths.max()
        for ext in (_array(pts.GetExtentAttr(), step),
                    np.array(UsdGeom.Boundable.ComputeExtentFromPlugins(pts, Usd.TimeCode(step)))):
            assert np.all(ext[0] <= p.min(axis=0)) and np.all(ext[1] >= p.max(axis=0))
            assert np.all(ext[0] >= -half - 1e-5) and np.all(ext[1] <= size + half + 1e-5)
    if name == "Snow":
        assert np.all(_array(pts.GetWidthsAttr()) == np.float32(FLAKE_WIDTH))
        assert np.array_equal(_array(pts.GetIdsAttr()), np.arange(scene.snow.count))


def _mesh_bounds(stage, path, t=Usd.TimeCode.Default()):
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(path))
    counts = _array(mesh.GetFaceVertexCountsAttr())
    idx = _array(mesh.GetFaceVertexIndicesAttr())
    assert np.all(counts == 3) and len(idx) == 3 * len(counts)
    assert mesh.GetSubdivisionSchemeAttr().Get() == "none"
    assert len(mesh.GetNormalsAttr().Get(t)) > 0
    assert mesh.GetDisplayColorPrimvar().Get() is not None
    p = np.array(mesh.GetPointsAttr().Get(t))
    assert idx.max() < len(p)
    return mesh, p


def test_buildings_and_terrain_are_static_meshes_on_the_scene(run):
    scene, _, stage, _ = run
    for i, (lo, hi) in enumerate(BOXES):
        mesh, p = _mesh_bounds(stage, f"/World/Buildings/building_{i}")
        assert mesh.GetPointsAttr().GetNumTimeSamples() == 0
        assert np.allclose(p.min(axis=0), lo) and np.allclose(p.max(axis=0), hi)
        assert np.allclose(np.array(mesh.GetExtentAttr().Get()), [lo, hi])
    mesh, p = _mesh_bounds(stage, "/World/Terrain")
    assert mesh.GetPointsAttr().GetNumTimeSamples() == 0
    assert np.allclose(p.min(axis=0), 0) and np.allclose(p.max(axis=0), [52, 0, 52])   # the flat footprint


def test_the_cover_is_a_height_grid_at_base_plus_depth(run):
    """Sampled at every frame with fixed faces; its vertices over the column centres stand at
    cover_base + cover_depth of that step's snapshot; some snow has landed by the end."""
    scene, snaps, stage, _ = run
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Cover"))
    assert mesh.GetPointsAttr().GetTimeSamples() == list(STEPS)
    assert mesh.GetFaceVertexIndicesAttr().GetNumTimeSamples() == 0
    size = np.asarray(scene.domain.size)
    for step, snap in snaps.items():
        _, p = _mesh_bounds(stage, "/World/Cover", Usd.TimeCode(step))
        top = snap["cover_base"] + snap["cover_depth"]
        mx, mz = top.shape
        grid = p.reshape(mx + 2, mz + 2, 3)[1:-1, 1:-1]              # the vertices over the column centres
        cx, cz = (np.arange(mx) + 0.5) * size[0] / mx, (np.arange(mz) + 0.5) * size[2] / mz
        assert np.allclose(grid[..., 0], cx[:, None]) and np.allclose(grid[..., 2], cz[None, :])
        assert np.array_equal(grid[..., 1], top.astype(np.float32))
        ext = np.array(mesh.GetExtentAttr().Get(Usd.TimeCode(step)))
        assert np.allclose(ext, [p.min(axis=0), p.max(axis=0)])
    last = snaps[STEPS[-1]]
    assert last["cover_depth"].max() > 0 and np.any(last["cover_base"] > 0)    # snow, and roofs under it


def test_the_camera_looks_from_position_to_lookat_with_the_scene_fov(run):
    _, _, stage, _ = run
    cam = UsdGeom.Camera(stage.GetPrimAtPath("/World/Camera"))
    gf = cam.GetCamera(Usd.TimeCode.Default())
    assert gf.GetFieldOfView(Gf.Camera.FOVVertical) == pytest.approx(40.0, rel=1e-5)
    m = cam.ComputeLocalToWorldTransform(Usd.TimeCode.Default())
    pos = np.array(m.Transform(Gf.Vec3d(0, 0, 0)))
    ahead = np.array(m.TransformDir(Gf.Vec3d(0, 0, -1)))
    up = np.array(m.TransformDir(Gf.Vec3d(0, 1, 0)))
    right = np.array(m.TransformDir(Gf.Vec3d(1, 0, 0)))
    want = np.array([26, 6, 26]) - np.array([70, 30, 90])
    assert np.allclose(pos, [70, 30, 90])
    assert np.allclose(ahead, want / np.linalg.norm(want))
    assert up[1] > 0 and abs(right[1]) < 1e-9                  # y up, no roll
    assert np.allclose(np.cross(right, up), -ahead)           # a right-handed, unscaled frame


def test_the_cover_obj_holds_the_final_surface(run, tmp_path):
    import trimesh
    scene, snaps, _, _ = run
    snap = snaps[STEPS[-1]]
    path = write_cover_obj(tmp_path / "c.obj", snap, scene)
    m = trimesh.load(path, force="mesh", process=False)
    top = snap["cover_base"] + snap["cover_depth"]
    assert m.vertices[:, 1].max() == pytest.approx(top.max(), abs=1e-6)
    assert m.vertices[:, 1].min() == pytest.approx(top.min(), abs=1e-6)
    assert len(m.faces) == 2 * (top.shape[0] + 1) * (top.shape[1] + 1)


def test_no_cover_and_no_air_particles_give_no_prims(tmp_path):
    """A scene without a cover has no /World/Cover; a grid-air snapshot (no air particles) no
    /World/Air even with export_air. Plain snapshots: no Taichi here."""
    scene = Scene.from_dict({"name": "bare", "air": {"model": "grid"}, "snow": {"count": 5}})
    rng = np.random.default_rng(0)
    writer = UsdWriter(tmp_path / "bare.usda", scene, scene.time.dt, export_air=True)
    for step in (3, 5):
        writer.add_frame(step, {"snow_pos": rng.random((5, 3)) * 30, "snow_vel": rng.random((5, 3)),
                                "air_pos": np.zeros((0, 3)), "air_vel": np.zeros((0, 3)),
                                "air_kind": np.zeros(0, np.int32)})
    writer.close()
    assert (tmp_path / "bare.usda").read_text().startswith("#usda")
    stage = Usd.Stage.Open(str(tmp_path / "bare.usda"))
    assert not stage.GetPrimAtPath("/World/Cover") and not stage.GetPrimAtPath("/World/Air")
    assert not stage.GetPrimAtPath("/World/Buildings").GetChildren()
    assert UsdGeom.Points(stage.GetPrimAtPath("/World/Snow")).GetPointsAttr().GetTimeSamples() == [3, 5]
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (3, 5)


def test_cli_writes_one_usd_file_and_the_cover_obj(tmp_path):
    """`python -m taichi_snow simulate ... --export DIR --format usd --every 2 --cover-obj F.obj`:
    exit 0, DIR/<scene>.usd opens with a sample at steps 0, 2, 3 (the last), and the OBJ's top is
    the last cover sample's."""
    import trimesh
    import yaml
    scene_file = tmp_path / "s.yaml"
    scene_file.write_text(yaml.safe_dump(SCENE))
    out, obj = tmp_path / "out", tmp_path / "cover.obj"
    r = subprocess.run([sys.executable, "-m", "taichi_snow", "simulate", str(scene_file), "--steps", "3",
                        "--every", "2", "--export", str(out), "--format", "usd", "--cover-obj", str(obj), "--json"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1])["steps"] == 3
    stage = Usd.Stage.Open(str(out / "usd-small.usd"))
    assert stage is not None and not stage.GetPrimAtPath("/World/Air")     # no --export-air
    snow = UsdGeom.Points(stage.GetPrimAtPath("/World/Snow")).GetPointsAttr()
    assert snow.GetTimeSamples() == [0, 2, 3]
    assert all(len(snow.Get(t)) == SCENE["snow"]["count"] for t in (0, 2, 3))
    cover = np.array(UsdGeom.Mesh(stage.GetPrimAtPath("/World/Cover")).GetPointsAttr().Get(3))
    m = trimesh.load(obj, force="mesh", process=False)
    assert m.vertices[:, 1].max() == pytest.approx(cover[:, 1].max(), abs=1e-5)


def test_cli_flag_errors(tmp_path, capsys):
    """--cover-obj on a scene without a cover, or not .obj, and --export-air without usd: one line, exit 2."""
    for argv, flag, words in (
            (["calm", "--cover-obj", str(tmp_path / "c.obj")], "--cover-obj", "no snow cover"),
            (["calm", "--cover-obj", str(tmp_path / "c.ply")], "--cover-obj", "must end in .obj"),
            (["calm", "--export", str(tmp_path), "--export-air"], "--export-air", "only with --format usd"),
            (["calm", "--export-air", "--format", "usd"], "--export-air", "needs --export")):
        assert cli.main(["simulate", *argv, "--steps", "1"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and flag in err[0] and words in err[0], err
    assert not list(tmp_path.iterdir())


def test_a_diverged_run_still_writes_the_frames_before_it(tmp_path):
    """cli._export with a stand-in simulation (no Taichi) whose third step diverges: the stage is
    written with the frames of steps 0, 1, 2 and the error goes on to the caller (exit 3 there)."""
    import argparse
    from taichi_snow.watchdog import SimulationDiverged
    scene = Scene.from_dict({"name": "boom", "air": {"model": "none"}, "snow": {"count": 4}})

    class Diverging:
        def __init__(self):
            self.scene, self.dt, self.steps_done = scene, scene.time.dt, 0

        def snapshot(self):
            return {"snow_pos": np.full((4, 3), 1.0 + self.steps_done), "snow_vel": np.zeros((4, 3)),
                    "air_pos": np.zeros((0, 3)), "air_vel": np.zeros((0, 3)), "air_kind": np.zeros(0, np.int32)}

        def step(self, n):
            if self.steps_done == 2:
                raise SimulationDiverged(3, "snow", 0, "velocity")
            self.steps_done += n

    args = argparse.Namespace(export=str(tmp_path), format="usd", export_air=False, steps=10, every=1)
    with pytest.raises(SimulationDiverged):
        cli._export(Diverging(), args)
    stage = Usd.Stage.Open(str(tmp_path / "boom.usd"))
    attr = UsdGeom.Points(stage.GetPrimAtPath("/World/Snow")).GetPointsAttr()
    assert attr.GetTimeSamples() == [0, 1, 2]
    assert np.all(np.array(attr.Get(2)) == 3.0)
