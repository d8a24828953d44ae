"""Dual paraboloid (Heidrich–Seidel 1998), CONVENTIONS.md §2.5.

W = 2H; the left half holds the front hemisphere (z ≥ 0, centred on F = +Z), the right
half the back hemisphere (z < 0, centred on −F, seen with +X to the left).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .base import (
    Projection,
    Shape,
    as_float,
    bilinear_taps,
    disk_fill_index,
    disk_texel_edges,
    integrate_over_disk_texels,
    texel_centres,
)


def _q(x: NDArray, y: NDArray) -> NDArray:
    """Antiderivative of ``4/(1 + x² + y²)²`` over ``[0, x] × [0, y]`` (§2.5)."""
    sx = np.sqrt(1.0 + x * x)
    sy = np.sqrt(1.0 + y * y)
    return 2.0 * (x / sx * np.arctan(y / sx) + y / sy * np.arctan(x / sy))


@dataclass(frozen=True)
class DualParaboloid(Projection):
    name = "dual_paraboloid"
    description = "two paraboloid disks 2N×N: left front (+Z), right back (−Z)"
    has_invalid_texels = True

    def shape(self, size: int) -> Shape:
        return (int(size), 2 * int(size))

    def uv_to_dir(self, uv: ArrayLike) -> tuple[NDArray, NDArray]:
        uv = as_float(uv)
        back = uv[..., 0] >= 0.5
        up = np.where(back, 2.0 * uv[..., 0] - 1.0, 2.0 * uv[..., 0])
        a = 2.0 * up - 1.0
        b = 1.0 - 2.0 * uv[..., 1]
        r2 = a * a + b * b
        sgn = np.where(back, -1.0, 1.0).astype(uv.dtype, copy=False)
        d = np.stack([sgn * 2.0 * a, 2.0 * b, sgn * (1.0 - r2)], axis=-1) / (1.0 + r2)[..., None]
        return d, r2 <= 1.0

    def _dir_to_uv(self, d: NDArray) -> NDArray:
        x, y, z = d[..., 0], d[..., 1], d[..., 2]
        front = z >= 0
        den = np.where(front, 1.0 + z, 1.0 - z)
        a = np.where(front, x, -x) / den
        b = y / den
        up = (1.0 + a) / 2.0
        u = np.where(front, up / 2.0, (up + 1.0) / 2.0)
        return np.stack([u, (1.0 - b) / 2.0], axis=-1).astype(d.dtype, copy=False)

    def uv_density(self, uv: ArrayLike) -> NDArray:
        uv = as_float(uv)
        up = np.where(uv[..., 0] >= 0.5, 2.0 * uv[..., 0] - 1.0, 2.0 * uv[..., 0])
        a = 2.0 * up - 1.0
        b = 1.0 - 2.0 * uv[..., 1]
        r2 = a * a + b * b
        return np.where(r2 <= 1.0, 32.0 / (1.0 + r2) ** 2, 0.0)  # da db = 8 du dv

    def _texel_solid_angle(self, shape: Shape) -> NDArray[np.float64]:
        n = shape[0]
        ea, eb = disk_texel_edges(n)
        a0 = ea[:-1][None, :]
        a1 = ea[1:][None, :]
        b1 = eb[:-1][:, None]
        b0 = eb[1:][:, None]
        om = _q(a1, b1) - _q(a0, b1) - _q(a1, b0) + _q(a0, b0)
        # texels cut by the rim (or outside): integrate over texel ∩ disk
        fa = np.maximum(np.abs(a0), np.abs(a1))
        fb = np.maximum(np.abs(b0), np.abs(b1))
        interior = fa * fa + fb * fb <= 1.0
        rim = integrate_over_disk_texels(n, lambda a, b: 4.0 / (1.0 + a * a + b * b) ** 2)
        half = np.where(interior, om, rim)
        return np.concatenate([half, half], axis=1)

    def atlas_taps(self, shape: Shape, pad: int) -> tuple[NDArray[np.int64], NDArray]:
        """Texels outside a disk interpolate the other half bilinearly (over its valid
        texels only) at the direction of the extended paraboloid."""
        h, w = shape
        ha, wa = h + 2 * pad, w + 2 * pad
        ii = np.arange(-pad, w + pad)[None, :] + np.zeros((ha, 1), dtype=np.int64)
        jj = np.arange(-pad, h + pad)[:, None] + np.zeros((1, wa), dtype=np.int64)
        u = (ii + 0.5) / w
        v = (jj + 0.5) / h
        back = u >= 0.5
        up = np.where(back, 2.0 * u - 1.0, 2.0 * u)
        a = 2.0 * up - 1.0
        b = 1.0 - 2.0 * v
        r2 = a * a + b * b
        sgn = np.where(back, -1.0, 1.0)
        d = np.stack([sgn * 2.0 * a, 2.0 * b, sgn * (1.0 - r2)], axis=-1) / (1.0 + r2)[..., None]
        uv2 = self._dir_to_uv(d)
        idx, wt = bilinear_taps(uv2[..., 0] * w - 0.5, uv2[..., 1] * h - 0.5, w, h)
        valid = self.valid_mask(shape).ravel()
        wt = np.where(valid[idx], wt, 0.0).astype(np.float32)
        tot = wt.sum(-1, keepdims=True)
        nearest = self.atlas_index(shape, pad)
        no_valid = tot[..., 0] <= 0
        wt = np.where(no_valid[..., None], np.array([1, 0, 0, 0], np.float32), wt / np.where(
            tot > 0, tot, 1.0))
        idx = np.where(no_valid[..., None], nearest[..., None], idx)
        inside = (r2 <= 1.0) & (ii >= 0) & (ii < w) & (jj >= 0) & (jj < h)
        own = jj * w + ii
        idx = np.where(inside[..., None], own[..., None], idx)
        wt = np.where(inside[..., None], np.array([1, 0, 0, 0], np.float32), wt)
        return idx.astype(np.int64), wt.astype(np.float32)

    def atlas_index(self, shape: Shape, pad: int) -> NDArray[np.int64]:
        """Wrap rule: the rim is a seam between the halves.  Texels outside a disk read
        the other half at the direction the extended paraboloid gives there (the
        mirrored azimuth), so footprints cross the rim seamlessly."""
        h, w = shape
        n = h
        uv_img = texel_centres(h + 2 * pad, w + 2 * pad)
        # atlas texel centres in image uv (may be outside [0, 1])
        u = (uv_img[..., 0] * (w + 2 * pad) - pad) / w
        v = (uv_img[..., 1] * (h + 2 * pad) - pad) / h
        back = u >= 0.5
        up = np.where(back, 2.0 * u - 1.0, 2.0 * u)
        a = 2.0 * up - 1.0
        b = 1.0 - 2.0 * v
        r2 = a * a + b * b
        sgn = np.where(back, -1.0, 1.0)
        d = np.stack([sgn * 2.0 * a, 2.0 * b, sgn * (1.0 - r2)], axis=-1) / (1.0 + r2)[..., None]
        uv2 = self._dir_to_uv(d)
        i2 = np.clip(np.floor(uv2[..., 0] * w), 0, w - 1).astype(np.int64)
        j2 = np.clip(np.floor(uv2[..., 1] * h), 0, h - 1).astype(np.int64)
        # a texel on the far side may itself be just outside its disk: take the
        # nearest valid texel of the image there
        valid = self.valid_mask(shape)
        near = disk_fill_index(valid)
        idx = near[j2, i2]
        ii = np.arange(-pad, w + pad)[None, :]
        jj = np.arange(-pad, h + pad)[:, None]
        own = (jj * w + ii) + 0 * ii
        inside = (r2 <= 1.0) & (ii >= 0) & (ii < w) & (jj >= 0) & (jj < h)
        del n
        return np.where(inside, own, idx).astype(np.int64)
