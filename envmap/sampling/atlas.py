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
from dataclasses import dataclass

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
    # inside the image too, so counts of the two would overlap)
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
        flat_src = pixels.reshape(-1, c)
        safe = np.maximum(plan.fix_src, 0)
        if plan.gather_only:
            vals = flat_src[safe[:, 0]]
        else:
            vals = flat_src[safe[:, 0]] * plan.fix_w[:, :1]
            for k in range(1, plan.fix_src.shape[1]):
                vals += flat_src[safe[:, k]] * plan.fix_w[:, k : k + 1]
        atlas.reshape(-1, c)[plan.fix_dst] = vals
    return atlas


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
