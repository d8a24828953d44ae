"""Mirror ball and angular map (Debevec light probe), docs/conventions.md §2.3–2.4.

Both are square images whose inscribed disk holds the whole sphere; the centre is F = +Z
and the rim the single direction −F.  Texels whose centre lies outside the disk are
invalid (value 0, weight 0); their solid angle is the part of the texel inside the disk.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .base import (
    Projection,
    Shape,
    as_float,
    centre_coords_f32,
    monotone_runs,
    readonly,
    runs_mask,
    soa_dirs,
)
from .diskmath import (
    disk_ab,
    disk_texel_edges,
    disk_uv,
    grid_disk_areas,
    integrate_over_disk_texels,
    nearest_disk_texel,
)
from .fastmath import atan2_f32


@dataclass(frozen=True)
class _Disk(Projection):
    """Common parts of square disk images (valid region r ≤ r_max)."""

    has_invalid_texels = True

    @property
    def rmax(self) -> float:
        return 1.0

    def shape(self, size: int) -> Shape:
        return (int(size), int(size))

    def _radius_of_angle(self, theta: NDArray) -> NDArray:
        """Disk radius of directions at angle ``θ`` from F."""
        raise NotImplementedError

    def _radius_over_rho(self, rho: NDArray, safe_rho: NDArray, z: NDArray) -> NDArray:
        """Disk radius over ``ρ = sqrt(x² + y²)`` of unit directions (hot path of
        :meth:`dir_to_atlas_xy`; ``safe_rho`` is ``ρ`` with 1 on the axis)."""
        theta = atan2_f32(rho, z) if z.dtype == np.float32 else np.arctan2(rho, z)
        return self._radius_of_angle(theta) / safe_rho

    def _dirs_of_ab(self, a: NDArray, b: NDArray, s: NDArray, n: int) -> NDArray:
        """Float32 directions ``(3, rows, n)`` (components apart) of disk coordinates ``a (1, n)``,
        ``b (rows, 1)`` (float32) with ``r² = s/n²``, ``s (rows, n)`` float64 exact
        integers, for :meth:`texel_dirs_block`."""
        raise NotImplementedError

    def texel_dirs_block(
        self,
        shape: Shape,
        lo: int,
        hi: int,
        dtype: type,
        ncols: int | None = None,
        col0: int = 0,
    ) -> NDArray:
        """Float32 texel-centre directions of whole image rows, built separably and
        without trigonometry where the projection allows (the same directions as
        ``uv_to_dir`` to float32 rounding).  With ``c = 2i + 1 − n`` the centres are
        ``a = c/n``, so ``s = n² r² = cᵢ² + c_j²`` is an exact integer and ``1 − r²``
        or ``r`` are rounded once, even where ``1 − r²`` cancels (the rim).  Other
        cases: the generic float64 rows (:class:`Projection`)."""
        n = shape[0]
        if np.dtype(dtype) != np.float32 or lo % n or (hi % n and hi != n * n):
            return super().texel_dirs_block(shape, lo, hi, dtype, ncols, col0)
        c = 2.0 * np.arange(n) + 1.0 - n  # exact integers
        rows = c[lo // n : -(-hi // n)]
        c = c[col0:ncols]
        inv = np.float32(1.0 / n)
        a = (c * inv).astype(np.float32)[None, :]
        b = (-rows * inv).astype(np.float32)[:, None]  # b = 1 − 2v points up
        s = (c * c)[None, :] + (rows * rows)[:, None]
        return soa_dirs(self._dirs_of_ab(a, b, s, n))

    def subtexel_samples(
        self, shape: Shape, offset: tuple[float, float]
    ) -> tuple[NDArray[np.float32], NDArray[np.bool_], NDArray[np.float32]]:
        # the default's float32 expressions, separably: u (so a) per column, v (so b)
        # per row, broadcast — the same numbers without the uv table, and directions
        # with components apart (no reductions over the interleaved last axis)
        n = shape[0]
        ox, oy = offset
        f = np.float32
        u, v = centre_coords_f32(n, ox), centre_coords_f32(n, oy)
        a = (f(2.0) * u - f(1.0))[None, :]
        b = (f(1.0) - f(2.0) * v)[:, None]
        d = self._dirs_ab_f32(a, b)
        return np.moveaxis(d, 0, -1), self._valid_ab(a, b), self._density_ab_f32(a, b)

    def _dirs_ab_f32(self, a: NDArray, b: NDArray) -> NDArray:
        """Float32 :meth:`uv_to_dir` directions ``(3, rows, cols)`` of disk coordinates
        ``a (1, cols)``, ``b (rows, 1)`` (its operations, in the same order)."""
        raise NotImplementedError

    def _density_ab_f32(self, a: NDArray, b: NDArray) -> NDArray:
        """Float32 :meth:`uv_density` of disk coordinates (its operations)."""
        raise NotImplementedError

    def _valid_ab(self, a: NDArray, b: NDArray) -> NDArray:
        """Whether disk coordinates ``(a, b)`` lie in the valid disk (the mask of
        :meth:`uv_to_dir`)."""
        return a * a + b * b <= self.rmax**2

    def _row_uv(self, shape: Shape, rows: slice) -> NDArray[np.float64]:
        """Texel-centre ``uv`` of the image rows ``rows``, ``(r, n, 2)`` float64 (the same
        numbers as those rows of :meth:`texel_uv`)."""
        n = shape[0]
        u = (np.arange(n, dtype=np.float64) + 0.5) / n
        v = (np.arange(n, dtype=np.float64)[rows] + 0.5) / n
        uu, vv = np.meshgrid(u, v)
        return np.stack([uu, vv], axis=-1)

    def valid_mask(self, shape: Shape) -> NDArray[np.bool_]:
        # from the texel centres' disk coordinates, without the direction table
        shape = tuple(shape)
        if self.texel_dirs_cached(shape):
            return self.texel_dirs(shape)[1]
        return _disk_mask_cached(self, self.check_shape(shape))

    def valid_runs(self, shape: Shape) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """One run per row: the texels whose centre lies in the disk (:meth:`valid_mask`)."""
        return _disk_runs_cached(self, self.check_shape(tuple(shape)))

    def dir_to_atlas_xy(
        self, dirs: ArrayLike, shape: Shape, pad: int, trusted: bool = False
    ) -> NDArray:
        d = as_float(dirs)
        if not trusted:
            return super().dir_to_atlas_xy(d, shape, pad)
        # fused float32 hot path of convert (float32 map coordinates are good to
        # ~1e-4 texel at N = 4096; the exact float64 path is dir_to_uv)
        n = shape[0]
        x, y, z = d[..., 0], d[..., 1], d[..., 2]
        rho = np.sqrt(x * x + y * y)
        on_axis = rho == 0
        axis = bool(on_axis.any())  # (rare: directions exactly on the axis)
        k = self._radius_over_rho(rho, np.where(on_axis, d.dtype.type(1), rho) if axis else rho, z)
        half = d.dtype.type(n / 2.0)
        c = d.dtype.type(n / 2.0 + pad - 0.5)
        # each coordinate in a contiguous temporary, interleaved once at the end
        # (numpy's loops on the strided halves of the pairs are ~3x slower)
        ox = np.multiply(x, k)
        oy = np.multiply(y, k, out=k)
        # on the axis: F → centre (k·0 = 0), −F → (a, b) = (1, 0) by the atan2(0,0) rule
        if axis:
            np.copyto(ox, d.dtype.type(1.0), where=on_axis & (z < 0))
        ox *= half
        ox += c
        oy *= -half
        oy += c
        return _interleave(ox, oy)

    #: x → −x: a → −a, the columns reversed; y → −y: b → −b, the rows reversed (the
    #: valid disk is symmetric)
    image_mirror_axes = (0, 1)
    texel_dirs_mirror_exact = True  # (c = 2i + 1 − n: exact integers)
    #: (a, b) → (−b, −a): the texel grid transposed; in the atlas the two coordinates
    #: swap (x = a·n/2 + c, y = −b·n/2 + c, with |(x, y)| and so k unchanged)
    texel_transpose = True
    atlas_transpose = True

    def _fixup_texels(self, shape: Shape, pad: int) -> tuple[NDArray, NDArray]:
        """Wrap rule: no filtering across the rim.  Texels whose centre is outside the
        disk, out to ``pad + 1`` texels beyond the rim (every texel a kernel of radius
        ``pad`` around a point of the disk can touch), read the nearest valid texel, so
        a footprint at the rim only ever blends valid samples and a photo's background
        never leaks in.  Texels farther out are never read and are zero in the atlas."""
        n = shape[0]
        c = (n - 1) / 2.0
        r = self.rmax * n / 2.0  # disk radius in texels
        r_in, r_out = max(r - 1.5, 0.0), r + pad + 1.0
        # per row, the columns of the band r_in < radius ≤ r_out, as two runs (left and
        # right of the centre), vectorised over rows: O(perimeter)
        rows = np.arange(-pad, n + pad)
        dy2 = (rows - c) ** 2
        x_out = np.sqrt(np.maximum(r_out * r_out - dy2, 0.0))
        x_in = np.where(dy2 < r_in * r_in, np.sqrt(np.maximum(r_in * r_in - dy2, 0.0)) - 1.0, -1.0)
        lo_l = np.maximum(np.floor(c - x_out), -pad).astype(np.int64)
        hi_r = np.minimum(np.ceil(c + x_out), n + pad - 1).astype(np.int64)
        hole = x_in > 0  # rows crossing the inner disk: skip |i − c| < x_in
        hi_l = np.where(hole, np.minimum(np.ceil(c - x_in), hi_r), hi_r).astype(np.int64)
        lo_r = np.where(hole, np.maximum(np.floor(c + x_in), hi_l + 1), hi_r + 1).astype(np.int64)
        starts = np.concatenate([lo_l, lo_r])
        counts = np.maximum(np.concatenate([hi_l - lo_l + 1, hi_r - lo_r + 1]), 0)
        rr = np.concatenate([rows, rows])
        total = int(counts.sum())
        offs = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
        ii = np.repeat(starts, counts) + offs
        jj = np.repeat(rr, counts)
        a = 2.0 * (ii + 0.5) / n - 1.0
        b = 2.0 * (jj + 0.5) / n - 1.0
        fix = (a * a + b * b > self.rmax**2) & (np.hypot(ii - c, jj - c) <= r_out)
        return ii[fix], jj[fix]

    def _fixup_taps(self, shape: Shape, pad: int, ii: NDArray, jj: NDArray) -> tuple:
        n = shape[0]
        bi, bj = nearest_disk_texel(ii, jj, n, self.rmax)
        return (bj * n + bi)[:, None], np.ones((ii.size, 1), dtype=np.float32)


def _interleave(x: NDArray, y: NDArray) -> NDArray:
    """Coordinate pairs ``(..., 2)`` from two same-shaped arrays."""
    out = np.empty(x.shape + (2,), dtype=x.dtype)
    out[..., 0] = x
    out[..., 1] = y
    return out


def _normalised(d: NDArray) -> NDArray:
    """``d / |d|`` of float32 directions ``(3, …)`` with components apart: the numbers
    of ``d / sqrt(sum(d * d, axis=-1))`` on the interleaved layout (the same sum order)."""
    n2 = d[0] * d[0]
    n2 += d[1] * d[1]
    n2 += d[2] * d[2]
    np.sqrt(n2, out=n2)
    d /= n2
    return d


@functools.lru_cache(maxsize=16)
def _disk_runs_cached(proj: _Disk, shape: Shape) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    # a per column, b per row, as on the full (n, n) uv table; _valid_ab is monotone in
    # |a| (a² + b² ≤ r², rounding included), so each row's valid texels are one run,
    # found by bisection with the same elementwise test (bit-identical to the full grid)
    uv = proj._row_uv(shape, slice(0, 1))[0]  # (n, 2): u per column, v of row 0
    n = shape[0]
    v = (np.arange(n, dtype=np.float64) + 0.5) / n
    a, _ = disk_ab(uv)
    b = 1.0 - 2.0 * v
    lo, hi = monotone_runs(a, b, proj._valid_ab)
    return readonly(lo[:, None]), readonly(hi[:, None])


@functools.lru_cache(maxsize=16)
def _disk_mask_cached(proj: _Disk, shape: Shape) -> NDArray[np.bool_]:
    # from the rows' runs (1024²: 3.5 -> ~0.5 ms, no float64 n² temporaries)
    lo, hi = proj.valid_runs(shape)
    return readonly(runs_mask(lo, hi, shape[1]))


def _azimuth(d: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """``(cos φ, sin φ, θ)`` of directions about F, with the ``x = y = 0`` rule of
    docs/conventions.md §2.3 (azimuth 0 on the axis)."""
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
        return d, self._valid_ab(a, b)

    def _radius_of_angle(self, theta: NDArray) -> NDArray:
        return np.sin(theta / 2.0)

    def _dirs_ab_f32(self, a: NDArray, b: NDArray) -> NDArray:
        r2 = a * a + b * b
        sq = np.sqrt(np.maximum(np.float32(1.0) - r2, np.float32(0.0)))
        d = np.empty((3,) + r2.shape, dtype=np.float32)
        np.multiply(np.float32(2.0) * a, sq, out=d[0])
        np.multiply(np.float32(2.0) * b, sq, out=d[1])
        np.subtract(np.float32(1.0), np.float32(2.0) * r2, out=d[2])
        return _normalised(d)

    def _density_ab_f32(self, a: NDArray, b: NDArray) -> NDArray:
        return np.where(a * a + b * b <= self.rmax**2, np.float32(16.0), np.float32(0.0))

    def _radius_over_rho(self, rho: NDArray, safe_rho: NDArray, z: NDArray) -> NDArray:
        # sin(θ/2)/ρ without trigonometry, each form where it does not cancel:
        # 1/sqrt(2(1 + z)) in the front hemisphere, sqrt((1 − z)/2)/ρ behind
        one = z.dtype.type(1)
        front = one / np.sqrt(np.maximum(z + one, z.dtype.type(0.5)) * z.dtype.type(2))
        back = np.sqrt((one - z) * z.dtype.type(0.5)) / safe_rho
        return np.where(z >= 0, front, back)

    def _dirs_of_ab(self, a: NDArray, b: NDArray, s: NDArray, n: int) -> NDArray:
        # d = (2a·sqrt(1 − r²), 2b·sqrt(1 − r²), 1 − 2r²), unit by construction;
        # outside the disk (q < 0) the formula's limit (0, 0, −1), as uv_to_dir gives
        q = ((n * n - s) * (1.0 / (n * n))).astype(np.float32)
        sq = np.sqrt(np.maximum(q, np.float32(0)))
        sq *= np.float32(2)
        d = np.empty((3,) + q.shape, dtype=np.float32)
        np.multiply(a, sq, out=d[0])
        np.multiply(b, sq, out=d[1])
        np.maximum(q * np.float32(2) - np.float32(1), np.float32(-1), out=d[2])
        return d

    def _dir_to_uv(self, d: NDArray) -> NDArray:
        # float64 inside: float32 arithmetic here costs ~2 ulp of uv, which the map's
        # conditioning turns into > 1e-6 rad (float32 round trip, docs/conventions.md §2)
        c, s, theta = _azimuth(d.astype(np.float64, copy=False))
        r = np.sin(theta / 2.0)
        return disk_uv(r * c, r * s).astype(d.dtype, copy=False)

    def uv_density(self, uv: ArrayLike) -> NDArray:
        a, b = disk_ab(as_float(uv))
        return np.where(a * a + b * b <= self.rmax**2, 16.0, 0.0)

    def _texel_solid_angle(self, shape: Shape) -> NDArray[np.float64]:
        ea, eb = disk_texel_edges(shape[0])
        return 4.0 * grid_disk_areas(ea, eb, self.rmax)  # (rect_disk_area per texel)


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
        return d, self._valid_ab(a, b)

    def _valid_ab(self, a: NDArray, b: NDArray) -> NDArray:
        # sqrt(a² + b²) ≤ 1 without the square root: a correctly rounded sqrt(x) is ≤ 1
        # exactly when x is at most the next float after 1 (x's own dtype), so the same
        # mask (tests/test_fastmath.py), 2× cheaper — a first call's valid mask
        x = np.asarray(a * a + b * b)
        if x.dtype.kind != "f":
            return np.sqrt(x) <= 1.0
        return x <= np.nextafter(x.dtype.type(1), x.dtype.type(2))

    def _radius_of_angle(self, theta: NDArray) -> NDArray:
        return theta / np.pi

    def _dirs_ab_f32(self, a: NDArray, b: NDArray) -> NDArray:
        r = np.sqrt(a * a + b * b)
        k = np.pi * np.sinc(r)
        d = np.empty((3,) + r.shape, dtype=np.float32)
        np.multiply(a, k, out=d[0])
        np.multiply(b, k, out=d[1])
        np.cos(np.pi * r, out=d[2])
        return _normalised(d)

    def _density_ab_f32(self, a: NDArray, b: NDArray) -> NDArray:
        r = np.sqrt(a * a + b * b)
        return np.where(r <= 1.0, 4.0 * np.pi**2 * np.sinc(r), 0.0).astype(np.float32)

    def _dirs_of_ab(self, a: NDArray, b: NDArray, s: NDArray, n: int) -> NDArray:
        # d = (a·sin(πr)/r, b·sin(πr)/r, cos(πr)), unit by construction (uv_to_dir);
        # r in float64, and beyond r = 1/2 through 1 − r: sin(πr) = sin(π(1 − r)),
        # cos(πr) = −cos(π(1 − r)), so float32 rounding of π·r (2.4e-7 rad near the
        # rim) never enters
        # (min(r, 1 − r) is the where(r > ½, 1 − r, r) of the two forms, in place)
        r64 = np.sqrt(s)
        r64 *= 1.0 / n
        far = r64 > 0.5
        t = np.subtract(1.0, r64)
        np.minimum(t, r64, out=t)
        t *= np.pi
        ps = t.astype(np.float32)
        r = r64.astype(np.float32)
        k = np.sin(ps)
        with np.errstate(invalid="ignore", divide="ignore"):
            k /= r  # (0/0 at the centre only, set below)
        if not s.all():
            k[s == 0] = np.float32(np.pi)  # sin(πr)/r → π at the centre
        d = np.empty((3,) + s.shape, dtype=np.float32)
        np.multiply(a, k, out=d[0])
        np.multiply(b, k, out=d[1])
        np.cos(ps, out=d[2])
        np.negative(d[2], out=d[2], where=far)
        return d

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

        return integrate_over_disk_texels(shape[0], density, mirrored=True, radial=True)
