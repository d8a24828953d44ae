"""The :class:`Projection` interface and the shared machinery of all projections.

A projection maps texture coordinates ``uv (..., 2)`` to unit world directions
``(..., 3)`` and back (docs/conventions.md §2).  Single-image projections use the image's own
``(u, v)``; the cube map uses the coordinates of its ``hstrip`` atlas,
``u = (f + s)/6``, ``v = t`` (face ``f``, face coordinates ``s, t``), so that every
projection has one 2-D parameter space.

Besides the maps, each projection knows its valid region, its exact texel solid angles
and its *wrap rule*, expressed as an index map from a padded "atlas" of the image to
source texels (:meth:`Projection.atlas_fixups`).  Samplers read from that atlas, so
bilinear/bicubic footprints that cross a seam read the right neighbours without any
per-projection code in the sampler.
"""

from __future__ import annotations

import functools
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import UsageError
from ..geometry import normalize

Shape = tuple[int, ...]


def readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def as_float(x: ArrayLike) -> NDArray[np.floating]:
    """``x`` as a float32/float64 array (other dtypes → float64)."""
    a = np.asarray(x)
    if a.dtype not in (np.float32, np.float64):
        a = a.astype(np.float64)
    return a


def unit_dirs(dirs: ArrayLike) -> NDArray[np.floating]:
    """:func:`~envmap.geometry.normalize` of a float32/float64 copy of ``dirs``: zero or
    non-finite vectors give NaN (docs/conventions.md §0)."""
    return normalize(as_float(dirs))


def ring_texels(h: int, w: int, pad: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Column and row indices of the ``pad``-wide ring around an ``h × w`` image
    (rows −pad…−1 and h…h+pad−1 in full, then the side columns), O(perimeter)."""
    cols = np.arange(-pad, w + pad)
    side = np.concatenate([np.arange(-pad, 0), np.arange(w, w + pad)])
    top = np.concatenate([np.arange(-pad, 0), np.arange(h, h + pad)])
    ii = np.concatenate([np.tile(cols, top.size), np.tile(side, h)])
    jj = np.concatenate([np.repeat(top, cols.size), np.repeat(np.arange(h), side.size)])
    return ii.astype(np.int64), jj.astype(np.int64)


def soa_dirs(d: NDArray) -> NDArray:
    """Directions ``(3, …)`` (components apart) as a ``(n, 3)`` view whose components
    ``d[:, k]`` are each contiguous: the ufuncs of map building then run their SIMD
    loops (on the interleaved layout they run element by element, ~3× slower)."""
    return np.moveaxis(d, 0, -1).reshape(-1, 3)


def sigma(t: NDArray[np.floating]) -> NDArray[np.floating]:
    """``σ(t) = +1 if t ≥ 0 else −1`` (never 0; ``σ(−0.0) = +1``), docs/conventions.md §0."""
    t = np.asarray(t)
    one = t.dtype.type(1) if t.dtype.kind == "f" else 1.0
    return np.where(t >= 0, one, -one).astype(t.dtype, copy=False)  # (no float64 copy)


def texel_centres(h: int, w: int, dtype: type = np.float64) -> NDArray[np.floating]:
    """``(h, w, 2)`` texel-centre ``(u, v)`` of an ``h × w`` image (docs/conventions.md §1.2)."""
    u = (np.arange(w, dtype=np.float64) + 0.5) / w
    v = (np.arange(h, dtype=np.float64) + 0.5) / h
    uu, vv = np.meshgrid(u, v)
    return np.stack([uu, vv], axis=-1).astype(dtype, copy=False)


def centre_coords_f32(n: int, offset: float) -> NDArray[np.float32]:
    """Texel-centre coordinates ``(i + ½)/n`` along one image axis in float32, shifted by
    ``offset`` texels — the numbers of :meth:`Projection.texel_uv` (float64, rounded)
    plus the float32 offset ``offset/n``, as the default
    :meth:`Projection.subtexel_samples` adds them, without the 2-D uv table."""
    c = ((np.arange(n, dtype=np.float64) + 0.5) / n).astype(np.float32)
    return c + np.float32(offset / n)


def gauss_legendre(n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Nodes and weights of ``n``-point Gauss–Legendre on ``[0, 1]``."""
    x, w = np.polynomial.legendre.leggauss(n)
    return (x + 1.0) / 2.0, w / 2.0


@dataclass(frozen=True)
class Projection(ABC):
    """Abstract projection; concrete projections are frozen dataclasses (hashable)."""

    #: registry name, set by subclasses
    name = "abstract"
    #: one-line description for ``--help`` and docs
    description = ""
    #: whether :meth:`texel_solid_angle` is a closed form (Σ Ω = 4π to 1e-9)
    closed_form_solid_angle = True
    #: whether some texels of the image lie outside the mapped domain
    has_invalid_texels = False
    #: number of image axes before the channel axis (2 for images, 3 for cube faces)
    image_ndim = 2

    # -- shapes ------------------------------------------------------------------------
    @abstractmethod
    def shape(self, size: int) -> Shape:
        """Canonical pixel shape (without channels) for ``size`` = height in texels."""

    def size_of(self, shape: Shape) -> int:
        """Inverse of :meth:`shape`: the ``size`` (height) of an image shape."""
        return int(shape[-2])

    def check_shape(self, shape: Shape) -> Shape:
        """Validate an image shape (without channels); return it as a tuple.

        Raises
        ------
        UsageError
            Naming the actual and the expected shape.
        """
        shape = tuple(int(s) for s in shape)
        if len(shape) != self.image_ndim or min(shape) < 1:
            raise UsageError(
                f"{self.name}: image shape {shape} is not a non-empty {self.image_ndim}-axis shape"
            )
        want = self.shape(self.size_of(shape))
        if shape != want:
            raise UsageError(
                f"{self.name}: image shape {shape[-2]}x{shape[-1]} (HxW) has the wrong "
                f"aspect; expected {want[-2]}x{want[-1]}"
            )
        return shape

    # -- maps ----------------------------------------------------------------------------
    @abstractmethod
    def uv_to_dir(self, uv: ArrayLike) -> tuple[NDArray[np.floating], NDArray[np.bool_]]:
        """Directions ``(..., 3)`` for ``uv (..., 2)`` and a validity mask ``(...)``.

        Invalid ``uv`` (outside the mapped domain) still get a finite direction where
        the formula extends naturally; callers must use the mask.
        """

    @abstractmethod
    def _dir_to_uv(self, d: NDArray[np.floating]) -> NDArray[np.floating]:
        """``uv (..., 2)`` for unit directions ``d`` (already normalised)."""

    def dir_to_uv(self, dirs: ArrayLike) -> NDArray[np.floating]:
        """Texture coordinates ``(..., 2)`` of directions ``(..., 3)``.

        Directions are normalised first; zero or non-finite directions give NaN.
        Total on the sphere: every unit direction maps into the valid domain.
        """
        return self._dir_to_uv(unit_dirs(dirs))

    @abstractmethod
    def uv_density(self, uv: ArrayLike) -> NDArray[np.floating]:
        """Solid-angle density ``dω/(du dv)`` at ``uv (..., 2)`` (0 outside the domain)."""

    def uv_grid_shape(self, shape: Shape) -> tuple[int, int]:
        """Rows and columns of the texel grid in ``uv`` space (cube: the hstrip)."""
        return int(shape[-2]), int(shape[-1])

    # -- texel tables (cached, read-only) -------------------------------------------------
    def texel_uv(self, shape: Shape, dtype: type = np.float64) -> NDArray[np.floating]:
        """Texel-centre ``uv``, ``shape + (2,)``."""
        return _texel_uv_cached(self, tuple(shape), np.dtype(dtype).str)

    def _texel_uv(self, shape: Shape) -> NDArray[np.float64]:
        h, w = shape
        return texel_centres(h, w)

    def texel_dirs(
        self, shape: Shape, dtype: type = np.float64
    ) -> tuple[NDArray[np.floating], NDArray[np.bool_]]:
        """Texel-centre directions ``shape + (3,)`` and validity ``shape`` (cached)."""
        return _texel_dirs_cached(self, tuple(shape), np.dtype(dtype).str)

    def texel_dirs_cached(self, shape: Shape, dtype: type = np.float64) -> bool:
        """Whether :meth:`texel_dirs` for this grid is already in the cache."""
        return _texel_dirs_cached.contains(self, tuple(shape), np.dtype(dtype).str)

    def texel_dirs_block(
        self,
        shape: Shape,
        lo: int,
        hi: int,
        dtype: type,
        ncols: int | None = None,
        col0: int = 0,
    ) -> NDArray:
        """Texel-centre directions ``(hi − lo, 3)`` of flat texels ``lo … hi − 1``
        (C order); with ``ncols`` (whole rows only) just the columns ``col0 … ncols − 1``
        of each row, ``(rows · (ncols − col0), 3)`` (mirrored map building).  Projections with
        separable grids override this to build a block without the whole table.  The
        default slices :meth:`texel_dirs` when it is cached; otherwise, for single
        images whose table is ``uv_to_dir(texel_uv)``, it evaluates just the rows of
        the block in float64 and rounds them to ``dtype`` (the same numbers as the
        sliced table, without building it)."""
        if ncols is not None or col0:
            w = int(shape[-1])
            full = self.texel_dirs_block(shape, lo, hi, dtype)
            return full.reshape(-1, w, 3)[:, col0:ncols].reshape(-1, 3)
        rows = int(shape[-1])
        cls = type(self)
        plain = self.image_ndim == 2 and cls._texel_dirs is Projection._texel_dirs
        plain = plain and cls._texel_uv is Projection._texel_uv
        whole_rows = lo % rows == 0 and (hi % rows == 0 or hi == int(np.prod(shape)))
        if not plain or not whole_rows or self.texel_dirs_cached(shape, dtype):
            return self.texel_dirs(shape, dtype)[0].reshape(-1, 3)[lo:hi]
        h, w = shape
        u = (np.arange(w, dtype=np.float64) + 0.5) / w  # texel_centres, these rows
        v = (np.arange(lo // w, -(-hi // w), dtype=np.float64) + 0.5) / h
        uu, vv = np.meshgrid(u, v)
        d = self.uv_to_dir(np.stack([uu, vv], axis=-1))[0]
        return np.ascontiguousarray(d.reshape(-1, 3), dtype=dtype)

    def subtexel_samples(
        self, shape: Shape, offset: tuple[float, float]
    ) -> tuple[NDArray[np.float32], NDArray[np.bool_], NDArray[np.float32]]:
        """The point ``offset = (ox, oy)`` texels (``|o| < 1/2``, x right, y down) from
        every texel centre: float32 directions ``shape + (3,)``, validity ``shape`` and
        the solid-angle density :meth:`uv_density` ``shape`` float32 (the ``area``
        filter's supersamples, :mod:`envmap.sampling.footprint`).  Default: from the
        float32 texel-centre ``uv`` (:meth:`uv_to_dir`); separable grids override it
        with an evaluation that needs no full ``uv`` table (the same points to float32
        rounding)."""
        gh, gw = self.uv_grid_shape(shape)
        ox, oy = offset
        uv = self.texel_uv(shape, np.float32) + np.array([ox / gw, oy / gh], dtype=np.float32)
        d, valid = self.uv_to_dir(uv)
        return d, valid, np.asarray(self.uv_density(uv), dtype=np.float32)

    #: ``(k_columns, k_rows)`` for an image whose mirror symmetries are plain flips: the
    #: direction of texel ``(r, W − 1 − c)`` is that of ``(r, c)`` with component
    #: ``k_columns`` negated, and of ``(H − 1 − r, c)`` with ``k_rows`` negated, in the
    #: texel grid and in atlas pixels alike (lat-long, disks, octahedral, dual
    #: paraboloid); ``None``: no such flips (a class attribute, not a dataclass field)
    image_mirror_axes: ClassVar[tuple[int, int] | None] = None

    #: whether :meth:`texel_dirs_block` (float32) gives mirrored texels exactly the
    #: mirrored directions of :meth:`texel_mirrors` (grids of integer texel-centre
    #: coordinates: disks, dual paraboloid, octahedral), so map building may mirror
    #: directions instead of computing them
    texel_dirs_mirror_exact: ClassVar[bool] = False
    #: whether the (square) texel grid's transpose — texel ``(r, c)`` ↔ ``(c, r)`` — maps
    #: each texel's direction ``(x, y, z)`` to ``(−y, −x, z)``, exactly in float32
    #: :meth:`texel_dirs_block` (the disks: ``(a, b) → (−b, −a)``)
    texel_transpose: ClassVar[bool] = False
    #: whether swapping the two atlas coordinates gives those of ``(−y, −x, z)``, bit for
    #: bit in the float32 hot path (the disks)
    atlas_transpose: ClassVar[bool] = False

    @property
    def atlas_mirror_axes(self) -> frozenset[int]:
        """Axes ``k`` (0 = x, 1 = y, 2 = z) for which :meth:`mirror_atlas_xy` is
        implemented (default: those of :attr:`image_mirror_axes`)."""
        return frozenset(self.image_mirror_axes or ())

    def texel_mirrors(self, shape: Shape) -> dict[int, tuple[NDArray[np.intp] | None, bool]]:
        """Mirror symmetries of the texel grid, so that remap maps can be built for
        half or a quarter of the texels (:func:`envmap.sampling.maps.point_maps`).

        Returns ``{k: (rows, reversed)}``: in the 2-D remap grid ``H × W`` (cube faces
        stacked), texel ``(rows[r], W − 1 − c if reversed else c)`` has the direction
        of texel ``(r, c)`` with component ``k`` negated (``rows`` None: the same row);
        each is an involution.  ``reversed`` may also be an int ``p`` (not a bool)
        dividing ``W``: the columns reversed within each block of ``p`` columns,
        ``c ↦ p⌊c/p⌋ + p − 1 − (c mod p)`` (the dual paraboloid's halves).  Default:
        the column and row flips of :attr:`image_mirror_axes`, else none (every texel
        is computed)."""
        if self.image_mirror_axes is None:
            return {}
        k_cols, k_rows = self.image_mirror_axes
        return {k_cols: (None, True), k_rows: (np.arange(int(shape[0]))[::-1].copy(), False)}

    def mirror_atlas_xy(self, xy: NDArray, shape: Shape, pad: int, axis: int) -> None:
        """In place: atlas coordinates ``xy (..., 2)`` of directions → those of the
        same directions with component ``axis`` negated, for ``axis`` in
        :attr:`atlas_mirror_axes` (equal to computing them anew, to float rounding).
        Default, for :attr:`image_mirror_axes`: the flipped atlas coordinate
        ``c ↦ (size + 2 pad − 1) − c`` (x for the column axis, y for the row axis; a
        lat-long's u past its seam lands in the periodic padding, no wrap needed)."""
        if self.image_mirror_axes is None or axis not in self.image_mirror_axes:
            raise NotImplementedError(f"{self.name}: no atlas mirror for axis {axis}")
        k = self.image_mirror_axes.index(axis)  # 0: columns (atlas x), 1: rows (atlas y)
        c = xy[..., k]
        np.subtract(xy.dtype.type(int(shape[1 - k]) + 2 * pad - 1), c, out=c)

    def _texel_dirs(self, shape: Shape, dtype: np.dtype) -> tuple[NDArray, NDArray]:
        """Uncached texel-centre directions (projections may override with a faster,
        separable evaluation)."""
        return self.uv_to_dir(self.texel_uv(shape))

    def valid_mask(self, shape: Shape) -> NDArray[np.bool_]:
        """Texels whose centre lies in the mapped domain, ``shape`` bool."""
        shape = tuple(shape)
        if not self.has_invalid_texels and not self.texel_dirs_cached(shape):
            # every texel valid: no direction table (48 MB for a 2048×1024 lat-long)
            return _all_valid(self.check_shape(shape))
        return self.texel_dirs(shape)[1]

    def valid_runs(self, shape: Shape) -> tuple[NDArray[np.intp], NDArray[np.intp]] | None:
        """The valid texels of each row of the 2-D remap grid as ``k`` column runs:
        ``(starts, stops)``, each ``(H, k)``, texel ``(r, c)`` valid exactly when
        ``starts[r, q] ≤ c < stops[r, q]`` for some ``q`` (the texels of
        :meth:`valid_mask`; the runs of a row are disjoint, possibly empty), so that map
        building can mask whole row ends without a full mask.  None (default): no runs
        (every texel valid, or a region that is not a few runs per row)."""
        return None

    def texel_solid_angle(self, shape: Shape) -> NDArray[np.float64]:
        """Exact solid angle of every texel in steradians, ``shape`` float64 (cached).

        Σ over all texels = 4π (disk projections: each texel counts its part inside the
        disk).
        """
        return _solid_angle_cached(self, tuple(shape))

    @abstractmethod
    def _texel_solid_angle(self, shape: Shape) -> NDArray[np.float64]: ...

    # -- wrap rule / sampling support -----------------------------------------------------
    def atlas_shape(self, shape: Shape, pad: int) -> tuple[int, int]:
        """Shape of the padded sampling atlas."""
        h, w = shape
        return h + 2 * pad, w + 2 * pad

    def atlas_blocks(self, shape: Shape, pad: int) -> list[tuple[tuple, tuple]]:
        """``(source index, atlas slice)`` pairs copied verbatim into the atlas."""
        h, w = shape
        return [((slice(None), slice(None)), (slice(pad, pad + h), slice(pad, pad + w)))]

    def atlas_fixups(
        self, shape: Shape, pad: int
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float32]]:
        """The wrap rule, for the atlas texels not copied verbatim by :meth:`atlas_blocks`.

        Returns ``(dst, index, weight)``: flat atlas positions ``(n,)`` and, for each, the
        flat source texels ``(n, K)`` and weights ``(n, K)`` it is made of (index −1
        reads 0).  Only the padding (and, for disks, the texels outside the disk) is
        evaluated, so building a plan costs O(perimeter), not O(image).
        """
        ii, jj = self._fixup_texels(shape, pad)
        idx, wt = self._fixup_taps(shape, pad, ii, jj)
        wa = self.atlas_shape(shape, pad)[1]
        dst = (jj + pad) * wa + (ii + pad)
        return dst.astype(np.int64), idx.astype(np.int64), wt.astype(np.float32)

    def _fixup_texels(self, shape: Shape, pad: int) -> tuple[NDArray, NDArray]:
        """Texel indices (possibly out of range) of the atlas texels to fix: the ring of
        ``pad`` texels around a single image."""
        h, w = shape
        return ring_texels(h, w, pad)

    def _fixup_taps(
        self, shape: Shape, pad: int, ii: NDArray, jj: NDArray
    ) -> tuple[NDArray, NDArray]:
        """Taps of texels ``(ii, jj)`` (one tap from :meth:`_wrap_index` by default)."""
        idx = self._wrap_index(shape, ii, jj)
        return idx[:, None], np.ones(idx.shape + (1,), dtype=np.float32)

    def atlas_taps(self, shape: Shape, pad: int) -> tuple[NDArray[np.int64], NDArray]:
        """The wrap rule on the whole atlas: ``(index, weight)`` ``atlas_shape + (K,)``.

        Texels copied verbatim have one tap of weight 1 on themselves; the others come
        from :meth:`atlas_fixups`.  Projections whose seams do not map texel centres
        onto texel centres (cube edges, the paraboloid rim) interpolate the far side at
        the exact extended position, so a bilinear footprint straddling the seam is as
        accurate as one inside the image.
        """
        ash = self.atlas_shape(shape, pad)
        dst, fidx, fw = self.atlas_fixups(shape, pad)
        k = fidx.shape[1] if fidx.ndim == 2 else 1
        idx = np.full((ash[0] * ash[1], k), -1, dtype=np.int64)
        wt = np.zeros((ash[0] * ash[1], k), dtype=np.float32)
        ident = np.full(ash, -1, dtype=np.int64)
        src_index = np.arange(int(np.prod(shape)), dtype=np.int64).reshape(shape)
        for src_sl, dst_sl in self.atlas_blocks(shape, pad):
            ident[dst_sl] = src_index[src_sl]
        own = ident.ravel() >= 0
        idx[own] = ident.ravel()[own][:, None]  # unused taps repeat the texel, weight 0
        wt[own, 0] = 1.0
        idx[dst] = fidx
        wt[dst] = fw
        return idx.reshape(ash + (k,)), wt.reshape(ash + (k,))

    def atlas_index(self, shape: Shape, pad: int) -> NDArray[np.int64]:
        """Flat source-texel index for every atlas texel: the heaviest tap of
        :meth:`atlas_taps` (−1: no data, reads 0)."""
        idx, wt = self.atlas_taps(shape, pad)
        k = np.argmax(wt, axis=-1)
        return np.take_along_axis(idx, k[..., None], axis=-1)[..., 0]

    def _wrap_index(self, shape: Shape, ii: NDArray, jj: NDArray) -> NDArray[np.int64]:
        """Flat source index for (possibly out-of-range) texel indices; default clamp."""
        h, w = shape
        i = np.clip(ii, 0, w - 1)
        j = np.clip(jj, 0, h - 1)
        return (j * w + i).astype(np.int64)

    def uv_to_atlas_xy(self, uv: NDArray[np.floating], shape: Shape, pad: int) -> NDArray:
        """Continuous atlas pixel coordinates ``(..., 2)`` (x right, y down) of ``uv``,
        in the convention of ``cv2.remap`` (integer = texel centre)."""
        h, w = shape
        out = np.empty(np.shape(uv), dtype=np.result_type(uv, np.float32))
        np.multiply(uv[..., 0], w, out=out[..., 0])
        np.multiply(uv[..., 1], h, out=out[..., 1])
        out += out.dtype.type(pad - 0.5)
        return out

    def dir_to_atlas_xy(
        self, dirs: ArrayLike, shape: Shape, pad: int, trusted: bool = False
    ) -> NDArray:
        """Atlas coordinates of directions: :meth:`dir_to_uv` then :meth:`uv_to_atlas_xy`.

        ``trusted=True`` skips the normalisation (the caller guarantees finite unit
        vectors, e.g. rotated texel directions); the dtype of ``dirs`` is kept.
        """
        d = as_float(dirs)
        if trusted and d.dtype == np.float32:
            fused = self._fused_atlas_xy_f32(d, shape, pad)
            if fused is not None:
                return fused
        uv = self._dir_to_uv(d) if trusted else self.dir_to_uv(d)
        return self.uv_to_atlas_xy(uv, shape, pad)

    def _fused_atlas_xy_f32(self, d: NDArray[np.float32], shape: Shape, pad: int) -> NDArray | None:
        """Atlas coordinates of trusted float32 unit directions in one fused pass
        (convert's hot path), or None for the two-step default; projections with a
        closed form override it."""
        return None

    def __str__(self) -> str:
        return self.name


@functools.lru_cache(maxsize=16)
def _all_valid(shape: Shape) -> NDArray[np.bool_]:
    return readonly(np.ones(shape, dtype=bool))


@functools.lru_cache(maxsize=64)
def _texel_uv_cached(proj: Projection, shape: Shape, dtype: str) -> np.ndarray:
    return readonly(np.ascontiguousarray(proj._texel_uv(proj.check_shape(shape)), dtype=dtype))


def lru_table(maxsize: int):
    """``functools.lru_cache`` for table builders, plus ``contains(*args)`` (is the
    table already built?) and ``cache_clear()``.  Thread-safe enough for tables: a
    race builds the same immutable table twice."""

    def deco(fn):
        from collections import OrderedDict

        store: OrderedDict = OrderedDict()

        @functools.wraps(fn)
        def wrapper(*args):
            if args in store:
                store.move_to_end(args)
                return store[args]
            v = fn(*args)
            store[args] = v
            while len(store) > maxsize:
                store.popitem(last=False)
            return v

        wrapper.contains = lambda *args: args in store  # type: ignore[attr-defined]
        wrapper.cache_clear = store.clear  # type: ignore[attr-defined]
        return wrapper

    return deco


@lru_table(maxsize=64)
def _texel_dirs_cached(proj: Projection, shape: Shape, dtype: str) -> tuple:
    d, valid = proj._texel_dirs(proj.check_shape(shape), np.dtype(dtype))
    return readonly(np.ascontiguousarray(d, dtype=dtype)), readonly(np.asarray(valid))


@functools.lru_cache(maxsize=32)
def _solid_angle_cached(proj: Projection, shape: Shape) -> np.ndarray:
    return readonly(np.asarray(proj._texel_solid_angle(proj.check_shape(shape)), np.float64))


def monotone_runs(a: NDArray, b: NDArray, valid) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Per row ``j``, the run ``[lo_j, hi_j)`` of columns ``i`` with ``valid(a[i], b[j])``,
    by bisection (O(rows · log cols) evaluations of ``valid``, no full grid).

    ``a`` must be non-decreasing and ``valid(a, b)`` elementwise, depending on ``a``
    only through ``|a|`` and monotonically (true below a threshold): then the columns
    with ``a < 0`` are invalid … valid and those with ``a ≥ 0`` valid … invalid, and the
    valid ones form one run (e.g. ``a² + b² ≤ r²`` of a disk, float rounding included:
    each rounded operation is monotone).  The answers are those of ``valid`` on the full
    grid, bit for bit."""
    a = np.asarray(a)
    b = np.asarray(b).reshape(-1)
    n, k = a.size, b.size
    mid = int(np.searchsorted(a, 0.0))  # a[:mid] < 0 ≤ a[mid:]
    # both searches at once (half the calls): the left part's first valid column in
    # [0, mid) (mid: none), the right part's first invalid one in [mid, n) (n: none)
    bb = np.concatenate([b, b])
    want = np.repeat([True, False], k)
    lo = np.repeat(np.array([0, mid], np.intp), k)
    hi = np.repeat(np.array([mid, n], np.intp), k)
    while (lo < hi).any():
        m = (lo + hi) // 2
        hit = (valid(a[np.minimum(m, n - 1)], bb) == want) & (m < hi)
        hi = np.where(hit, m, hi)
        lo = np.where(hit | (m >= hi), lo, m + 1)
    return lo[:k], lo[k:]


def runs_mask(starts: NDArray, stops: NDArray, width: int, col0: int = 0) -> NDArray[np.bool_]:
    """Boolean ``(rows, width)`` mask of columns ``col0 … col0 + width − 1`` inside one of
    the runs ``starts[:, q] ≤ c < stops[:, q]`` (:meth:`Projection.valid_runs`)."""
    c = np.arange(col0, col0 + width)[None, :]
    if col0 + width >= 2**15 or (starts.size and int(stops.max()) >= 2**15):
        m = (c >= starts[:, :1]) & (c < stops[:, :1])
        for q in range(1, starts.shape[1]):
            m |= (c >= starts[:, q : q + 1]) & (c < stops[:, q : q + 1])
        return m
    # start ≤ c < stop ⟺ (c − start) mod 2¹⁶ < stop − start (all below 2¹⁵): one
    # subtraction and one comparison per run in uint16, a quarter of intp's memory
    # traffic (a 2048×1024 mask 7 -> 1.6 ms)
    c16 = c.astype(np.uint16)
    lo = np.clip(starts, 0, None)
    first, length = lo.astype(np.uint16), np.maximum(stops - lo, 0).astype(np.uint16)
    m = (c16 - first[:, :1]) < length[:, :1]
    for q in range(1, starts.shape[1]):
        m |= (c16 - first[:, q : q + 1]) < length[:, q : q + 1]
    return m


def bilinear_taps(
    x: NDArray, y: NDArray, w: int, h: int, base: NDArray | int = 0
) -> tuple[NDArray[np.int64], NDArray[np.float32]]:
    """Four-tap bilinear ``(index, weight)`` ``(..., 4)`` at continuous texel
    coordinates ``x, y`` (integer = texel centre) of a ``h × w`` grid whose flat indices
    start at ``base``; coordinates are clamped to the grid."""
    x = np.clip(x, 0.0, w - 1.0)
    y = np.clip(y, 0.0, h - 1.0)
    i0 = np.minimum(np.floor(x).astype(np.int64), w - 1)
    j0 = np.minimum(np.floor(y).astype(np.int64), h - 1)
    fx, fy = x - i0, y - j0
    i1 = np.minimum(i0 + 1, w - 1)
    j1 = np.minimum(j0 + 1, h - 1)
    idx = (
        np.stack([j0 * w + i0, j0 * w + i1, j1 * w + i0, j1 * w + i1], axis=-1)
        + np.asarray(base)[..., None]
    )
    wt = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], axis=-1)
    return idx.astype(np.int64), wt.astype(np.float32)
