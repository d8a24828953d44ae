"""Dual paraboloid (Heidrich–Seidel 1998), docs/conventions.md §2.5.

W = 2H; the left half holds the front hemisphere (z ≥ 0, centred on F = +Z), the right
half the back hemisphere (z < 0, centred on −F, seen with +X to the left).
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
    bilinear_taps,
    centre_coords_f32,
    monotone_runs,
    readonly,
    runs_mask,
    soa_dirs,
)
from .diskmath import disk_texel_edges, integrate_over_disk_texels, nearest_disk_texel


def _q(x: NDArray, y: NDArray) -> NDArray:
    """Antiderivative of ``4/(1 + x² + y²)²`` over ``[0, x] × [0, y]`` (§2.5)."""
    sx = np.sqrt(1.0 + x * x)
    sy = np.sqrt(1.0 + y * y)
    return 2.0 * (x / sx * np.arctan(y / sx) + y / sy * np.arctan(x / sy))


def _in_disk(a: NDArray, b: NDArray) -> NDArray[np.bool_]:
    """The validity test of :meth:`DualParaboloid.uv_to_dir` (``r² ≤ 1``)."""
    return a * a + b * b <= 1.0


@functools.lru_cache(maxsize=16)
def _runs_cached(proj: Projection, shape: Shape) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    # the expressions of DualParaboloid.uv_to_dir at the texel centres, separably (u per
    # column, v per row: the same numbers as on the full uv table); each half's a is
    # non-decreasing and r² ≤ 1 monotone in |a|: one run per half and row, by bisection
    # with the same elementwise test (bit-identical to the full grid)
    h, w = shape
    u = (np.arange(w, dtype=np.float64) + 0.5) / w
    v = (np.arange(h, dtype=np.float64) + 0.5) / h
    back = u >= 0.5
    up = np.where(back, 2.0 * u - 1.0, 2.0 * u)
    a = 2.0 * up - 1.0
    b = 1.0 - 2.0 * v
    split = int(np.count_nonzero(~back))  # the front half's columns [0, split)
    f0, f1 = monotone_runs(a[:split], b, _in_disk)
    b0, b1 = monotone_runs(a[split:], b, _in_disk)
    starts = np.stack([f0, b0 + split], axis=1)
    stops = np.stack([f1, b1 + split], axis=1)
    return readonly(starts), readonly(stops)


@functools.lru_cache(maxsize=16)
def _valid_cached(proj: Projection, shape: Shape) -> NDArray[np.bool_]:
    # from the rows' runs (no float64 h × w temporaries)
    starts, stops = proj.valid_runs(shape)
    return readonly(runs_mask(starts, stops, shape[1]))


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

    def valid_mask(self, shape: Shape) -> NDArray[np.bool_]:
        # the mask of uv_to_dir at the texel centres, without the direction table
        shape = tuple(shape)
        if self.texel_dirs_cached(shape):
            return self.texel_dirs(shape)[1]
        return _valid_cached(self, self.check_shape(shape))

    def valid_runs(self, shape: Shape) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Two runs per row, the texels inside the front and the back disk
        (:meth:`valid_mask`)."""
        return _runs_cached(self, self.check_shape(tuple(shape)))

    def texel_dirs_block(
        self,
        shape: Shape,
        lo: int,
        hi: int,
        dtype: type,
        ncols: int | None = None,
        col0: int = 0,
    ) -> NDArray:
        """Float32 texel-centre directions of whole rows from exact integers: with
        ``c = 2i + 1 − n`` per half (columns) and row, ``(a, b) = (c_i, −c_j)/n`` and
        ``s = n² r² = c_i² + c_j²``, ``d = (±2 n c_i, −2 n c_j, ±(n² − s))/(n² + s)``
        (front +, back −), evaluated in float64 and rounded once (the directions of
        :meth:`uv_to_dir` to float32 rounding)."""
        h, w = shape
        if np.dtype(dtype) != np.float32 or lo % w or (hi % w and hi != h * w):
            return super().texel_dirs_block(shape, lo, hi, dtype, ncols, col0)
        n = h
        col = np.arange(col0, w if ncols is None else ncols)
        back = col >= n
        ci = (2.0 * np.where(back, col - n, col) + 1.0 - n)[None, :]
        sgn = np.where(back, -1.0, 1.0)[None, :]
        cj = (2.0 * np.arange(lo // w, -(-hi // w)) + 1.0 - n)[:, None]
        s = ci * ci + cj * cj
        inv = 1.0 / (n * n + s)
        d = np.empty((3,) + s.shape, dtype=np.float32)  # components apart (soa_dirs)
        np.multiply((2.0 * n) * sgn * ci, inv, out=d[0], casting="same_kind")
        np.multiply((-2.0 * n) * cj, inv, out=d[1], casting="same_kind")
        np.multiply(sgn * (n * n - s), inv, out=d[2], casting="same_kind")
        return soa_dirs(d)

    def subtexel_samples(
        self, shape: Shape, offset: tuple[float, float]
    ) -> tuple[NDArray[np.float32], NDArray[np.bool_], NDArray[np.float32]]:
        # the default's float32 expressions (uv_to_dir, uv_density on the uv table),
        # separably: u (so the half, a) per column, v (so b) per row, broadcast — the
        # same numbers without the uv table, directions with components apart
        h, w = shape
        ox, oy = offset
        f = np.float32
        u, v = centre_coords_f32(w, ox), centre_coords_f32(h, oy)
        back = u >= 0.5
        up = np.where(back, f(2.0) * u - f(1.0), f(2.0) * u)
        a = (f(2.0) * up - f(1.0))[None, :]
        b = (f(1.0) - f(2.0) * v)[:, None]
        r2 = a * a + b * b
        sgn = np.where(back, f(-1.0), f(1.0))[None, :]
        den = f(1.0) + r2
        d = np.empty((3,) + r2.shape, dtype=np.float32)  # components apart
        np.divide(sgn * f(2.0) * a, den, out=d[0])
        np.divide(f(2.0) * b, den, out=d[1])
        np.divide(sgn * (f(1.0) - r2), den, out=d[2])
        valid = r2 <= 1.0
        dens = np.where(valid, f(32.0) / den**2, f(0.0))
        return np.moveaxis(d, 0, -1), valid, dens

    #: z → −z: the other half at the same (−a for the back's mirrored view) — the
    #: whole row reversed (u → 1 − u); y → −y: b → −b, the rows reversed
    image_mirror_axes = (2, 1)
    texel_dirs_mirror_exact = True  # (c = 2i + 1 − n: exact integers)

    @property
    def atlas_mirror_axes(self) -> frozenset[int]:
        """z and y (the image flips) and x (each half's columns flipped)."""
        return frozenset({0, 1, 2})

    def mirror_atlas_xy(self, xy: NDArray, shape: Shape, pad: int, axis: int) -> None:
        """x → −x: ``a → −a`` in each half, the atlas x reflected about its half's
        centre — ``x ↦ (n + 2 pad − 1) − x`` in the front half (``x ≤ n + pad − ½``,
        its rim included), ``x ↦ (3n + 2 pad − 1) − x`` in the back half; pairs outside
        the atlas (−10) stay.  Other axes: the image flips (:class:`Projection`)."""
        if axis != 0:
            super().mirror_atlas_xy(xy, shape, pad, axis)
            return
        n = int(shape[0])
        f = xy.dtype.type
        x = xy[..., 0]
        k = np.where(x <= f(n + pad - 0.5), f(n + 2 * pad - 1), f(3 * n + 2 * pad - 1))
        np.subtract(k, x, out=k)
        np.copyto(k, x, where=x < 0)  # (outside: unchanged)
        x[...] = k

    def texel_mirrors(self, shape: Shape) -> dict:
        # and x → −x: a → −a in both halves, each half's columns reversed (first: the
        # column mirror most sources can apply, a quarter of the grid with the rows')
        return {0: (None, int(shape[0])), **super().texel_mirrors(shape)}

    def _fused_atlas_xy_f32(self, d: NDArray[np.float32], shape: Shape, pad: int) -> NDArray:
        # fused float32 form of _dir_to_uv + uv_to_atlas_xy (convert's hot path):
        # x_atlas = (1 + a)·W/4 (+ W/2 behind) + pad − ½, y_atlas = (1 − b)·H/2 + pad − ½
        f = np.float32
        h, w = shape
        x, y, z = d[..., 0], d[..., 1], d[..., 2]
        back = z < 0
        inv = np.abs(z)
        inv += f(1)
        np.divide(f(1), inv, out=inv)
        # each coordinate in a contiguous temporary, interleaved once at the end
        # (numpy's loops on the strided halves of the pairs are ~3x slower)
        ox = np.multiply(x, inv)
        np.negative(ox, out=ox, where=back)
        ox *= f(w / 4.0)
        ox += f(w / 4.0 + pad - 0.5)
        np.add(ox, f(w / 2.0), out=ox, where=back)
        oy = np.multiply(y, inv, out=inv)
        oy *= f(-h / 2.0)
        oy += f(h / 2.0 + pad - 0.5)
        out = np.empty(d.shape[:-1] + (2,), dtype=np.float32)
        out[..., 0] = ox
        out[..., 1] = oy
        return out

    def _dir_to_uv(self, d: NDArray) -> NDArray:
        # a = ±x/(1 + |z|) (− behind), b = y/(1 + |z|), u = (1 + a)/4 (+ ½ behind),
        # v = (1 − b)/2 — in place, in the dtype of d (the ``area`` plan's hot path for
        # this source: 16 passes over the samples → 10, the same numbers: 1 + |z| is
        # 1 − z behind, and (up + 1)/2 is taken only there)
        lead = d.shape[:-1]
        d = d.reshape(-1, 3)  # (one direction too: arrays to work in place)
        x, y, z = d[..., 0], d[..., 1], d[..., 2]
        one = d.dtype.type(1)
        back = z < 0  # (z = −0 is in front, as z ≥ 0 said)
        den = np.abs(z)
        den += one
        a = np.array(x, dtype=d.dtype)
        np.negative(a, out=a, where=back)
        a /= den
        out = np.empty(d.shape[:-1] + (2,), dtype=d.dtype)
        a += one  # up = (1 + a)/2, then u = up/2 in front, (up + 1)/2 behind
        a /= d.dtype.type(2)
        np.add(a, one, out=a, where=back)
        a /= d.dtype.type(2)
        out[..., 0] = a
        b = np.divide(y, den, out=den)
        np.subtract(one, b, out=b)
        b /= d.dtype.type(2)
        out[..., 1] = b
        return out.reshape(lead + (2,))

    def uv_density(self, uv: ArrayLike) -> NDArray:
        # 32/(1 + r²)² inside the disks (da db = 8 du dv), 0 outside; in place (the
        # ``area`` plan's density of every sample of this source: the same numbers)
        uv = as_float(uv)
        lead = uv.shape[:-1]
        uv = uv.reshape(-1, 2)  # (one point too: arrays to work in place)
        u = uv[..., 0]
        t = uv.dtype.type(2)
        one = t / t
        a = np.multiply(u, t)  # 2u, less 1 in the back half: up; then a = 2 up − 1
        np.subtract(a, one, out=a, where=u >= 0.5)
        a *= t
        a -= one
        b = np.multiply(uv[..., 1], t)
        np.subtract(one, b, out=b)
        a *= a
        b *= b
        a += b  # r²
        inside = a <= 1.0
        a += one
        np.square(a, out=a)
        np.divide(one * 32, a, out=a)
        a[~inside] = 0
        return a.reshape(lead)

    def _texel_solid_angle(self, shape: Shape) -> NDArray[np.float64]:
        n = shape[0]
        ea, eb = disk_texel_edges(n)
        a0 = ea[:-1][None, :]
        a1 = ea[1:][None, :]
        b1 = eb[:-1][:, None]
        b0 = eb[1:][:, None]
        # the antiderivative once at every texel corner (the four corner terms of a
        # texel are entries of this one table: the same numbers as four grids' worth,
        # a quarter of the sqrt and arctan; 2048×1024 0.10 → 0.03 s)
        qc = _q(ea[None, :], eb[:, None])  # (n + 1, n + 1): row j, column i
        om = qc[:-1, 1:] - qc[:-1, :-1] - qc[1:, 1:] + qc[1:, :-1]
        # texels cut by the rim (or outside): integrate over texel ∩ disk
        fa = np.maximum(np.abs(a0), np.abs(a1))
        fb = np.maximum(np.abs(b0), np.abs(b1))
        interior = fa * fa + fb * fb <= 1.0
        rim = integrate_over_disk_texels(
            n, lambda a, b: 4.0 / (1.0 + a * a + b * b) ** 2, mirrored=True, rim_only=True,
            radial=True,
        )  # (the interior texels' areas are the exact ``om``)
        half = np.where(interior, om, rim)
        return np.concatenate([half, half], axis=1)

    def _fixup_texels(self, shape: Shape, pad: int) -> tuple[NDArray, NDArray]:
        """The padding and the texels outside each half's disk, out to ``pad + 1``
        texels beyond the rims (every texel a kernel of radius ``pad`` around a point of
        a disk can touch, on either side of the seam between the halves); farther ones
        are never read and are zero in the atlas.  O(perimeter): per row, the columns
        within ``pad + 1`` texels beyond either rim and not well inside its disk are the
        candidates, and the tests of the full grid decide among them (the same
        texels, in the same row-major order)."""
        h, w = shape
        c0 = (h - 1) / 2.0
        r_out = h / 2.0 + pad + 1.0
        r_in = max(h / 2.0 - 2.0, 0.0)  # (texels this far inside need no test)
        rows = np.arange(-pad, h + pad)
        dy2 = (rows - c0) ** 2
        x_out = np.sqrt(np.maximum(r_out * r_out - dy2, 0.0))
        x_in = np.where(dy2 < r_in * r_in, np.sqrt(np.maximum(r_in * r_in - dy2, 0.0)), -1.0)
        starts, stops = [], []
        for cx in (c0, h + c0):  # runs left and right of each disk's inner part
            lo = np.maximum(np.floor(cx - x_out), -pad)
            hi = np.minimum(np.ceil(cx + x_out), w + pad - 1)
            hole = x_in > 0
            hl = np.where(hole, np.ceil(cx - x_in), hi + 1)  # [hl, hr] well inside
            hr = np.where(hole, np.floor(cx + x_in), hi)
            for a, b in ((lo, np.minimum(hl - 1, hi)), (np.maximum(hr + 1, lo), hi)):
                starts.append(a)
                stops.append(b + 1)
        # the four runs of each row in column order, each clipped to start where the
        # ones before it end: disjoint, so the texels come out row-major without
        # repeats (as np.unique of the overlapping runs gave them, without its hash
        # and sort of every candidate: 2048x1024, 4.7 -> 0.4 ms)
        start = np.stack(starts, axis=1).astype(np.int64)  # (rows, 4)
        stop = np.stack(stops, axis=1).astype(np.int64)
        order = np.argsort(start, axis=1, kind="stable")
        start = np.take_along_axis(start, order, axis=1)
        stop = np.take_along_axis(stop, order, axis=1)
        stop = np.maximum(stop, start)  # (empty runs stay empty)
        reach = np.maximum.accumulate(stop, axis=1)
        start[:, 1:] = np.maximum(start[:, 1:], reach[:, :-1])
        start, stop = start.ravel(), stop.ravel()
        count = np.maximum(stop - start, 0)
        jj = np.repeat(np.repeat(rows, 4), count)
        first = np.cumsum(count) - count  # each run's position in the concatenation
        ii = np.repeat(start, count) + (np.arange(count.sum()) - np.repeat(first, count))
        # the tests of the full grid, on the candidates (a per column, b per row: the
        # same numbers)
        a = self._local_ab(ii, np.zeros(1), shape)[0]
        b = self._local_ab(np.zeros(1), jj, shape)[1]
        inside = (a * a + b * b <= 1.0) & (ii >= 0) & (ii < w) & (jj >= 0) & (jj < h)
        dj2 = (jj - c0) ** 2
        near = (ii - c0) ** 2 + dj2 <= r_out * r_out
        near |= (ii - (h + c0)) ** 2 + dj2 <= r_out * r_out
        keep = ~inside & near
        return ii[keep], jj[keep]

    def _fixup_texels_grid(self, shape: Shape, pad: int) -> tuple[NDArray, NDArray]:
        """:meth:`_fixup_texels` on the full grid (its definition; kept for the test)."""
        h, w = shape
        ii, jj = np.arange(-pad, w + pad), np.arange(-pad, h + pad)
        a = self._local_ab(ii, np.zeros(1), shape)[0][None, :]
        b = self._local_ab(np.zeros(1), jj, shape)[1][:, None]
        inside = (a * a + b * b <= 1.0) & ((ii >= 0) & (ii < w))[None, :]
        inside &= ((jj >= 0) & (jj < h))[:, None]
        c0 = (h - 1) / 2.0
        r_out = h / 2.0 + pad + 1.0
        dj2 = ((jj - c0) ** 2)[:, None]
        near = ((ii - c0) ** 2)[None, :] + dj2 <= r_out * r_out
        near |= ((ii - (h + c0)) ** 2)[None, :] + dj2 <= r_out * r_out
        r, c = np.nonzero(~inside & near)  # row-major
        return ii[c], jj[r]

    @staticmethod
    def _local_ab(ii: NDArray, jj: NDArray, shape: Shape) -> tuple[NDArray, NDArray]:
        """Disk coordinates of (possibly out-of-range) texel centres; columns left of
        the middle belong to the front half, the others to the back half."""
        h, w = shape
        u = (ii + 0.5) / w
        up = np.where(u >= 0.5, 2.0 * u - 1.0, 2.0 * u)
        return 2.0 * up - 1.0, 1.0 - 2.0 * (jj + 0.5) / h

    def _fixup_taps(self, shape: Shape, pad: int, ii: NDArray, jj: NDArray) -> tuple:
        """Wrap rule: the rim is a seam between the halves.  A texel outside a disk
        interpolates the other half bilinearly (over its valid texels) at the direction
        of the extended paraboloid — the mirrored azimuth — so footprints cross the rim
        seamlessly; with no valid tap there, the nearest valid texel of that half."""
        h, w = shape
        a, b = self._local_ab(ii, jj, shape)
        r2 = a * a + b * b
        sgn = np.where((ii + 0.5) / w >= 0.5, -1.0, 1.0)
        d = np.stack([sgn * 2.0 * a, 2.0 * b, sgn * (1.0 - r2)], axis=-1) / (1.0 + r2)[..., None]
        uv2 = self._dir_to_uv(d)
        x, y = uv2[..., 0] * w - 0.5, uv2[..., 1] * h - 0.5
        idx, wt = bilinear_taps(x, y, w, h)
        # the taps' validity from the rows' runs (the valid mask at these texels only)
        tr, tc = np.divmod(idx, w)
        rs, re = self.valid_runs(shape)
        ok = ((tc >= rs[tr, 0]) & (tc < re[tr, 0])) | ((tc >= rs[tr, 1]) & (tc < re[tr, 1]))
        wt = np.where(ok, wt, 0.0)
        tot = wt.sum(-1, keepdims=True)
        # fallback: nearest valid texel of the half the point landed in
        none = tot[:, 0] <= 0
        xn, yn = x[none], y[none]  # only these need the (costly) nearest valid texel
        back = xn >= w / 2 - 0.5
        bi, bj = nearest_disk_texel(np.where(back, xn - h, xn), yn, h)
        idx = idx.copy()
        idx[none] = (bj * w + np.where(back, bi + h, bi))[:, None]
        wt = np.where(none[:, None], np.array([1.0, 0, 0, 0]), wt / np.where(tot > 0, tot, 1.0))
        return idx, wt.astype(np.float32)
