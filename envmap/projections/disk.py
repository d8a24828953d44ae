"""Mirror ball and angular map (Debevec light probe), CONVENTIONS.md §2.3–2.4.

Both are square images whose inscribed disk holds the whole sphere; the centre is F = +Z
and the rim the single direction −F.  Texels whose centre lies outside the disk are
invalid (value 0, weight 0); their solid angle is the part of the texel inside the disk.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .base import (
    Projection,
    Shape,
    as_float,
    disk_ab,
    disk_fill_index,
    disk_texel_edges,
    disk_uv,
    integrate_over_disk_texels,
    rect_disk_area,
    texel_centres,
)


@dataclass(frozen=True)
class _Disk(Projection):
    """Common parts of square disk images (valid region r ≤ r_max)."""

    has_invalid_texels = True

    @property
    def rmax(self) -> float:
        return 1.0

    def shape(self, size: int) -> Shape:
        return (int(size), int(size))

    def atlas_index(self, shape: Shape, pad: int) -> NDArray[np.int64]:
        """Wrap rule: no filtering across the rim.  Texels outside the disk (and the
        padding) read the nearest valid texel, so a footprint at the rim only ever
        blends valid samples."""
        n = shape[0]
        m = n + 2 * pad
        uv = texel_centres(m, m)
        uv = (uv * m - pad) / n
        a, b = disk_ab(uv)
        valid = a * a + b * b <= self.rmax**2
        near = disk_fill_index(valid)
        jj, ii = np.divmod(near, m)
        return ((jj - pad) * n + (ii - pad)).astype(np.int64)


def _azimuth(d: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """``(cos φ, sin φ, θ)`` of directions about F, with the ``x = y = 0`` rule of
    CONVENTIONS §2.3 (azimuth 0 on the axis)."""
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    rho = np.sqrt(x * x + y * y)
    theta = np.arctan2(rho, z)
    on_axis = rho == 0
    safe = np.where(on_axis, 1.0, rho)
    c = np.where(on_axis, 1.0, x / safe)
    s = np.where(on_axis, 0.0, y / safe)
    return c.astype(d.dtype, copy=False), s.astype(d.dtype, copy=False), theta


@dataclass(frozen=True)
class MirrorBall(_Disk):
    """Orthographic photograph of a mirrored sphere (camera looking along −Z).

    Parameters
    ----------
    r_max : float
        Radius (in units of the ball radius) of the usable disk; captured balls often
        need less than 1 because the rim is smeared.
    """

    r_max: float = 1.0
    name = "mirror_ball"
    description = "chrome ball N×N, centre +Z, rim −Z (equal-area, dω = 16 du dv)"

    @property
    def rmax(self) -> float:
        return float(self.r_max)

    def uv_to_dir(self, uv: ArrayLike) -> tuple[NDArray, NDArray]:
        uv = as_float(uv)
        a, b = disk_ab(uv)
        r2 = a * a + b * b
        sq = np.sqrt(np.maximum(1.0 - r2, 0.0))
        d = np.stack([2.0 * a * sq, 2.0 * b * sq, 1.0 - 2.0 * r2], axis=-1)
        d = d / np.sqrt(np.sum(d * d, axis=-1, keepdims=True))
        return d, r2 <= self.rmax**2

    def _dir_to_uv(self, d: NDArray) -> NDArray:
        # float64 inside: float32 arithmetic here costs ~2 ulp of uv, which the map's
        # conditioning turns into > 1e-6 rad (float32 round trip, CONVENTIONS §2)
        c, s, theta = _azimuth(d.astype(np.float64, copy=False))
        r = np.sin(theta / 2.0)
        return disk_uv(r * c, r * s).astype(d.dtype, copy=False)

    def uv_density(self, uv: ArrayLike) -> NDArray:
        a, b = disk_ab(as_float(uv))
        return np.where(a * a + b * b <= self.rmax**2, 16.0, 0.0)

    def _texel_solid_angle(self, shape: Shape) -> NDArray[np.float64]:
        n = shape[0]
        ea, eb = disk_texel_edges(n)
        b1 = np.repeat(eb[:-1][:, None], n, axis=1)
        b0 = np.repeat(eb[1:][:, None], n, axis=1)
        a0 = np.broadcast_to(ea[:-1][None, :], (n, n))
        a1 = np.broadcast_to(ea[1:][None, :], (n, n))
        return 4.0 * rect_disk_area(a0, a1, b0, b1, self.rmax)


@dataclass(frozen=True)
class Angular(_Disk):
    """Angular map (Debevec light probe): radius grows linearly with the angle from F."""

    name = "angular"
    description = "angular map N×N (Debevec), r = θ/π, centre +Z, rim −Z"
    closed_form_solid_angle = False

    def uv_to_dir(self, uv: ArrayLike) -> tuple[NDArray, NDArray]:
        uv = as_float(uv)
        a, b = disk_ab(uv)
        r = np.sqrt(a * a + b * b)
        k = np.pi * np.sinc(r)  # sin(π r)/r, → π at r = 0
        d = np.stack([a * k, b * k, np.cos(np.pi * r)], axis=-1)
        d = d / np.sqrt(np.sum(d * d, axis=-1, keepdims=True))
        return d, r <= 1.0

    def _dir_to_uv(self, d: NDArray) -> NDArray:
        # float64 inside (see MirrorBall._dir_to_uv)
        c, s, theta = _azimuth(d.astype(np.float64, copy=False))
        r = theta / np.pi
        return disk_uv(r * c, r * s).astype(d.dtype, copy=False)

    def uv_density(self, uv: ArrayLike) -> NDArray:
        a, b = disk_ab(as_float(uv))
        r = np.sqrt(a * a + b * b)
        return np.where(r <= 1.0, 4.0 * np.pi**2 * np.sinc(r), 0.0)

    def _texel_solid_angle(self, shape: Shape) -> NDArray[np.float64]:
        def density(a, b):
            return np.pi**2 * np.sinc(np.sqrt(a * a + b * b))

        return integrate_over_disk_texels(shape[0], density)
