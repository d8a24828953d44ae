"""Padded sampling atlases and the cv2.remap wrapper.

An atlas is the source image surrounded by ``pad`` texels filled by the projection's
wrap rule (:meth:`envmap.projections.Projection.atlas_fixups`): periodic columns and
across-the-pole rows for lat-long, adjacent faces for the cube, the mirrored fold for
octahedral, the other hemisphere for the dual paraboloid, the nearest valid texel
outside a disk.  A bilinear or bicubic footprint anywhere in the valid domain then
reads only correct neighbours, and one ``cv2.remap`` call does all the filtering.
"""

from __future__ import annotations

import functools
import threading
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..projections.base import Projection, Shape

#: OpenCV's remap needs both image sides below SHRT_MAX
_CV_MAX = 32767
#: map chunk width / height for point lookups
_CHUNK_W = 4096
_CHUNK_H = 8192


@dataclass(frozen=True)
class AtlasPlan:
    """How to build a padded atlas: verbatim block copies, then every other atlas
    texel as a weighted sum of ``K`` source texels (``fix_src``/``fix_w``: ``(k, K)``;
    index −1 reads 0)."""

    atlas_shape: tuple[int, int]
    blocks: tuple
    fix_dst: NDArray[np.int64]
    fix_src: NDArray[np.int64]
    fix_w: NDArray[np.float32]
    #: blocks and fix-ups cover every atlas texel (then no zero fill is needed)
    covered: bool = False
    #: all fix-ups are single taps of weight 1 (a plain gather)
    gather_only: bool = False


@functools.lru_cache(maxsize=32)
def atlas_plan(proj: Projection, shape: Shape, pad: int) -> AtlasPlan:
    """Cached :class:`AtlasPlan` for a projection, image shape and pad width."""
    dst, src, w = proj.atlas_fixups(shape, pad)
    w = np.ascontiguousarray(w, dtype=np.float32)
    src = np.ascontiguousarray(src)
    w[src < 0] = 0.0
    for a in (dst, src, w):
        a.setflags(write=False)
    blocks = tuple(proj.atlas_blocks(shape, pad))
    ash = proj.atlas_shape(shape, pad)
    # every atlas texel written by a block or a fix-up (O(n), no sort; disks fix texels
    # inside the image too, so counts of the two would overlap — but fewer writes than
    # atlas texels cannot cover it: the disks' and the dual paraboloid's corners)
    writes = dst.size + sum(
        int(np.prod([len(range(*sl.indices(n))) for sl, n in zip(dst_sl, ash, strict=True)]))
        for _, dst_sl in blocks
    )
    covered = False
    if writes >= ash[0] * ash[1]:
        hit = np.zeros(ash, dtype=bool)
        for _, dst_sl in blocks:
            hit[dst_sl] = True
        hit.reshape(-1)[dst] = True
        covered = bool(hit.all())
    gather_only = src.shape[1] == 1 and bool(np.all(w == 1))
    return AtlasPlan(ash, blocks, dst, src, w, bool(covered), gather_only)


def build_atlas(pixels: NDArray[np.float32], proj: Projection, pad: int) -> NDArray[np.float32]:
    """The padded atlas ``(Ha, Wa, C)`` float32 of ``pixels`` (image shape + channels)."""
    shape = tuple(pixels.shape[:-1])
    c = pixels.shape[-1]
    plan = atlas_plan(proj, shape, pad)
    alloc = np.empty if plan.covered else np.zeros
    atlas = alloc(plan.atlas_shape + (c,), dtype=np.float32)
    for src_sl, dst_sl in plan.blocks:
        atlas[dst_sl] = pixels[src_sl]
    if plan.fix_dst.size:
        atlas.reshape(-1, c)[plan.fix_dst] = _fixup_values(pixels.reshape(-1, c), plan)
    return atlas


def _fixup_values(flat_src: NDArray, plan: AtlasPlan, sel: NDArray | None = None) -> NDArray:
    """The fix-up texels' values ``(k, C)`` (rows ``sel`` of the plan only, if given):
    each the weighted sum of its taps, tap by tap in order (``((v₀w₀ + v₁w₁) + v₂w₂) +
    …``), the taps' pixels gathered by ``np.take`` along the rows (3x faster than
    fancy indexing of the (n, C) image: 12k taps 0.20 -> 0.07 ms, measured)."""
    src = plan.fix_src if sel is None else plan.fix_src[sel]
    safe = np.maximum(src, 0)
    if plan.gather_only:
        return np.take(flat_src, safe[:, 0], axis=0)
    w = plan.fix_w if sel is None else plan.fix_w[sel]
    vals = np.take(flat_src, safe[:, 0], axis=0)
    vals *= w[:, :1]
    for k in range(1, src.shape[1]):
        tap = np.take(flat_src, safe[:, k], axis=0)
        tap *= w[:, k : k + 1]
        vals += tap
    return vals


def remap(atlas: NDArray[np.float32], xy: NDArray[np.float32], interpolation: int) -> NDArray:
    """``cv2.remap`` of ``atlas (Ha, Wa, C)`` at atlas coordinates ``xy (h, w, 2)``.

    Out-of-atlas coordinates read 0 (``BORDER_CONSTANT``).  Any channel count (groups
    of ≤ 4 channels) and any map height (chunked to OpenCV's size limit).
    Returns ``(h, w, C)`` float32.
    """
    import cv2

    h, w = xy.shape[:2]
    c = atlas.shape[-1]
    if max(atlas.shape[:2]) >= _CV_MAX:
        raise ValueError(f"atlas {atlas.shape[:2]} too large for cv2.remap (< {_CV_MAX})")
    xy = np.ascontiguousarray(xy, dtype=np.float32)
    if c <= 4 and h < _CV_MAX and w < _CV_MAX and atlas.flags.c_contiguous:
        src = atlas[..., 0] if c == 1 else atlas
        res = cv2.remap(src, xy, None, interpolation, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        return res.reshape(h, w, c)
    out = np.empty((h, w, c), dtype=np.float32)
    for r0 in range(0, h, _CHUNK_H):
        m = xy[r0 : r0 + _CHUNK_H]
        for c0 in range(0, c, 4):
            cc = min(4, c - c0)
            src = atlas[..., c0 : c0 + cc]
            if cc == 1:
                src = src[..., 0]
            src = np.ascontiguousarray(src)
            res = cv2.remap(
                src, m, None, interpolation, borderMode=cv2.BORDER_CONSTANT, borderValue=0
            )
            out[r0 : r0 + m.shape[0], :, c0 : c0 + cc] = res.reshape(m.shape[0], w, cc)
    return out


def remap_points(atlas: NDArray[np.float32], xy: NDArray, interpolation: int) -> NDArray:
    """:func:`remap` for coordinates of any shape ``(..., 2)`` → ``(..., C)``."""
    lead = xy.shape[:-1]
    flat = np.asarray(xy, dtype=np.float32).reshape(-1, 2)
    n = flat.shape[0]
    if n == 0:
        return np.zeros(lead + (atlas.shape[-1],), dtype=np.float32)
    w = min(_CHUNK_W, n)
    rows = -(-n // w)
    grid = np.full((rows * w, 2), -10.0, dtype=np.float32)
    grid[:n] = flat
    res = remap(atlas, grid.reshape(rows, w, 2), interpolation)
    return res.reshape(rows * w, -1)[:n].reshape(lead + (atlas.shape[-1],))


#: bytes of one band of a :class:`BandedAtlas` (a few MiB: cache-friendly, and small
#: next to the images it stands in for)
_BAND_BYTES = 16 * 2**20
#: atlas rows a band carries beyond its own on each side: every tap of a bicubic
#: (−1 … +2) or bilinear footprint of a point in the band, after OpenCV's rounding of
#: coordinates to 1/32 texel
_BAND_MARGIN = 3
#: bands a :class:`BandedAtlas` keeps for the next lookup (4 × 16 MiB)
_BAND_CACHE = 4
#: OpenCV interpolation → how far (texels) a point must lie inside an image, below and
#: above, for every tap of its footprint to be in it: nearest and bilinear read ⌊x⌋ …
#: ⌊x⌋ + 1, bicubic ⌊x⌋ − 1 … ⌊x⌋ + 2, Lanczos ⌊x⌋ − 3 … ⌊x⌋ + 4 of ``x`` rounded to
#: 1/32 texel (a quarter texel kept as margin)
_FOOTPRINT = {0: (0.0, 1.25), 1: (0.0, 1.25), 2: (1.25, 2.25), 4: (3.25, 4.25)}


def atlas_rows(
    pixels: NDArray[np.float32], proj: Projection, pad: int, r0: int, r1: int
) -> NDArray:
    """Rows ``r0 … r1 − 1`` of :func:`build_atlas` ``(r1 − r0, Wa, C)``, the same
    numbers, without building the other rows."""
    shape = tuple(pixels.shape[:-1])
    c = pixels.shape[-1]
    plan = atlas_plan(proj, shape, pad)
    wa = plan.atlas_shape[1]
    alloc = np.empty if plan.covered else np.zeros
    band = alloc((r1 - r0, wa, c), dtype=np.float32)
    for src_sl, dst_sl in plan.blocks:
        rows, cols = dst_sl
        lo, hi = max(rows.start, r0), min(rows.stop, r1)
        if lo < hi:
            band[lo - r0 : hi - r0, cols] = pixels[src_sl][lo - rows.start : hi - rows.start]
    if plan.fix_dst.size:
        sel = np.flatnonzero((plan.fix_dst >= r0 * wa) & (plan.fix_dst < r1 * wa))
        if sel.size:
            vals = _fixup_values(pixels.reshape(-1, c), plan, sel)
            band.reshape(-1, c)[plan.fix_dst[sel] - r0 * wa] = vals
    return band


def _footprint_inside(flat: NDArray, block: tuple, margin: tuple[float, float]) -> NDArray:
    """Whether each point of ``flat (n, 2)`` (atlas x, y) has its whole footprint inside
    ``block`` ``(view, row0, row1, col0, col1)``, ``margin`` from :data:`_FOOTPRINT`."""
    _, r0, r1, c0, c1 = block
    lo, hi = margin
    x, y = flat[:, 0], flat[:, 1]
    return (x >= c0 + lo) & (x <= c1 - hi) & (y >= r0 + lo) & (y <= r1 - hi)


@dataclass(frozen=True)
class BandedAtlas:
    """An atlas never built whole: :func:`remap_points` groups the points by atlas row
    band and reads each from that band alone (:func:`atlas_rows`, a few MiB), so a
    one-shot lookup into a large image holds no padded copy of it.  The results are
    those of the whole atlas: a point's coordinates shift by a whole number of rows
    (exact in float32), and its footprint lies inside its band."""

    pixels: NDArray[np.float32]
    projection: Projection
    pad: int
    #: the bands built so far, most recent last (at most :data:`_BAND_CACHE` of them:
    #: the terms of one level read the same rows again)
    _bands: dict = field(default_factory=dict, compare=False, repr=False)
    #: the atlas blocks read straight from the pixels (:meth:`_direct_blocks`), once
    _direct: list = field(default_factory=list, compare=False, repr=False)
    #: held while the bands are looked up or built (lookups may run on several threads)
    _lock: threading.Lock = field(default_factory=threading.Lock, compare=False, repr=False)

    def _direct_blocks(self) -> list[tuple[NDArray, int, int, int, int]]:
        """The atlas blocks (:meth:`~envmap.projections.Projection.atlas_blocks`) whose
        atlas texels are the pixels verbatim — a C-contiguous 2-D view of the pixels, no
        fix-up inside — as ``(view, row0, row1, col0, col1)`` in atlas texels: a point
        whose whole footprint lies inside one is read from the view itself, its
        coordinates shifted by whole texels (exact), which gives the atlas's numbers
        without building any of it (the lat-long's image, the cube's faces)."""
        with self._lock:
            if not self._direct:
                self._direct.append(self._verbatim_blocks())
            return self._direct[0]

    def _verbatim_blocks(self) -> list[tuple[NDArray, int, int, int, int]]:
        plan = atlas_plan(self.projection, tuple(self.pixels.shape[:-1]), self.pad)
        wa = plan.atlas_shape[1]
        fr, fc = np.divmod(plan.fix_dst, wa)
        out = []
        for src_sl, (rows, cols) in plan.blocks:
            view = self.pixels[src_sl]
            if view.ndim != 3 or not view.flags.c_contiguous:
                continue
            r0, r1, c0, c1 = rows.start, rows.stop, cols.start, cols.stop
            if view.shape[:2] != (r1 - r0, c1 - c0):
                continue
            if np.any((fr >= r0) & (fr < r1) & (fc >= c0) & (fc < c1)):
                continue  # (the disks fix texels inside their image)
            out.append((view, r0, r1, c0, c1))
        return out

    def _band(self, r0: int, r1: int) -> NDArray:
        with self._lock:
            band = self._bands.pop((r0, r1), None)
            if band is None:
                band = atlas_rows(self.pixels, self.projection, self.pad, r0, r1)
            self._bands[(r0, r1)] = band
            while len(self._bands) > _BAND_CACHE:
                self._bands.pop(next(iter(self._bands)))
            return band

    @property
    def shape(self) -> tuple[int, int, int]:
        plan = atlas_plan(self.projection, tuple(self.pixels.shape[:-1]), self.pad)
        return plan.atlas_shape + (self.pixels.shape[-1],)

    def weighted_lookup(self, xy: NDArray, wt: NDArray, interpolation: int) -> NDArray | None:
        """:meth:`lookup` at the points of ``xy (n, 2)`` with weight (``wt (n,)`` ≠ 0),
        0 at the others, ``(n, C)`` — when the atlas has one verbatim block (a lat-long,
        an octahedral map): every point is read from the pixels at once (no gather of
        the weighted ones, no scatter back), and those whose footprint leaves the block
        again from the bands.  None for other atlases (read with :meth:`lookup`)."""
        margin = _FOOTPRINT.get(interpolation)
        blocks = self._direct_blocks() if margin is not None else []
        if len(blocks) != 1:
            return None
        view, r0, _, c0, _ = blocks[0]
        flat = np.asarray(xy, dtype=np.float32).reshape(-1, 2)
        res = remap_points(view, flat - np.array([c0, r0], dtype=np.float32), interpolation)
        inside = _footprint_inside(flat, blocks[0], margin)
        fix = np.flatnonzero(~inside & (np.asarray(wt).reshape(-1) != 0))
        if fix.size:  # (the weightless points lie outside the atlas: 0 either way)
            res[fix] = self.lookup(flat[fix], interpolation)
        return res

    def lookup(self, xy: NDArray, interpolation: int) -> NDArray:
        ha, wa, c = self.shape
        flat = np.asarray(xy, dtype=np.float32).reshape(-1, 2)
        out = np.zeros((flat.shape[0], c), dtype=np.float32)
        todo = None  # the points left for the bands (None: all)
        margin = _FOOTPRINT.get(interpolation)
        if margin is not None:  # points inside a verbatim block: from the pixels
            todo = np.ones(flat.shape[0], dtype=bool)
            for block in self._direct_blocks():
                view, r0, _, c0, _ = block
                inside = _footprint_inside(flat, block, margin)
                idx = np.flatnonzero(inside)
                if idx.size == 0:
                    continue
                shift = np.array([c0, r0], dtype=np.float32)  # (whole texels: exact)
                if idx.size == flat.shape[0]:  # (every point: no gather, no scatter)
                    res = remap_points(view, flat - shift, interpolation)
                    return res.reshape(np.shape(xy)[:-1] + (c,))
                pts = flat[idx]
                pts -= shift
                out[idx] = remap_points(view, pts, interpolation).reshape(-1, c)
                todo[idx] = False
            todo = np.flatnonzero(todo)
            if todo.size == 0:
                return out.reshape(np.shape(xy)[:-1] + (c,))
        part = flat if todo is None else flat[todo]
        rows = max(8, _BAND_BYTES // max(1, wa * c * 4))
        nb = -(-ha // rows)
        y = np.nan_to_num(part[:, 1], nan=-10.0, posinf=ha, neginf=-10.0)
        key = np.clip(np.floor(y / rows), 0, nb - 1).astype(np.uint16)  # (radix sort)
        order = np.argsort(key, kind="stable")
        cuts = np.searchsorted(key[order], np.arange(nb + 1))
        if todo is not None:
            order = todo[order]  # (indices of the points themselves)
        for b in range(nb):
            sel = order[cuts[b] : cuts[b + 1]]
            if sel.size == 0:
                continue  # rows no point reads are never built
            r0 = max(0, b * rows - _BAND_MARGIN)
            r1 = min(ha, (b + 1) * rows + _BAND_MARGIN)
            band = self._band(r0, r1)
            pts = flat[sel]
            pts[:, 1] -= np.float32(r0)
            out[sel] = remap_points(band, pts, interpolation).reshape(-1, c)
        return out.reshape(np.shape(xy)[:-1] + (c,))
