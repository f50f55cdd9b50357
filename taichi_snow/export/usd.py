"""A run as one USD stage (`simulate --export DIR --format usd`), and the final cover as an OBJ.

The stage, DIR/<scene name>.usd (binary crate), holds under /World (its default prim):

- `Snow`: UsdGeomPoints, one time sample per exported frame of `points` and `velocities` (m/s) and
  `extent`; `widths` (FLAKE_WIDTH for every flake) and `ids` (the flake's index: point i is the same
  flake in every sample) are constant, authored once.
- `Air` (with `export_air`): the free air particles (snapshot air_kind 0) as UsdGeomPoints, sampled
  the same way; absent on grid air and without air (no air particles then).
- `Buildings/building_<i>`: every building (geometry.surfaces.buildings: boxes and placed meshes) and
  `Terrain` (surfaces.terrain: the height grid, or the flat footprint): static UsdGeomMesh of
  triangles, subdivisionScheme none, with normals and a displayColor from render/palette.py.
- `Cover` (scenes with `cover:`): the snow surface as a time-sampled UsdGeomMesh of fixed topology,
  surfaces.height_grid_mesh of the heights cover_base + cover_depth at the columns' centres (every
  column, no lift: where a column holds no snow the cover lies on the surface under it), with a
  per-vertex `primvars:snowDepth` (m) sampled with it.
- `Camera`: the scene's camera (or default_camera), looking from position to lookat with y up,
  its vertical field of view from a 24 mm filmback (0.24 in USD's tenths of a scene unit) at 16:9.

Time code = the frame's step number; timeCodesPerSecond = framesPerSecond = 1/dt, so one step of
dt plays in dt seconds; start and end time codes are the first and last frames written. The stage
is kept in memory (an anonymous layer) while the run goes and exported at close(): memory grows
with the samples, about 24 bytes per flake per frame (and as much per free air particle with
`export_air`). pxr is imported here only, so nothing else in the package pays for it.
"""
from __future__ import annotations

import os

import numpy as np

FLAKE_WIDTH = 0.05         # m: every flake's point width (diameter); the renderers' look draws them larger
AIR_WIDTH = 0.2            # x domain.spacing: an air particle's width, as the renderers' air balls (AIR_RADIUS)
FILMBACK = 0.24            # tenths of a metre: a 24 mm tall filmback (USD's camera units)
ASPECT = 16.0 / 9.0        # the filmback's width over its height: the renderers' default 1280 x 720


def cover_heights(snap):
    """The cover's top surface (m_x, m_z): each column's base + its snow depth, metres."""
    return np.asarray(snap["cover_base"], float) + np.asarray(snap["cover_depth"], float)


def cover_mesh(snap, size):
    """(vertices, faces) of the cover's surface: surfaces.height_grid_mesh of cover_heights, with
    the same faces for every snapshot of a scene."""
    from ..geometry.surfaces import height_grid_mesh
    return height_grid_mesh(cover_heights(snap), size)


def write_cover_obj(path, snap, scene):
    """The cover of a snapshot (see cover_mesh) as a Wavefront OBJ, via trimesh. Returns the path."""
    import trimesh
    v, f = cover_mesh(snap, scene.domain.size)
    path = os.fspath(path)
    if os.path.dirname(path):
        os.makedirs(os.path.dirname(path), exist_ok=True)
    trimesh.Trimesh(vertices=v, faces=f, process=False).export(path, file_type="obj")
    return path


def vertex_normals(v, f):
    """Area-weighted unit vertex normals (n, 3) of a triangle mesh (no vertex merged or moved)."""
    v = np.asarray(v, float)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    idx = np.asarray(f, np.int64).ravel()
    n = np.stack([np.bincount(idx, np.repeat(fn[:, a], 3), minlength=len(v)) for a in range(3)], axis=1)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.where(length > 0, n / np.maximum(length, 1e-300), np.array([0.0, 1.0, 0.0]))


def face_normals(v, f):
    v = np.asarray(v, float)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    length = np.linalg.norm(fn, axis=1, keepdims=True)
    return np.where(length > 0, fn / np.maximum(length, 1e-300), np.array([0.0, 1.0, 0.0]))


def camera_matrix(position, lookat, up=(0.0, 1.0, 0.0)):
    """The 4 x 4 local-to-world matrix (row vectors, USD's convention) of a camera at `position`
    looking at `lookat`: USD cameras look down their -z with +y up."""
    p, target = np.asarray(position, float), np.asarray(lookat, float)
    f = target - p
    f = f / np.linalg.norm(f)
    r = np.cross(f, np.asarray(up, float))
    if np.linalg.norm(r) < 1e-9:             # looking straight up or down: any right will do
        r = np.array([1.0, 0.0, 0.0])
    r = r / np.linalg.norm(r)
    u = np.cross(r, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3], m[3, :3] = r, u, -f, p
    return m


class UsdWriter:
    """Collects a run's frames into one USD stage and writes it at close() (see the module's doc).

    `add_frame(step, snap)` takes a Simulation.snapshot() at that step; `close()` exports the stage
    to `path` (format by its extension: .usd binary crate, .usda text, .usdc crate) and returns it."""

    def __init__(self, path, scene, dt, export_air=False, flake_width=FLAKE_WIDTH):
        from pxr import Usd, UsdGeom
        self.path = os.fspath(path)
        self.scene = scene
        self.dt = float(dt)
        self.export_air = bool(export_air)
        self.flake_width = float(flake_width)
        self.size = np.asarray(scene.domain.size, float)
        self.steps = []
        self._closed = False
        folder = os.path.dirname(self.path)
        if folder:
            os.makedirs(folder, exist_ok=True)     # here, so that a path that cannot be written fails first
        self.stage = stage = Usd.Stage.CreateInMemory()
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        world = UsdGeom.Xform.Define(stage, "/World")
        stage.SetDefaultPrim(world.GetPrim())
        stage.SetTimeCodesPerSecond(1.0 / self.dt)
        stage.SetFramesPerSecond(1.0 / self.dt)
        doc = f"taichi-snow: scene {scene.name!r}, dt {self.dt:g} s; time code = step"
        stage.GetRootLayer().documentation = doc
        self._points = {}          # prim name -> (UsdGeom.Points, number of points)
        self._cover = None         # (UsdGeom.Mesh, faces) once the first snapshot with a cover is met
        self._static()

    # -- the static prims -------------------------------------------------------------------
    def _static(self):
        from pxr import UsdGeom
        from ..geometry import surfaces
        from ..render import palette
        UsdGeom.Scope.Define(self.stage, "/World/Buildings")
        for name, m in surfaces.buildings(self.scene):
            v, f = np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)
            self._mesh(f"/World/Buildings/{name}", v, f, palette.BUILDING, face_normals(v, f), UsdGeom.Tokens.uniform)
        v, f = surfaces.terrain(self.scene)
        self._mesh("/World/Terrain", v, f, palette.GROUND, vertex_normals(v, f), UsdGeom.Tokens.vertex)
        self._camera()

    def _mesh(self, path, v, f, colour, normals, interpolation, time=None):
        from pxr import Gf, UsdGeom, Vt
        mesh = UsdGeom.Mesh.Define(self.stage, path)
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(f), 3, np.int32)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.ascontiguousarray(f, np.int32).ravel()))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)     # counter-clockwise seen from outside
        mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(Vt.Vec3fArray([Gf.Vec3f(*colour)]))
        mesh.CreatePointsAttr()
        mesh.CreateNormalsAttr()
        mesh.SetNormalsInterpolation(interpolation)
        mesh.CreateExtentAttr()
        self._mesh_points(mesh, v, normals, time)
        return mesh

    @staticmethod
    def _mesh_points(mesh, v, normals, time=None):
        from pxr import Usd, Vt
        t = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)
        mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(v, np.float32)), t)
        mesh.GetNormalsAttr().Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(normals, np.float32)), t)
        mesh.GetExtentAttr().Set(_extent(np.asarray(v, np.float32)), t)

    def _camera(self):
        from pxr import Gf, UsdGeom
        from ..scene import default_camera
        c = self.scene.camera or default_camera(self.scene.domain)
        cam = UsdGeom.Camera.Define(self.stage, "/World/Camera")
        cam.AddTransformOp().Set(Gf.Matrix4d(camera_matrix(c.position, c.lookat).tolist()))
        cam.CreateProjectionAttr(UsdGeom.Tokens.perspective)
        cam.CreateVerticalApertureAttr(FILMBACK)
        cam.CreateHorizontalApertureAttr(FILMBACK * ASPECT)
        cam.CreateFocalLengthAttr(float(0.5 * FILMBACK / np.tan(np.radians(float(c.fov)) / 2)))
        far = 4.0 * float(np.linalg.norm(self.size)) + float(np.linalg.norm(np.asarray(c.position, float)))
        cam.CreateClippingRangeAttr(Gf.Vec2f(0.05, far))

    # -- the frames -------------------------------------------------------------------------
    def _sample_points(self, name, pos, vel, width, colour, step):
        from pxr import Gf, Usd, UsdGeom, Vt
        n = len(pos)
        if name not in self._points:
            pts = UsdGeom.Points.Define(self.stage, f"/World/{name}")
            pts.CreateWidthsAttr(Vt.FloatArray.FromNumpy(np.full(n, width, np.float32)))
            pts.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
            pts.CreateIdsAttr(Vt.Int64Array.FromNumpy(np.arange(n, dtype=np.int64)))
            pts.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(Vt.Vec3fArray([Gf.Vec3f(*colour)]))
            pts.CreatePointsAttr()
            pts.CreateVelocitiesAttr()
            pts.CreateExtentAttr()
            self._points[name] = (pts, n)
        pts, n0 = self._points[name]
        if n != n0:
            raise ValueError(f"{name}: {n} points at step {step}, {n0} in the first frame")
        p = np.ascontiguousarray(pos, np.float32)
        t = Usd.TimeCode(step)
        pts.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(p), t)
        pts.GetVelocitiesAttr().Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(vel, np.float32)), t)
        pts.GetExtentAttr().Set(_extent(p, 0.5 * width), t)

    def add_frame(self, step, snap):
        """Add the snapshot `snap` of step `step` as the time sample at time code `step`."""
        from pxr import Sdf, UsdGeom, Vt
        from ..render import palette
        if self._closed:
            raise ValueError("the USD stage is already written")
        step = int(step)
        if self.steps and step <= self.steps[-1]:
            raise ValueError(f"step {step} comes after step {self.steps[-1]}: frames must come in order")
        if len(snap["snow_pos"]):
            self._sample_points("Snow", snap["snow_pos"], snap["snow_vel"], self.flake_width, palette.SNOW, step)
        free = np.asarray(snap["air_kind"]) == 0
        if self.export_air and free.any():
            self._sample_points("Air", np.asarray(snap["air_pos"])[free], np.asarray(snap["air_vel"])[free],
                                AIR_WIDTH * float(self.scene.domain.spacing), palette.FREE_AIR, step)
        if self.scene.cover is not None and "cover_depth" in snap:
            v, f = cover_mesh(snap, self.size)
            if self._cover is None:
                mesh = self._mesh("/World/Cover", v, f, palette.COVER, vertex_normals(v, f), UsdGeom.Tokens.vertex,
                                  time=step)
                depth = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("snowDepth", Sdf.ValueTypeNames.FloatArray,
                                                                UsdGeom.Tokens.vertex)
                self._cover = (mesh, f, depth)
            else:
                mesh, faces, depth = self._cover
                if not np.array_equal(faces, f):
                    raise ValueError(f"the cover's mesh changed its faces at step {step}")
                self._mesh_points(mesh, v, vertex_normals(v, f), time=step)
            d = np.pad(np.asarray(snap["cover_depth"], np.float32), 1, mode="edge").ravel()
            self._cover[2].Set(Vt.FloatArray.FromNumpy(d), step)
        self.steps.append(step)
        self.stage.SetStartTimeCode(self.steps[0])
        self.stage.SetEndTimeCode(self.steps[-1])

    @property
    def frames(self) -> int:
        return len(self.steps)

    def close(self):
        """Write the stage to `path`; later calls do nothing. Returns the path."""
        if not self._closed:
            if not self.stage.GetRootLayer().Export(self.path):
                raise OSError(f"{self.path}: USD could not write the stage")
            self._closed = True
        return self.path

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _extent(points, pad=0.0):
    """The authored extent of points (n, 3): [min - pad, max + pad] as a Vt.Vec3fArray of 2."""
    from pxr import Gf, Vt
    p = np.asarray(points, np.float64)
    if len(p) == 0:
        lo = hi = np.zeros(3)
    else:
        lo, hi = p.min(axis=0) - pad, p.max(axis=0) + pad
    return Vt.Vec3fArray([Gf.Vec3f(*lo.tolist()), Gf.Vec3f(*hi.tolist())])
