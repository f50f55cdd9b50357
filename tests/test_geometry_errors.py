"""Bad geometry is a one-line error naming the scene file, the line and the key (exit 2), found when
the scene is loaded: nothing reaches Taichi. Each case writes a real bad file beside a real scene."""
import subprocess
import sys
import warnings

import imageio.v3 as iio
import numpy as np
import pytest
import trimesh

from taichi_snow import cli
from taichi_snow.geometry.mesh import MeshRepaired
from taichi_snow.scene import Scene, SceneError

HEAD = "name: g\ndomain: {cells: [12, 6, 12], spacing: 2.0}\n"     # a 24 x 12 x 24 m domain


def scene_file(tmp_path, body, head=HEAD):
    path = tmp_path / "scene.yaml"
    path.write_text(head + body)
    return path


def error_of(path):
    with pytest.raises(SceneError) as info:
        Scene.load(path)
    return info.value


def house(tmp_path, name="house.obj", extents=(4.0, 3.0, 4.0)):
    m = trimesh.creation.box(extents=extents)
    m.apply_translation([0, extents[1] / 2, 0])
    m.export(tmp_path / name)
    return name


MESH_ENTRY = "buildings:\n  - {{mesh: {name}, position: [12, 0, 12]}}\n"     # the key's line is 4


def test_a_good_mesh_loads_and_round_trips(tmp_path):
    s = Scene.load(scene_file(tmp_path, MESH_ENTRY.format(name=house(tmp_path))))
    b = s.buildings[0]
    assert b.mesh == str(tmp_path / "house.obj") and list(b.position) == [12, 0, 12] and b.scale == 1.0
    assert Scene.from_dict(s.to_dict()) == s


@pytest.mark.parametrize("content, reason", [
    (None, "no such file"),
    (b"v 1 2\nf what\n\x00\x01garbage", "cannot read"),
    (b"# nothing but a comment\n", "holds no triangles"),
], ids=["missing", "unreadable", "empty"])
def test_a_missing_unreadable_or_empty_mesh_file(tmp_path, content, reason):
    if content is not None:
        (tmp_path / "bad.obj").write_bytes(content)
    e = error_of(scene_file(tmp_path, MESH_ENTRY.format(name="bad.obj")))
    assert (e.line, e.key) == (4, "buildings[0].mesh") and reason in e.reason, str(e)


def test_an_open_mesh_is_refused_and_a_nearly_closed_one_repaired(tmp_path):
    tube = trimesh.creation.cylinder(radius=1.0, height=2.0, sections=24)
    tube.update_faces(np.abs(tube.face_normals[:, 1]) < 0.5)    # the caps removed: two 24-edge holes
    tube.apply_translation([0, 1.0, 0])
    tube.export(tmp_path / "tube.obj")
    e = error_of(scene_file(tmp_path, MESH_ENTRY.format(name="tube.obj")))
    assert e.key == "buildings[0].mesh" and "not watertight" in e.reason, str(e)
    box = trimesh.creation.box(extents=(2, 2, 2))
    box.apply_translation([0, 1, 0])
    box.update_faces(np.arange(len(box.faces)) != 0)            # one triangle missing: trimesh fills it
    box.export(tmp_path / "nearly.obj")
    with pytest.warns(MeshRepaired):
        s = Scene.load(scene_file(tmp_path, MESH_ENTRY.format(name="nearly.obj")))
    assert s.buildings[0].mesh.endswith("nearly.obj")


@pytest.mark.parametrize("entry, key, reason", [
    ("buildings:\n  - {mesh: house.obj, position: [23, 0, 12]}\n", "buildings[0].position", "outside the domain"),
    ("buildings:\n  - {mesh: house.obj, position: [12, 0, 12], scale: 4}\n", "buildings[0].position",
     "into the snow's spawn box"),
    ("buildings:\n  - {mesh: house.obj, position: [12, 0, 12], rotate: 45, scale: [1, 1, 1]}\n", "buildings[0].scale",
     "expected a number"),
    ("buildings:\n  - {mesh: house.obj, position: [21.5, 0, 12], rotate: 45}\n", "buildings[0].position",
     "outside the domain"),
], ids=["past-a-side", "into-the-sky", "bad-scale", "turned-out"])
def test_a_mesh_outside_the_domain(tmp_path, entry, key, reason):
    house(tmp_path)
    e = error_of(scene_file(tmp_path, entry))
    assert (e.line, e.key) == (4, key) and reason in e.reason, str(e)


def test_a_mesh_too_large_to_voxelize_names_the_memory(tmp_path):
    house(tmp_path, extents=(390.0, 8.0, 390.0))
    head = "name: g\ndomain: {cells: [400, 16, 400], spacing: 1.0}\nair: {model: none}\n"
    e = error_of(scene_file(tmp_path, "buildings:\n  - {mesh: house.obj, position: [200, 0, 200]}\n", head))
    assert (e.line, e.key) == (5, "buildings[0].mesh") and "voxels" in e.reason and "memory" in e.reason, str(e)


def test_box_and_mesh_keys_do_not_mix(tmp_path):
    house(tmp_path)
    e = error_of(scene_file(tmp_path, "buildings:\n  - {box: {min: [0, 0, 0], max: [1, 1, 1]}, scale: 2}\n"))
    assert e.key == "buildings[0].scale" and "places a mesh" in e.reason
    e = error_of(scene_file(tmp_path, "buildings:\n  - {box: {min: [0, 0, 0], max: [1, 1, 1]}, mesh: house.obj}\n"))
    assert e.key == "buildings[0].mesh" and "not both" in e.reason


TERRAIN = "terrain: {{heightmap: {name}, height: 3.0}}\n"      # line 3


def write_image(tmp_path, name, img):
    iio.imwrite(tmp_path / name, img)
    return name


@pytest.mark.parametrize("make, reason", [
    (lambda: np.zeros((32, 32, 3), np.uint8) + np.array([10, 200, 30], np.uint8), "not a greyscale image"),
    (lambda: np.zeros((32, 32), bool), "8- or 16-bit"),
    (lambda: np.zeros((1, 1), np.uint8), "2 to 4096"),
], ids=["colour", "one-bit", "one-pixel"])   # any aspect ratio is stretched: test_heightmap_stretch.py
def test_a_heightmap_of_the_wrong_shape_or_bit_depth(tmp_path, make, reason):
    name = write_image(tmp_path, "hills.png", make())
    e = error_of(scene_file(tmp_path, TERRAIN.format(name=name)))
    assert (e.line, e.key) == (3, "terrain.heightmap") and reason in e.reason, str(e)


def test_a_missing_heightmap_and_a_terrain_into_the_sky(tmp_path):
    e = error_of(scene_file(tmp_path, TERRAIN.format(name="nowhere.png")))
    assert e.key == "terrain.heightmap" and "no such file" in e.reason
    name = write_image(tmp_path, "tall.png", np.full((16, 16), 255, np.uint8))
    e = error_of(scene_file(tmp_path, "terrain: {heightmap: tall.png, height: 11.0}\n"))
    assert e.key == "terrain.height" and "spawn box" in e.reason


def test_the_heightmap_reads_as_the_maps_show_it(tmp_path):
    """x to the right, z up the image, white = height: a bright top-left corner is high at small x,
    large z."""
    img = np.zeros((16, 16), np.uint16)
    img[0, 0] = 65535                       # the image's top-left pixel
    s = Scene.load(scene_file(tmp_path, TERRAIN.format(name=write_image(tmp_path, "corner.png", img))))
    from taichi_snow.geometry.solids import terrain_heights
    h = terrain_heights(s)
    assert h.shape == (16, 16) and h[0, -1] == pytest.approx(3.0) and np.count_nonzero(h) == 1


def test_the_cli_says_it_in_one_line_and_exits_2(tmp_path):
    path = scene_file(tmp_path, MESH_ENTRY.format(name="missing.obj"))
    r = subprocess.run([sys.executable, "-m", "taichi_snow", "check", str(path)], capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    err = r.stderr.strip()
    assert "\n" not in err and err.startswith(f"{path}:4: buildings[0].mesh: no such file"), err


def test_a_terrain_mesh_is_the_ground_under_it(tmp_path):
    """An open surface (a tilted plane, y = 0.1 x + 1, over the footprint) read as terrain: the ground's
    height by rays cast down equals the plane's, and a missing terrain mesh is an error."""
    from taichi_snow.geometry.solids import Solids
    corners = np.array([[0, 1.0, 0], [24, 3.4, 0], [24, 3.4, 24], [0, 1.0, 24]])
    trimesh.Trimesh(corners, [[0, 2, 1], [0, 3, 2]]).export(tmp_path / "ground.obj")
    s = Scene.load(scene_file(tmp_path, "terrain: {mesh: ground.obj}\n"))
    px, pz = np.array([3.0, 12.0, 20.0]), np.array([5.0, 12.0, 18.0])
    assert Solids.build(s).ground(px, pz) == pytest.approx(0.1 * px + 1.0, abs=1e-6)
    e = error_of(scene_file(tmp_path, "terrain: {mesh: nowhere.obj}\n"))
    assert (e.line, e.key) == (3, "terrain.mesh") and "no such file" in e.reason
