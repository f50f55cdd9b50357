"""One camera for both renderers (GGUI and the canvas): a pinhole looking at a point.

`fov` is the vertical field of view in degrees, as in GGUI's `camera.fov`; y is up.
"""
from dataclasses import dataclass

import numpy as np

from ..scene import default_camera

NEAR = 0.05        # metres; nothing nearer the camera than this is drawn
FAR = 1e30          # a ray's "nothing hit"


@dataclass
class Camera:
    position: np.ndarray
    lookat: np.ndarray
    fov: float = 45.0
    up: tuple = (0.0, 1.0, 0.0)

    @classmethod
    def for_scene(cls, scene) -> "Camera":
        c = scene.camera or default_camera(scene.domain)
        return cls(np.asarray(c.position, float), np.asarray(c.lookat, float), float(c.fov))

    def basis(self):
        """Unit vectors (right, up, forward) of the view."""
        f = self.lookat - self.position
        f = f / np.linalg.norm(f)
        r = np.cross(f, np.asarray(self.up, float))
        r = r / np.linalg.norm(r)
        u = np.cross(r, f)
        return r, u, f

    def focal(self, height: int) -> float:
        """Focal length in pixels for an image `height` pixels tall."""
        return 0.5 * height / np.tan(np.radians(self.fov) / 2)

    def project(self, points, width: int, height: int):
        """Pixel coordinates (x right, y down) and depth of world points, shape (n, 3) -> 3 arrays."""
        r, u, f = self.basis()
        d = np.atleast_2d(points) - self.position
        z = d @ f
        fl = self.focal(height)
        with np.errstate(divide="ignore", invalid="ignore"):
            x = width / 2 + fl * (d @ r) / z
            y = height / 2 - fl * (d @ u) / z
        return x, y, z
