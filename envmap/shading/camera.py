"""Cameras: perspective and orthographic look-at cameras that generate primary rays.

Frame (docs/conventions.md §1.1): the camera looks along ``forward = normalize(target − eye)``;
image right is ``forward × up`` (so a camera looking along +Z with +Y up has −X on its
right) and image up is ``right × forward``.  Pixel ``(i, j)`` (column, row from the top)
has its centre at ``((i + 0.5)/W, (j + 0.5)/H)`` (§1.2).

Antialiasing is supersampling on a regular grid: with ``samples_per_axis = s`` the camera generates
``(s·H, s·W)`` rays (the image at ``s`` times the resolution), and the renderer averages
``s × s`` blocks (a box filter).  A regular grid keeps screen-space derivatives (for
texture LOD) well defined: neighbours in the ray grid are neighbours on screen.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import UsageError
from ..geometry import normalize
from ..registry import Registry

F64 = NDArray[np.float64]
Vec3 = tuple[float, float, float]

#: projection kind → ``rays(camera, x_ndc, y_ndc, basis) → (origins, dirs)``
CAMERA_PROJECTIONS: Registry[Callable[..., tuple[F64, F64]]] = Registry("camera projection")


@dataclass(frozen=True)
class Camera:
    """A look-at camera.

    Attributes
    ----------
    eye, target, up : (3,) float
        Position, point looked at and the up hint (world frame).
    width, height : int
        Image size in pixels.
    projection : str
        ``perspective`` or ``orthographic`` (:data:`CAMERA_PROJECTIONS`).
    fov_deg : float
        Perspective: full vertical field of view in degrees.
    ortho_height : float
        Orthographic: height of the view in scene units.
    samples_per_axis : int
        Supersampling: ``K × K`` regular sub-pixel rays per pixel for
        ``samples_per_axis = K`` (K² rays per pixel in total).
    """

    eye: Vec3 = (0.0, 0.0, -4.0)
    target: Vec3 = (0.0, 0.0, 0.0)
    up: Vec3 = (0.0, 1.0, 0.0)
    width: int = 256
    height: int = 256
    projection: str = "perspective"
    fov_deg: float = 40.0
    ortho_height: float = 2.0
    samples_per_axis: int = 1

    def __post_init__(self) -> None:
        CAMERA_PROJECTIONS.get(self.projection)  # unknown kind → UnknownNameError
        object.__setattr__(self, "projection", CAMERA_PROJECTIONS.canonical(self.projection))
        for k in ("width", "height", "samples_per_axis"):
            v = getattr(self, k)
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise UsageError(f"camera {k} must be a positive integer, got {v!r}")
            object.__setattr__(self, k, int(v))
        if not 0 < self.fov_deg < 180:
            raise UsageError(f"camera fov_deg must be in (0, 180), got {self.fov_deg}")
        if not self.ortho_height > 0:
            raise UsageError(f"camera ortho_height must be > 0, got {self.ortho_height}")
        f, r, _ = self.basis()
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(r))):
            raise UsageError(
                f"camera: eye {self.eye} and target {self.target} must differ, and up "
                f"{self.up} must not be parallel to the view direction"
            )

    def basis(self) -> tuple[F64, F64, F64]:
        """Unit ``forward, right, up`` vectors ``(3,)`` of the camera (world frame)."""
        f = normalize(np.subtract(self.target, self.eye, dtype=np.float64))
        r = normalize(np.cross(f, np.asarray(self.up, dtype=np.float64)))
        return f, r, np.cross(r, f)

    @property
    def sample_shape(self) -> tuple[int, int]:
        """``(K·height, K·width)``, ``K = samples_per_axis``: the shape of the ray grid."""
        k = self.samples_per_axis
        return k * self.height, k * self.width

    def rays(self) -> tuple[F64, F64]:
        """Primary rays: ``origins, dirs (K·H, K·W, 3)`` float64 (K = ``samples_per_axis``),
        ``dirs`` unit."""
        hs, ws = self.sample_shape
        x = (np.arange(ws) + 0.5) / ws * 2.0 - 1.0  # −1 left … +1 right
        y = 1.0 - (np.arange(hs) + 0.5) / hs * 2.0  # +1 top … −1 bottom
        xx, yy = np.meshgrid(x * (self.width / self.height), y)
        return CAMERA_PROJECTIONS.get(self.projection)(self, xx, yy, self.basis())

    def pixel_rays(self, x: F64, y: F64) -> tuple[F64, F64]:
        """Rays through image points given in pixels (``x`` right, ``y`` down from the
        top-left corner), ``(..., 3)`` each; used by tests to aim at one pixel."""
        xx = (np.asarray(x, float) / self.width * 2.0 - 1.0) * (self.width / self.height)
        yy = 1.0 - np.asarray(y, float) / self.height * 2.0
        return CAMERA_PROJECTIONS.get(self.projection)(self, xx, yy, self.basis())


def _perspective(cam: Camera, xx: F64, yy: F64, basis) -> tuple[F64, F64]:
    f, r, u = basis
    t = math.tan(math.radians(cam.fov_deg) / 2.0)
    d = f + (t * xx)[..., None] * r + (t * yy)[..., None] * u
    d /= np.sqrt(np.einsum("...i,...i->...", d, d))[..., None]  # |d| ≥ 1: no over/underflow
    o = np.broadcast_to(np.asarray(cam.eye, dtype=np.float64), d.shape)
    return o, d


def _orthographic(cam: Camera, xx: F64, yy: F64, basis) -> tuple[F64, F64]:
    f, r, u = basis
    half = cam.ortho_height / 2.0
    o = np.asarray(cam.eye, float) + (half * xx)[..., None] * r + (half * yy)[..., None] * u
    return o, np.broadcast_to(f, o.shape)


CAMERA_PROJECTIONS.add("perspective", _perspective, "pinhole")
CAMERA_PROJECTIONS.add("orthographic", _orthographic, "ortho")


def downsample(img: NDArray, samples_per_axis: int) -> NDArray:
    """Box-average ``K × K`` blocks (``K = samples_per_axis``) of ``img (K·H, K·W, C)``
    → ``(H, W, C)`` (float64 accumulation)."""
    k = samples_per_axis
    if k == 1:
        return img
    hs, ws = img.shape[:2]
    blocks = img.reshape(hs // k, k, ws // k, k, *img.shape[2:])
    return blocks.mean(axis=(1, 3), dtype=np.float64)
