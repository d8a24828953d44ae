"""Octahedral map (Cigolle et al. 2014, pole +Y), docs/conventions.md §2.6."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import UsageError
from .base import Projection, Shape, as_float, centre_coords_f32, sigma, soa_dirs


def _oct_point(p: NDArray, q: NDArray) -> NDArray:
    """Octahedron point ``P(p, q)`` with ``|P|₁ = 1`` (not normalised)."""
    return np.stack(_oct_components(p, q), axis=-1)


def _oct_components(p: NDArray, q: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """The components ``(x, y, z)`` of :func:`_oct_point`, apart."""
    h = 1.0 - np.abs(p) - np.abs(q)
    lower = h < 0
    px = np.where(lower, (1.0 - np.abs(q)) * sigma(p), p)
    pz = np.where(lower, (1.0 - np.abs(p)) * sigma(q), q)
    return px, h, pz


def _triangle_solid_angle(a: NDArray, b: NDArray, c: NDArray) -> NDArray:
    """Van Oosterom–Strackee solid angle of planar triangles (vertices ``(..., 3)``)."""
    la = np.linalg.norm(a, axis=-1)
    lb = np.linalg.norm(b, axis=-1)
    lc = np.linalg.norm(c, axis=-1)
    num = np.abs(np.einsum("...i,...i->...", a, np.cross(b, c)))
    den = (
        la * lb * lc
        + np.einsum("...i,...i->...", a, b) * lc
        + np.einsum("...i,...i->...", a, c) * lb
        + np.einsum("...i,...i->...", b, c) * la
    )
    return 2.0 * np.arctan2(num, den)


@dataclass(frozen=True)
class Octahedral(Projection):
    name = "octahedral"
    description = "octahedral N×N (N even), +Y at the centre, −Y at the corners"

    def shape(self, size: int) -> Shape:
        return (int(size), int(size))

    def check_shape(self, shape: Shape) -> Shape:
        shape = super().check_shape(shape)
        if shape[0] % 2:
            raise UsageError(f"octahedral: size {shape[0]} must be even")
        return shape

    def uv_to_dir(self, uv: ArrayLike) -> tuple[NDArray, NDArray]:
        uv = as_float(uv)
        p = 2.0 * uv[..., 0] - 1.0
        q = 2.0 * uv[..., 1] - 1.0
        d = _oct_point(p, q)
        d = d / np.sqrt(np.sum(d * d, axis=-1, keepdims=True))
        valid = (np.abs(p) <= 1) & (np.abs(q) <= 1)
        return d, valid

    def _dir_to_uv(self, d: NDArray) -> NDArray:
        x, y, z = d[..., 0], d[..., 1], d[..., 2]
        ell = np.abs(x) + np.abs(y) + np.abs(z)
        pp = x / ell
        qp = z / ell
        lower = y < 0
        p = np.where(lower, (1.0 - np.abs(qp)) * sigma(pp), pp)
        q = np.where(lower, (1.0 - np.abs(pp)) * sigma(qp), qp)
        out = np.empty(np.shape(p) + (2,), dtype=d.dtype)
        for k, t in enumerate((p, q)):  # (t + 1)/2 in place, then interleaved once
            t = np.asarray(t)
            t += 1.0
            t /= 2.0
            out[..., k] = t
        return out

    def texel_dirs_block(
        self,
        shape: Shape,
        lo: int,
        hi: int,
        dtype: type,
        ncols: int | None = None,
        col0: int = 0,
    ) -> NDArray:
        """Float32 texel-centre directions of whole rows, separably from exact
        integers: with ``c = 2i + 1 − n`` the centres are ``p = c/n``, so ``n·P(p, q)``
        has integer components (``n − |cᵢ| − |c_j|`` and the folded ``±(n − |c|)``),
        normalised in float64 and rounded once (the same directions as
        :meth:`uv_to_dir` to float32 rounding)."""
        n = shape[0]
        if np.dtype(dtype) != np.float32 or lo % n or (hi % n and hi != n * n):
            return super().texel_dirs_block(shape, lo, hi, dtype, ncols, col0)
        c = 2.0 * np.arange(n) + 1.0 - n  # exact integers
        ci = c[col0:ncols][None, :]
        cj = c[lo // n : -(-hi // n)][:, None]
        h = n - np.abs(ci) - np.abs(cj)
        lower = h < 0
        px = np.where(lower, (n - np.abs(cj)) * np.sign(ci), ci)
        pz = np.where(lower, (n - np.abs(ci)) * np.sign(cj), cj)
        inv = 1.0 / np.sqrt(px * px + h * h + pz * pz)
        d = np.empty((3,) + h.shape, dtype=np.float32)  # components apart (soa_dirs)
        np.multiply(px, inv, out=d[0], casting="same_kind")
        np.multiply(h, inv, out=d[1], casting="same_kind")
        np.multiply(pz, inv, out=d[2], casting="same_kind")
        return soa_dirs(d)

    def subtexel_samples(
        self, shape: Shape, offset: tuple[float, float]
    ) -> tuple[NDArray[np.float32], NDArray[np.bool_], NDArray[np.float32]]:
        # the default's float32 expressions (uv_to_dir, uv_density on the uv table),
        # separably: p per column, q per row, broadcast — the same numbers without the
        # uv table and without reductions over the interleaved last axis (the sums of
        # squares in the same order, component by component)
        n = shape[0]
        ox, oy = offset
        f = np.float32
        p = (f(2.0) * centre_coords_f32(n, ox) - f(1.0))[None, :]
        q = (f(2.0) * centre_coords_f32(n, oy) - f(1.0))[:, None]
        h = f(1.0) - np.abs(p) - np.abs(q)
        lower = h < 0
        px = np.where(lower, (f(1.0) - np.abs(q)) * sigma(p), p)
        pz = np.where(lower, (f(1.0) - np.abs(p)) * sigma(q), q)
        n2 = px * px
        n2 += h * h
        n2 += pz * pz
        d = np.empty((3,) + h.shape, dtype=np.float32)  # components apart
        norm = np.sqrt(n2)
        np.divide(px, norm, out=d[0])
        np.divide(h, norm, out=d[1])
        np.divide(pz, norm, out=d[2])
        dens = f(4.0) / n2**1.5
        valid = (np.abs(p) <= 1) & (np.abs(q) <= 1)
        return np.moveaxis(d, 0, -1), np.broadcast_to(valid, h.shape), dens

    #: x → −x: p → −p, the columns reversed; z → −z: q → −q, the rows reversed
    #: (both keep the fold: |p|, |q| and so the hemisphere are unchanged)
    image_mirror_axes = (0, 2)
    texel_dirs_mirror_exact = True  # (c = 2i + 1 − n: exact integers)

    def _fused_atlas_xy_f32(self, d: NDArray[np.float32], shape: Shape, pad: int) -> NDArray:
        # fused float32 form of _dir_to_uv + uv_to_atlas_xy (convert's hot path)
        f = np.float32
        x, y, z = d[..., 0], d[..., 1], d[..., 2]
        inv = np.abs(x)
        inv += np.abs(y)
        inv += np.abs(z)
        np.divide(f(1), inv, out=inv)
        pp = x * inv
        qp = z * inv
        lower = y < 0
        fp = f(1) - np.abs(qp)  # the folded coordinates (1 − |q'|)σ(p'), (1 − |p'|)σ(q')
        fq = f(1) - np.abs(pp)
        np.negative(fp, out=fp, where=pp < 0)
        np.negative(fq, out=fq, where=qp < 0)
        np.copyto(pp, fp, where=lower)
        np.copyto(qp, fq, where=lower)
        half = f(shape[0] / 2.0)
        off = f(shape[0] / 2.0 + pad - 0.5)
        # contiguous passes, interleaved once (strided halves of pairs are ~3x slower)
        pp *= half
        pp += off
        qp *= half
        qp += off
        out = np.empty(d.shape[:-1] + (2,), dtype=np.float32)
        out[..., 0] = pp
        out[..., 1] = qp
        return out

    def uv_density(self, uv: ArrayLike) -> NDArray:
        # 4/|P|³; |P|² summed component by component, in the order of a sum over the
        # last axis (the same numbers without the stacked points and their reduction:
        # the ``area`` plan's density of every sample of this source)
        uv = as_float(uv)
        px, h, pz = _oct_components(2.0 * uv[..., 0] - 1.0, 2.0 * uv[..., 1] - 1.0)
        n2 = px * px
        n2 += h * h
        n2 += pz * pz
        return 4.0 / n2**1.5

    def _texel_solid_angle(self, shape: Shape) -> NDArray[np.float64]:
        # the quadrant p, q < 0 (n even), mirrored onto the others: the grid and the
        # octahedron are symmetric under p → −p and q → −q, and σp σq > 0 there, so
        # every texel splits along its diagonal from (p0, q1) to (p1, q0); 4× less work
        # (the 1024² table was 0.65 s of an area first call).  The other quadrants'
        # values are their mirror images' (the same to float64 rounding)
        n = shape[0]
        h = n // 2
        e = np.arange(h + 1, dtype=np.float64) * (2.0 / n) - 1.0
        p0, q0 = np.meshgrid(e[:-1], e[:-1])
        p1, q1 = np.meshgrid(e[1:], e[1:])
        c00, c10 = _oct_point(p0, q0), _oct_point(p1, q0)
        c01, c11 = _oct_point(p0, q1), _oct_point(p1, q1)
        quad = _triangle_solid_angle(c00, c10, c01) + _triangle_solid_angle(c11, c01, c10)
        top = np.concatenate([quad, quad[:, ::-1]], axis=1)
        return np.concatenate([top, top[::-1]], axis=0)

    def _wrap_index(self, shape: Shape, ii: NDArray, jj: NDArray) -> NDArray[np.int64]:
        """Mirrored fold: (0, v) ≡ (0, 1 − v), (1, v) ≡ (1, 1 − v), (u, 0) ≡ (1 − u, 0),
        (u, 1) ≡ (1 − u, 1) (§2.6), applied to texel indices."""
        n = shape[0]
        i, j = np.asarray(ii).copy(), np.asarray(jj).copy()
        m = i < 0
        i, j = np.where(m, -1 - i, i), np.where(m, n - 1 - j, j)
        m = i >= n
        i, j = np.where(m, 2 * n - 1 - i, i), np.where(m, n - 1 - j, j)
        m = j < 0
        j, i = np.where(m, -1 - j, j), np.where(m, n - 1 - i, i)
        m = j >= n
        j, i = np.where(m, 2 * n - 1 - j, j), np.where(m, n - 1 - i, i)
        return (np.clip(j, 0, n - 1) * n + np.clip(i, 0, n - 1)).astype(np.int64)
