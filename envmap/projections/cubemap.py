"""Cube map, docs/conventions.md §2.2 (OpenGL face table applied to world directions).

Pixels are ``(6, N, N, C)`` with faces +X, −X, +Y, −Y, +Z, −Z.  The 2-D texture
coordinates used by :class:`Projection` are those of the ``hstrip`` atlas:
``u = (f + s)/6``, ``v = t``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import UsageError
from .base import (
    Projection,
    Shape,
    as_float,
    bilinear_taps,
    ring_texels,
    soa_dirs,
    texel_centres,
    unit_dirs,
)

# d = M_f @ (α, β, 1) for face f  (α = 2s − 1 right, β = 2t − 1 down)
FACE_FROM_AB = np.array(
    [
        [[0, 0, 1], [0, -1, 0], [-1, 0, 0]],  # +X: ( 1, −β, −α)
        [[0, 0, -1], [0, -1, 0], [1, 0, 0]],  # −X: (−1, −β,  α)
        [[1, 0, 0], [0, 0, 1], [0, 1, 0]],  # +Y: ( α,  1,  β)
        [[1, 0, 0], [0, 0, -1], [0, -1, 0]],  # −Y: ( α, −1, −β)
        [[1, 0, 0], [0, -1, 0], [0, 0, 1]],  # +Z: ( α, −β,  1)
        [[-1, 0, 0], [0, -1, 0], [0, 0, -1]],  # −Z: (−α, −β, −1)
    ],
    dtype=np.float64,
)
# sc, tc as linear forms of (x, y, z) per face (OpenGL table); ma = |major component|
FACE_SC = np.array([[0, 0, -1], [0, 0, 1], [1, 0, 0], [1, 0, 0], [1, 0, 0], [-1, 0, 0]], float)
FACE_TC = np.array([[0, -1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1], [0, -1, 0], [0, -1, 0]], float)
FACE_AXIS = np.array([0, 0, 1, 1, 2, 2])
FACE_NAMES = ("+X", "-X", "+Y", "-Y", "+Z", "-Z")
#: the face a mirror x → −x (row 0) or y → −y (row 1) takes each face to
_MIRROR_FACE = np.array([[1, 0, 2, 3, 4, 5], [0, 1, 3, 2, 4, 5]], dtype=np.intp)


def select_face(d: NDArray[np.floating]) -> NDArray[np.int64]:
    """Face index of directions ``(..., 3)``: largest |component|, ties X < Y < Z,
    non-negative component → positive face (docs/conventions.md §2.2)."""
    ax, ay, az = np.abs(d[..., 0]), np.abs(d[..., 1]), np.abs(d[..., 2])
    is_x = (ax >= ay) & (ax >= az)
    is_y = ~is_x & (ay >= az)
    axis = np.where(is_x, 0, np.where(is_y, 1, 2))
    comp = np.take_along_axis(d, axis[..., None], axis=-1)[..., 0]
    return (2 * axis + np.where(comp >= 0, 0, 1)).astype(np.int64)


def dir_to_face_st(d: NDArray[np.floating]) -> tuple[NDArray[np.int64], NDArray, NDArray]:
    """Face and face coordinates ``s, t ∈ [0, 1]`` of unit directions (OpenGL table)."""
    f = select_face(np.nan_to_num(d))
    sc = np.einsum("...k,...k->...", FACE_SC.astype(d.dtype)[f], d)
    tc = np.einsum("...k,...k->...", FACE_TC.astype(d.dtype)[f], d)
    ma = np.abs(np.take_along_axis(d, FACE_AXIS[f][..., None], axis=-1)[..., 0])
    with np.errstate(invalid="ignore", divide="ignore"):
        s = (sc / ma + 1.0) / 2.0
        t = (tc / ma + 1.0) / 2.0
    return f, s, t


def dir_to_face_st_fast(d: NDArray[np.floating]) -> tuple[NDArray, NDArray, NDArray]:
    """:func:`dir_to_face_st` for finite directions without gathers (hot path)."""
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    ax, ay, az = np.abs(x), np.abs(y), np.abs(z)
    is_x = (ax >= ay) & (ax >= az)
    is_y = ~is_x & (ay >= az)
    xn, yn, zn = x < 0, y < 0, z < 0
    neg = np.where(is_x, xn, np.where(is_y, yn, zn))
    f = np.where(is_x, 0, np.where(is_y, 2, 4)).astype(np.int8) + neg
    sc = np.where(is_x, np.where(xn, z, -z), np.where(is_y | ~zn, x, -x))
    tc = np.where(is_y, np.where(yn, -z, z), -y)
    ma = np.where(is_x, ax, np.where(is_y, ay, az))
    inv = d.dtype.type(0.5) / ma
    s = sc * inv
    s += d.dtype.type(0.5)
    t = tc * inv
    t += d.dtype.type(0.5)
    return f, s, t


def face_st_to_dir(f: NDArray, s: NDArray, t: NDArray) -> NDArray:
    """Unit directions of face coordinates (inverse of :func:`dir_to_face_st`)."""
    s = np.asarray(s)
    t = np.asarray(t)
    dt = np.result_type(s.dtype, t.dtype, np.float32)
    a = (2.0 * s - 1.0).astype(dt, copy=False)
    b = (2.0 * t - 1.0).astype(dt, copy=False)
    inv = 1.0 / np.sqrt(1.0 + a * a + b * b)
    m = FACE_FROM_AB.astype(dt)
    f = np.asarray(f)
    out = np.empty(np.broadcast_shapes(f.shape, a.shape) + (3,), dtype=dt)
    for c in range(3):  # p_c = M[f, c, 0] α + M[f, c, 1] β + M[f, c, 2]; one gather each
        out[..., c] = (m[f, c, 0] * a + m[f, c, 1] * b + m[f, c, 2]) * inv
    return out


def _mirror_tables(n: int, pad: int, axis: int, dtype: np.dtype) -> tuple[NDArray, NDArray]:
    """Per face ``f``: ``K[f]`` with flipped coordinate ``c' = K[f] − c`` and the other
    coordinate's shift ``D[f]`` for the mirror of ``axis`` (0: x, 1: y) in the
    3 × 2 face atlas (:meth:`CubeMap.atlas_shape`)."""
    m = n + 2 * pad
    f = np.arange(6)
    g = _MIRROR_FACE[axis]
    pos = (f % 3, f // 3)  # (column, row) of each face block
    gpos = (g % 3, g // 3)
    k = (pos[axis] + gpos[axis]) * m + (2 * pad - 1 + n)
    dk = (gpos[1 - axis] - pos[1 - axis]) * m
    return k.astype(dtype), dk.astype(dtype)


def _mirror_pairs(xy: NDArray[np.float32], n: int, pad: int, axis: int) -> None:
    """:meth:`CubeMap.mirror_atlas_xy` of float32 pairs (contiguous pairs): the atlas
    block ``(⌊x/m⌋, ⌊y/m⌋)`` of each pair (the scaled pairs floored in one contiguous
    pass, as int8, read as one int16 per pair) indexes per-block tables
    (:func:`_pair_tables`): x → −x is ``x' = K[f] − x`` (y unchanged), y → −y one
    complex operation per pair, ``z' = z̄ + (D[f] + iK[f])`` with ``z = x + iy`` — the
    same products as the general path, so the same numbers; the pairs outside the atlas
    (both coordinates −10, as the map builder writes them) index entries that give −10
    again.  ~4x faster than the general path (measured)."""
    m = n + 2 * pad
    q = np.multiply(xy, np.float32(1.0 / m))
    np.floor(q, out=q)
    # (|x|, |y| < 2¹⁵ in an atlas: the blocks fit int8)
    pair = q.astype(np.int8).view(np.uint16)[..., 0]  # (bx, by) as one key
    tab = _pair_tables(n, pad, axis)
    if axis == 0:  # K − x;  −10 = (−20) − (−10)
        x = xy[..., 0]
        np.subtract(np.take(tab, pair), x, out=x)
    else:  # z̄ + D + iK = (x + D) + i(K − y);  −10 − 10i = (−10 + 10i) − 20i
        z = xy.view(np.complex64)[..., 0]
        np.add(np.conjugate(z), np.take(tab, pair), out=z)


@functools.lru_cache(maxsize=32)
def _pair_tables(n: int, pad: int, axis: int) -> NDArray:
    """The tables of :func:`_mirror_pairs`, indexed by the int8 atlas blocks ``(bx, by)``
    of a pair read as one uint16 (either byte order): the block ``f = 3 by + bx`` (codes
    clipped to −4 … 5; −4 … −1: outside): float32 ``K`` for x → −x, complex64
    ``D + iK`` for y → −y (65536 entries, read-only)."""
    k, dk = _mirror_tables(n, pad, axis, np.dtype(np.float32))
    if axis == 0:
        small = np.concatenate([np.full(4, -20.0), k]).astype(np.float32)
    else:
        small = np.concatenate([np.full(4, -20.0j), dk + 1j * k]).astype(np.complex64)
    b = np.arange(-128, 128, dtype=np.int8)
    bx, by = (g.ravel() for g in np.meshgrid(b, b, indexing="ij"))
    key = np.stack([bx, by], axis=-1).view(np.uint16)[:, 0]  # (as _mirror_pairs reads them)
    tab = np.empty(65536, dtype=small.dtype)
    tab[key] = small[np.clip(3 * by.astype(np.int64) + bx, -4, 5) + 4]
    tab.setflags(write=False)
    return tab


@dataclass(frozen=True)
class CubeMap(Projection):
    """Six N×N faces in the order +X, −X, +Y, −Y, +Z, −Z (OpenGL table on world
    directions; each face image is the mirror image of the view from the centre)."""

    name = "cubemap"
    description = "6 faces N×N (+X −X +Y −Y +Z −Z), OpenGL face table"
    image_ndim = 3

    def shape(self, size: int) -> Shape:
        return (6, int(size), int(size))

    def check_shape(self, shape: Shape) -> Shape:
        shape = tuple(int(s) for s in shape)
        if len(shape) != 3 or shape[0] != 6 or shape[1] != shape[2] or shape[1] < 1:
            raise UsageError(f"cubemap: pixel shape {shape} is not (6, N, N)")
        return shape

    def size_of(self, shape: Shape) -> int:
        return int(shape[-1])

    def _texel_uv(self, shape: Shape) -> NDArray:
        n = shape[1]
        st = texel_centres(n, n)
        f = np.arange(6, dtype=np.float64)[:, None, None]
        return np.stack([(f + st[None, ..., 0]) / 6.0, np.broadcast_to(st[..., 1], (6, n, n))], -1)

    def uv_to_dir(self, uv: ArrayLike) -> tuple[NDArray, NDArray]:
        uv = as_float(uv)
        u6 = uv[..., 0] * 6.0
        # NaN uv (from NaN directions) must stay NaN, not become an out-of-range face
        ff = np.clip(np.nan_to_num(np.floor(u6)), 0, 5)  # float, same dtype as uv
        f = ff.astype(np.int64)
        s = u6 - ff
        t = np.ascontiguousarray(uv[..., 1])
        valid = (uv[..., 0] >= 0) & (uv[..., 0] <= 1) & (t >= 0) & (t <= 1)
        return face_st_to_dir(f, s, t), valid

    def _dir_to_uv(self, d: NDArray) -> NDArray:
        if d.dtype == np.float32 and d.ndim > 1:
            return self._uv_f32(d)
        return self._uv_general(d)

    @staticmethod
    def _uv_general(d: NDArray) -> NDArray:
        """:meth:`_dir_to_uv` through :func:`dir_to_face_st` (any dtype and shape)."""
        f, s, t = dir_to_face_st(d)
        # keep s < 1 so that u stays on face f (s = 1 exactly would read as face f + 1)
        s = np.minimum(s, np.nextafter(d.dtype.type(1), d.dtype.type(0)))
        u = ((f + s) / 6.0).astype(d.dtype, copy=False)
        # f + s and the division round: for s ≈ 1 the result can be (f + 1)/6, which
        # uv_to_dir reads as face f + 1.  Step u by ulps until floor(6u) is f again.
        six = d.dtype.type(6)
        for _ in range(4):
            k = np.floor(u * six)
            u = np.where(
                k > f,
                np.nextafter(u, d.dtype.type(0)),
                np.where(k < f, np.nextafter(u, d.dtype.type(1)), u),
            )
        return np.stack([u, t], axis=-1).astype(d.dtype, copy=False)

    @staticmethod
    def _uv_f32(d: NDArray) -> NDArray:
        """:meth:`_dir_to_uv` of float32 directions without gathers or einsum (the
        ``area`` filter's plan evaluates it for every supersample): the same face
        selection and components as :func:`dir_to_face_st` (exact selections), the same
        float32 ``s = (sc/ma + 1)/2``, ``u = (f + s)/6`` in float64, and the ulp steps
        only where ``floor(6u) ≠ f`` — bit-identical to the general path (finite ``d``;
        non-finite directions give NaN there and here)."""
        f32 = np.float32
        # components as contiguous arrays (the passes below ran ~2× slower on the
        # interleaved views), and the components' selections as sign flips: exact, so
        # the same bits as the nested selections they replace
        x, y, z = (np.ascontiguousarray(d[..., i]) for i in range(3))
        ax, ay, az = np.abs(x), np.abs(y), np.abs(z)
        is_x = (ax >= ay) & (ax >= az)
        is_y = ~is_x & (ay >= az)
        is_z = ~(is_x | is_y)
        xn, yn, zn = x < 0, y < 0, z < 0
        neg = (is_x & xn) | (is_y & yn) | (is_z & zn)
        f = is_y.astype(f32)
        f *= f32(2)
        f += is_z.astype(f32) * f32(4)
        f += neg  # face 2·axis + (the axis' component < 0)
        ma = np.where(is_x, ax, np.where(is_y, ay, az))  # (not a max: NaN components)
        sc = np.where(is_x, -z, x)  # −z on ±X (z on −X), x on ±Y, x on +Z (−x on −Z)
        np.negative(sc, out=sc, where=(is_x & xn) | (is_z & zn))
        tn = np.where(is_y, z, -y)  # −y, but z on +Y and −z on −Y
        np.negative(tn, out=tn, where=is_y & yn)
        out = np.empty(d.shape[:-1] + (2,), dtype=np.float32)
        t = out[..., 1]
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.divide(sc, ma, out=sc)
            s += f32(1)
            s /= f32(2)
            np.divide(tn, ma, out=t)
            t += f32(1)
            t /= f32(2)
        np.minimum(s, np.nextafter(f32(1), f32(0)), out=s)
        u = out[..., 0]
        u[...] = (f.astype(np.float64) + s) / 6.0
        # (f + s)/6 can round to (f + 1)/6, read back as face f + 1: step those by ulps
        # (as _dir_to_uv; floor(6u) = f elsewhere, where the steps change nothing)
        k = np.floor(u * f32(6))
        bad = np.flatnonzero((k != f).reshape(-1))
        if bad.size:
            ub, fb = u.reshape(-1)[bad], f.reshape(-1)[bad]
            for _ in range(4):
                kb = np.floor(ub * f32(6))
                up = np.where(kb < fb, np.nextafter(ub, f32(1)), ub)
                ub = np.where(kb > fb, np.nextafter(ub, f32(0)), up)
            out.reshape(-1, 2)[bad, 0] = ub
        return out

    def dir_to_face_st(self, dirs: ArrayLike):
        """``(face, s, t)`` of directions ``(..., 3)`` (normalised first)."""
        return dir_to_face_st(unit_dirs(dirs))

    def uv_density(self, uv: ArrayLike) -> NDArray:
        uv = as_float(uv)
        u6 = uv[..., 0] * 6.0
        s = u6 - np.clip(np.floor(u6), 0, 5)
        a = 2.0 * s - 1.0
        b = 2.0 * uv[..., 1] - 1.0
        return 24.0 / (1.0 + a * a + b * b) ** 1.5  # dα dβ = 24 du dv in hstrip uv

    def uv_grid_shape(self, shape: Shape) -> tuple[int, int]:
        return int(shape[1]), 6 * int(shape[1])

    def _texel_solid_angle(self, shape: Shape) -> NDArray[np.float64]:
        n = shape[1]
        e = np.arange(n + 1, dtype=np.float64) * (2.0 / n) - 1.0
        a, b = np.meshgrid(e, e)  # a along columns (α), b along rows (β)
        corner = np.arctan2(a * b, np.sqrt(1.0 + a * a + b * b))
        om = corner[1:, 1:] - corner[1:, :-1] - corner[:-1, 1:] + corner[:-1, :-1]
        return np.broadcast_to(om, (6, n, n)).copy()

    # atlas: six padded faces on a 3 × 2 grid (keeps both sides < 32767 for cv2.remap
    # up to N ≈ 10900); face f sits in column f % 3, row f // 3
    def atlas_shape(self, shape: Shape, pad: int) -> tuple[int, int]:
        m = shape[1] + 2 * pad
        return 2 * m, 3 * m

    def atlas_blocks(self, shape: Shape, pad: int) -> list:
        n = shape[1]
        m = n + 2 * pad
        out = []
        for f in range(6):
            r, c = divmod(f, 3)
            dst = (slice(r * m + pad, r * m + pad + n), slice(c * m + pad, c * m + pad + n))
            out.append(((f, slice(None), slice(None)), dst))
        return out

    def atlas_fixups(self, shape: Shape, pad: int) -> tuple:
        """Seamless padding: each pad texel interpolates the neighbouring face bilinearly
        at the direction of the extended face plane (its exact position, unlike the
        topological neighbour of ARB_seamless_cube_map, which is up to half a texel off
        along the edge); corner pads land on whichever face that direction selects."""
        n = shape[1]
        m = n + 2 * pad
        ii, jj = ring_texels(n, n, pad)
        wa = self.atlas_shape(shape, pad)[1]
        # the six faces' rings in one batch (elementwise: the numbers of one face at a
        # time, a sixth of the calls)
        f = np.repeat(np.arange(6), ii.size)
        ii, jj = np.tile(ii, 6), np.tile(jj, 6)
        d = face_st_to_dir(f, (ii + 0.5) / n, (jj + 0.5) / n)
        g, s2, t2 = dir_to_face_st_fast(d)
        idx, wt = bilinear_taps(s2 * n - 0.5, t2 * n - 0.5, n, n, g.astype(np.int64) * n * n)
        r, c = np.divmod(f, 3)
        dst = (r * m + jj + pad) * wa + (c * m + ii + pad)
        return dst, idx, wt

    def uv_to_atlas_xy(self, uv: NDArray, shape: Shape, pad: int) -> NDArray:
        u6 = uv[..., 0] * 6.0
        f = np.clip(np.nan_to_num(np.floor(u6)), 0, 5)
        return self._face_xy(f, u6 - f, uv[..., 1], shape, pad)

    def _face_xy(self, f, s, t, shape: Shape, pad: int) -> NDArray:
        n = shape[1]
        m = n + 2 * pad
        faces = np.arange(6)
        offx = ((faces % 3) * m + (pad - 0.5)).astype(s.dtype)
        offy = ((faces // 3) * m + (pad - 0.5)).astype(s.dtype)
        f = np.asarray(f).astype(np.intp, copy=False)
        out = np.empty(np.shape(s) + (2,), dtype=s.dtype)
        np.multiply(s, n, out=out[..., 0])
        out[..., 0] += offx[f]
        np.multiply(t, n, out=out[..., 1])
        out[..., 1] += offy[f]
        return out

    atlas_mirror_axes = frozenset({0, 1})

    def texel_mirrors(self, shape: Shape) -> dict[int, tuple[NDArray[np.intp] | None, bool]]:
        # in the stacked (6n, n) grid: x → −x swaps +X/−X and reverses every face's
        # columns (s → 1 − s); y → −y swaps +Y/−Y and reverses every face's rows
        n = int(shape[1])
        face = np.arange(6 * n) // n
        j = np.arange(6 * n) % n
        rows_x = _MIRROR_FACE[0][face] * n + j
        rows_y = _MIRROR_FACE[1][face] * n + (n - 1 - j)
        return {0: (rows_x, True), 1: (rows_y, False)}

    def mirror_atlas_xy(self, xy: NDArray, shape: Shape, pad: int, axis: int) -> None:
        # the face from the atlas block of the position (column f % 3, row f // 3, side
        # m), then within the mirrored face's block s → 1 − s (x) or t → 1 − t (y):
        # c ↦ K[f] − c for the flipped coordinate, the other shifted by D[f] blocks
        n = int(shape[1])
        m = n + 2 * pad
        if xy.dtype == np.float32 and xy.strides[-1] == 4 and xy.shape[-1] == 2:
            _mirror_pairs(xy, n, pad, axis)
            return
        x, y = xy[..., 0], xy[..., 1]
        outside = (x < 0) | (y < 0)  # (non-finite directions were moved to −10)
        inv = xy.dtype.type(1.0 / m)
        f = (y * inv).astype(np.intp)
        f *= 3
        f += (x * inv).astype(np.intp)
        np.clip(f, 0, 5, out=f)
        k, dk = _mirror_tables(n, pad, axis, xy.dtype)
        flip, other = xy[..., axis], xy[..., 1 - axis]
        np.subtract(k[f], flip, out=flip)
        if axis == 1:  # +Y and −Y sit in different atlas columns
            other += dk[f]
        if outside.any():
            xy[outside] = -10.0

    def dir_to_atlas_xy(
        self, dirs: ArrayLike, shape: Shape, pad: int, trusted: bool = False
    ) -> NDArray:
        d = as_float(dirs)
        if not trusted:
            d = unit_dirs(d)
        elif d.dtype == np.float32 and d.ndim == 2:
            return self._fused_atlas_xy_f32(d, shape, pad)
        f, s, t = dir_to_face_st_fast(d)
        return self._face_xy(f, s, t, shape, pad)

    def _fused_atlas_xy_f32(self, d: NDArray[np.float32], shape: Shape, pad: int) -> NDArray:
        # dir_to_face_st_fast + _face_xy for float32 (convert's hot path), the same
        # numbers from fewer and cheaper passes: ma as the largest |component| (the
        # selected face's, whichever tie rule), sc and tc assembled in place by masked
        # copies and negations, the face as int8 from the bool masks' bytes, its block
        # offsets gathered from 6-entry tables (1.1 -> 0.6 ms per 64k directions)
        f32 = np.float32
        n = int(shape[1])
        m = n + 2 * pad
        x, y, z = d[..., 0], d[..., 1], d[..., 2]
        ax, ay, az = np.abs(x), np.abs(y), np.abs(z)
        is_x = ax >= ay
        is_x &= ax >= az
        is_y = ay >= az
        is_y &= ~is_x
        is_z = ~is_x
        is_z &= ~is_y
        xn, yn, zn = x < 0, y < 0, z < 0
        np.maximum(ax, ay, out=ax)
        np.maximum(ax, az, out=ax)  # ma
        inv = np.divide(f32(0.5), ax, out=ax)
        # sc: x-major (−z if x ≥ 0 else z), y-major x, z-major (x if z ≥ 0 else −x)
        sc = x.copy()
        np.negative(x, out=sc, where=is_z & zn)
        np.copyto(sc, z, where=is_x & xn)
        np.negative(z, out=sc, where=is_x & ~xn)
        # tc: y-major (z if y ≥ 0 else −z), else −y
        tc = np.negative(y)
        np.copyto(tc, z, where=is_y & ~yn)
        np.negative(z, out=tc, where=is_y & yn)
        # face 2·axis + negative, from the masks' bytes (0/1)
        face = is_y.view(np.int8) * np.int8(2)
        face += is_z.view(np.int8) * np.int8(4)
        neg = is_x & xn
        neg |= is_y & yn
        neg |= is_z & zn
        face += neg.view(np.int8)
        faces = np.arange(6)
        offx = ((faces % 3) * m + (pad - 0.5)).astype(np.float32)
        offy = ((faces // 3) * m + (pad - 0.5)).astype(np.float32)
        # contiguous passes, interleaved once (strided halves of pairs are ~3x slower)
        np.multiply(sc, inv, out=sc)
        sc += f32(0.5)
        sc *= f32(n)
        sc += np.take(offx, face)
        np.multiply(tc, inv, out=tc)
        tc += f32(0.5)
        tc *= f32(n)
        tc += np.take(offy, face)
        out = np.empty(d.shape[:-1] + (2,), dtype=np.float32)
        out[..., 0] = sc
        out[..., 1] = tc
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
        n = shape[1]
        if lo % n or hi % n:
            return super().texel_dirs_block(shape, lo, hi, dtype, ncols, col0)
        # whole face rows: per face, outer products of column and row tables
        e = (2.0 * (np.arange(n) + 0.5) / n - 1.0).astype(dtype)
        nc = n if ncols is None else ncols
        d = np.empty((3, (hi - lo) // n, nc - col0), dtype=dtype)  # components apart (soa_dirs)
        r0 = lo // n
        for r_start in range(r0, hi // n):
            if r_start != r0 and r_start % n:
                continue
            face = r_start // n
            r_stop = min(hi // n, (face + 1) * n)
            a = e[None, col0:nc]
            b = e[r_start % n : r_start % n + (r_stop - r_start), None]
            inv = 1.0 / np.sqrt(1.0 + a * a + b * b)
            basis = (a * inv, b * inv, inv)
            m = FACE_FROM_AB[face]
            out = d[:, r_start - r0 : r_stop - r0]
            for c in range(3):
                k = int(np.flatnonzero(m[c])[0])
                np.multiply(basis[k], np.dtype(dtype).type(m[c][k]), out=out[c])
        return soa_dirs(d)

    def subtexel_samples(
        self, shape: Shape, offset: tuple[float, float]
    ) -> tuple[NDArray[np.float32], NDArray[np.bool_], NDArray[np.float32]]:
        # separable per face: α per column, β per row (float64, rounded once), every
        # component ±α/|p|, ±β/|p| or ±1/|p| (no face gathers); density 24/|p|³
        n = shape[1]
        ox, oy = offset
        i = np.arange(n, dtype=np.float64) + 0.5
        a = 2.0 * (i + ox) / n - 1.0
        b = 2.0 * (i + oy) / n - 1.0
        inv = 1.0 / np.sqrt(1.0 + a[None, :] ** 2 + b[:, None] ** 2)
        basis = [(a[None, :] * inv).astype(np.float32), (b[:, None] * inv).astype(np.float32)]
        basis.append(inv.astype(np.float32))
        d = np.empty((3, 6, n, n), dtype=np.float32)  # components apart (soa_dirs)
        for f in range(6):
            for c in range(3):
                k = int(np.flatnonzero(FACE_FROM_AB[f][c])[0])
                np.multiply(basis[k], np.float32(FACE_FROM_AB[f][c][k]), out=d[c, f])
        # (inv·inv·inv, not inv**3: numpy's pow is ~8× slower; the float32 densities are
        # the same, every one of 5.5 M at n = 1 … 1024 and four offsets, measured)
        dens = np.broadcast_to((24.0 * (inv * inv * inv)).astype(np.float32), (6, n, n))
        return np.moveaxis(d, 0, -1), np.ones((6, n, n), dtype=bool), dens

    def _texel_dirs(self, shape: Shape, dtype: np.dtype) -> tuple[NDArray, NDArray]:
        # every component of a face is ±α/|p|, ±β/|p| or ±1/|p|: build those once
        n = shape[1]
        e = 2.0 * (np.arange(n) + 0.5) / n - 1.0
        inv = 1.0 / np.sqrt(1.0 + e[None, :] ** 2 + e[:, None] ** 2)
        basis = [
            (e[None, :] * inv).astype(dtype),
            (e[:, None] * inv).astype(dtype),
            inv.astype(dtype),
        ]
        d = np.empty((6, n, n, 3), dtype=dtype)
        for f in range(6):
            for c in range(3):
                k = int(np.flatnonzero(FACE_FROM_AB[f][c])[0])
                np.multiply(basis[k], dtype.type(FACE_FROM_AB[f][c][k]), out=d[f, ..., c])
        return d, np.ones((6, n, n), dtype=bool)
