"""Solid-angle weighted mip pyramids of environment maps (any projection)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..errors import UsageError
from ..projections.base import Projection
from .maps import _run


def downsample2(
    pixels: NDArray[np.float32], projection: Projection, solid_angle: NDArray | None = None
) -> NDArray[np.float32] | None:
    """Halve the last two image axes of ``pixels`` (in ``projection``) with a 2×2 box
    weighted by ``Ω · valid`` (``solid_angle``: ``Ω`` of the texels of ``pixels``, else
    :meth:`~envmap.projections.base.Projection.texel_solid_angle`).

    Each coarse texel is the solid-angle weighted mean of the four texels it covers
    (all projections' texel grids nest this way).  Returns ``None`` when the shape
    cannot be halved (odd sides, or the projection rejects the half shape).
    """
    shape = pixels.shape[:-1]
    h, w = shape[-2:]
    if h % 2 or w % 2 or h < 2 or w < 2:
        return None
    half = shape[:-2] + (h // 2, w // 2)
    try:
        projection.check_shape(half)
    except UsageError:
        return None
    wgt = projection.texel_solid_angle(shape) if solid_angle is None else solid_angle
    if projection.has_invalid_texels:  # (× an all-true mask is the same numbers)
        wgt = wgt * projection.valid_mask(shape)
    lead = shape[:-2]
    c = pixels.shape[-1]
    p4 = pixels.reshape(lead + (h // 2, 2, w // 2, 2, c))
    wr = wgt.reshape(lead + (h // 2, 2, w // 2, 2))
    out = np.empty(lead + (h // 2, w // 2, c), dtype=np.float32)
    # in bands of coarse rows (float64 temporaries of one band, not of the image); each
    # coarse texel's sums are the same numbers as over the whole image at once.  The
    # four taps are added one at a time (strided views, float64 products): a reduction
    # over the two interleaved axes ran element by element, ~3× slower
    band = max(1, _BAND_ELEMS // max(1, int(np.prod(lead, dtype=np.int64)) * w * 2 * c))

    def one_band(r0: int) -> None:
        sl = (Ellipsis, slice(r0, r0 + band))
        taps = [(i, j) for i in (0, 1) for j in (0, 1)]
        ws = [wr[sl + (i, slice(None), j)] for i, j in taps]
        den = ws[0].astype(np.float64)
        for wij in ws[1:]:
            den = den + wij
        ok = den > 0
        # channel by channel: each pass runs along a row of coarse texels (a loop over
        # the 3 interleaved channels ran 3 elements at a time, ~3× slower); per texel
        # the same products, sums, quotient and rounding as one pass over all of them
        for ch in range(c):
            num = None
            for (i, j), wij in zip(taps, ws, strict=True):
                term = p4[sl + (i, slice(None), j, ch)] * wij
                if num is None:
                    num = term
                else:
                    num += term
            with np.errstate(invalid="ignore", divide="ignore"):
                out[..., r0 : r0 + band, :, ch] = np.where(ok, num / den, 0.0)

    # the bands write apart: on the map pool when the image is large (the same numbers)
    _run(one_band, list(range(0, h // 2, band)), int(np.prod(shape, dtype=np.int64)))
    return out


#: float64 elements of one band's temporaries in :func:`downsample2`
_BAND_ELEMS = 1 << 20


def mip_pyramid(
    pixels: NDArray[np.float32], projection: Projection, levels: int
) -> list[NDArray[np.float32]]:
    """Level 0 (``pixels``) and up to ``levels − 1`` successive halvings.

    Where the texel solid angles have no closed form (the angular map's are a
    quadrature, 0.19 s at 1024²), each coarser level's are the 2×2 sums of the finer
    level's — the same integrals over the same areas, within 1.3e-13 relative of the
    quadrature at n = 16 … 1024 (measured) — instead of a new quadrature per level."""
    out = [pixels]
    om = None
    while len(out) < levels:
        if not projection.closed_form_solid_angle and om is None:
            om = np.asarray(projection.texel_solid_angle(out[-1].shape[:-1]), dtype=np.float64)
        nxt = downsample2(out[-1], projection, om)
        if nxt is None:
            break
        out.append(nxt)
        if om is not None:  # Ω of the coarse texels: sums of their four children's
            lead, (h, w) = om.shape[:-2], om.shape[-2:]
            om = om.reshape(lead + (h // 2, 2, w // 2, 2)).sum(axis=(-3, -1))
    return out
