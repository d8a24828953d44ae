"""Lat-long (equirectangular) projection, docs/conventions.md §2.1."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .base import Projection, Shape, as_float, soa_dirs
from .fastmath import atan2_f32


@dataclass(frozen=True)
class LatLong(Projection):
    """Equirectangular map: ``u`` = longitude (−Z at the edges, +Z at the centre),
    ``v`` = polar angle from +Y.

    Parameters
    ----------
    pole_aware : bool
        Wrap rule across the poles.  ``True`` (default) continues row −1 as row 0 at
        column ``i + W/2`` (the neighbour across the pole, W even); ``False`` clamps
        rows like OIIO and Mitsuba.  Columns are always periodic.
    """

    pole_aware: bool = True
    name = "latlong"
    description = "equirectangular W×H (2:1), +Z at the centre, +Y up"

    def shape(self, size: int) -> Shape:
        return (int(size), 2 * int(size))

    def check_shape(self, shape: Shape) -> Shape:
        shape = tuple(int(s) for s in shape)
        if len(shape) != 2 or min(shape) < 1:
            return super().check_shape(shape)
        return shape  # any W × H is a lat-long (2:1 gives square texels)

    def uv_to_dir(self, uv: ArrayLike) -> tuple[NDArray, NDArray]:
        uv = as_float(uv)
        lam = np.pi * (1.0 - 2.0 * uv[..., 0])
        theta = np.pi * uv[..., 1]
        st = np.sin(theta)
        d = np.stack([np.sin(lam) * st, np.cos(theta), np.cos(lam) * st], axis=-1)
        valid = (uv[..., 1] >= 0) & (uv[..., 1] <= 1)
        return d, valid

    def _dir_to_uv(self, d: NDArray) -> NDArray:
        x, y, z = d[..., 0], d[..., 1], d[..., 2]
        if d.dtype == np.float32 and d.ndim > 1:
            return self._uv_f32(x, y, z)
        u = 0.5 - np.arctan2(x, z) / (2.0 * np.pi)
        u = u - np.floor(u)
        rho = np.sqrt(x * x + z * z)
        u = np.where(rho == 0, 0.5, u).astype(d.dtype, copy=False)
        v = np.arctan2(rho, y) / np.pi
        return np.stack([u, v], axis=-1)

    @staticmethod
    def _uv_f32(x: NDArray, y: NDArray, z: NDArray) -> NDArray:
        """Float32 ``uv`` of unit directions with
        :func:`~envmap.projections.fastmath.atan2_f32` (the same angles as float32
        ``arctan2`` to 4e-7 rad, ~7× faster: the ``area`` filter's plan evaluates this
        for every supersample): ``2πu = π − atan2(x, z)``, the angle of ``(−z, x)``,
        reduced to ``[0, 1)``."""
        f = np.float32
        out = np.empty(x.shape + (2,), dtype=np.float32)
        u = out[..., 0]
        u[...] = atan2_f32(x, -z)
        u *= f(1.0 / (2.0 * np.pi))
        u -= np.floor(u)  # atan2_f32 is within 2e-4 rad of [0, 2π)
        rho = x * x
        rho += z * z
        np.copyto(u, f(0.5), where=rho == 0)  # poles: u = 0.5
        np.sqrt(rho, out=rho)
        v = out[..., 1]
        v[...] = atan2_f32(rho, y)
        v *= f(1.0 / np.pi)
        return out

    def uv_density(self, uv: ArrayLike) -> NDArray:
        uv = as_float(uv)
        return 2.0 * np.pi**2 * np.sin(np.pi * np.clip(uv[..., 1], 0.0, 1.0))

    def _texel_dirs(self, shape: Shape, dtype: np.dtype) -> tuple[NDArray, NDArray]:
        # separable: longitude per column, polar angle per row
        h, w = shape
        lam = np.pi * (1.0 - 2.0 * (np.arange(w) + 0.5) / w)
        theta = np.pi * (np.arange(h) + 0.5) / h
        st = np.sin(theta)[:, None]
        x = (st * np.sin(lam)[None, :]).astype(dtype)
        z = (st * np.cos(lam)[None, :]).astype(dtype)
        y = np.broadcast_to(np.cos(theta).astype(dtype)[:, None], (h, w))
        d = np.stack([x, y, z], axis=-1)
        return d, np.ones((h, w), dtype=bool)

    def texel_dirs_block(
        self,
        shape: Shape,
        lo: int,
        hi: int,
        dtype: type,
        ncols: int | None = None,
        col0: int = 0,
    ) -> NDArray:
        h, w = shape
        if lo % w or (hi % w and hi != h * w):
            return super().texel_dirs_block(shape, lo, hi, dtype, ncols, col0)
        # whole rows: outer products of per-row and per-column tables
        lam = np.pi * (1.0 - 2.0 * (np.arange(col0, w if ncols is None else ncols) + 0.5) / w)
        theta = np.pi * (np.arange(lo // w, -(-hi // w)) + 0.5) / h
        st = np.sin(theta).astype(dtype)[:, None]
        d = np.empty((3, theta.size, lam.size), dtype=dtype)  # components apart (soa_dirs)
        np.multiply(st, np.sin(lam).astype(dtype)[None, :], out=d[0])
        d[1] = np.cos(theta).astype(dtype)[:, None]
        np.multiply(st, np.cos(lam).astype(dtype)[None, :], out=d[2])
        return soa_dirs(d)

    def subtexel_samples(
        self, shape: Shape, offset: tuple[float, float]
    ) -> tuple[NDArray[np.float32], NDArray[np.bool_], NDArray[np.float32]]:
        # separable: longitude per column, polar angle per row (float64, rounded once);
        # density 2π² sin θ per row; every point valid (|oy| < 1/2 keeps v in [0, 1])
        h, w = shape
        ox, oy = offset
        lam = np.pi * (1.0 - 2.0 * (np.arange(w) + 0.5 + ox) / w)
        theta = np.pi * np.clip((np.arange(h) + 0.5 + oy) / h, 0.0, 1.0)
        st = np.sin(theta).astype(np.float32)[:, None]
        d = np.empty((3, h, w), dtype=np.float32)  # components apart (soa_dirs)
        np.multiply(st, np.sin(lam).astype(np.float32)[None, :], out=d[0])
        d[1] = np.cos(theta).astype(np.float32)[:, None]
        np.multiply(st, np.cos(lam).astype(np.float32)[None, :], out=d[2])
        dens = (2.0 * np.pi**2 * np.sin(theta)).astype(np.float32)[:, None]
        valid = np.ones((h, w), dtype=bool)
        return np.moveaxis(d, 0, -1), valid, np.broadcast_to(dens, (h, w))

    def dir_to_atlas_xy(
        self, dirs: ArrayLike, shape: Shape, pad: int, trusted: bool = False
    ) -> NDArray:
        d = as_float(dirs)
        if not trusted:
            return super().dir_to_atlas_xy(d, shape, pad)
        # fused, in-place form of _dir_to_uv + uv_to_atlas_xy (the hot path of convert)
        h, w = shape
        x, y, z = d[..., 0], d[..., 1], d[..., 2]
        if d.dtype == np.float32:
            return self._atlas_xy_f32(x, y, z, h, w, pad)
        out = np.empty(d.shape[:-1] + (2,), dtype=d.dtype)
        ux = out[..., 0]
        np.arctan2(x, z, out=ux)
        ux *= d.dtype.type(-w / (2.0 * np.pi))
        ux += d.dtype.type(w / 2.0)
        ux[ux >= w] -= w  # u = 1 (atan2 = −π) wraps to 0
        rho = x * x
        rho += z * z
        ux[rho == 0] = w / 2.0  # poles: u = 0.5
        np.sqrt(rho, out=rho)
        vy = out[..., 1]
        np.arctan2(rho, y, out=vy)
        vy *= d.dtype.type(h / np.pi)
        out += d.dtype.type(pad - 0.5)
        return out

    @staticmethod
    def _atlas_xy_f32(x: NDArray, y: NDArray, z: NDArray, h: int, w: int, pad: int) -> NDArray:
        """Float32 atlas coordinates of unit directions with the vectorised
        :func:`~envmap.projections.fastmath.atan2_f32` (≈ 4 ns instead of 30 per
        element, the same angles to float rounding).  ``2πu = π − atan2(x, z)`` is the
        angle of the vector ``(−z, x)``, which ``atan2_f32`` returns in ``[0, 2π)`` up to
        its 2e-4 rad correction: ``u`` needs no wrap, and the few texels that land that
        far past ``u = 0`` or ``1`` read the periodic padding (the same values)."""
        f = np.float32
        # contiguous passes, interleaved once (strided halves of pairs are ~3x slower)
        ux = atan2_f32(x, -z)
        ux *= f(w / (2.0 * np.pi))
        rho = x * x
        rho += z * z
        np.copyto(ux, f(w / 2.0), where=rho == 0)  # poles: u = 0.5
        np.sqrt(rho, out=rho)
        vy = atan2_f32(rho, y)
        vy *= f(h / np.pi)
        ux += f(pad - 0.5)
        vy += f(pad - 0.5)
        out = np.empty(x.shape + (2,), dtype=np.float32)
        out[..., 0] = ux
        out[..., 1] = vy
        return out

    #: x → −x: λ → −λ, the columns reversed; y → −y: θ → π − θ, the rows reversed
    image_mirror_axes = (0, 1)

    def _texel_solid_angle(self, shape: Shape) -> NDArray[np.float64]:
        h, w = shape
        j = np.arange(h + 1, dtype=np.float64)
        c = np.cos(np.pi * j / h)
        row = (2.0 * np.pi / w) * (c[:-1] - c[1:])
        # one row value per image row, broadcast (read-only, no h × w float64 table:
        # 268 MB at 8192×4096, kept in the solid-angle cache)
        return np.broadcast_to(row[:, None], (h, w))

    def _wrap_index(self, shape: Shape, ii: NDArray, jj: NDArray) -> NDArray[np.int64]:
        h, w = shape
        i = np.asarray(ii)
        j = np.asarray(jj)
        if self.pole_aware and w % 2 == 0:
            over_top = j < 0
            over_bot = j >= h
            i = np.where(over_top | over_bot, i + w // 2, i)
            j = np.where(over_top, -1 - j, np.where(over_bot, 2 * h - 1 - j, j))
        j = np.clip(j, 0, h - 1)
        i = np.mod(i, w)
        return (j * w + i).astype(np.int64)
