"""Brute-force Phong prefiltering: the direct discrete integral (docs/conventions.md §4.1).

``P_n(R) ≈ (n+1)/(2π) Σ_i Ω_i L_i max(R·d_i, 0)^n`` over every valid source texel, at
each target texel centre R (point samples of the filtered function, as cmft does).  The
reference implementation: exact up to the source grid's quadrature, O(T·S) work.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .. import projections
from ..envmap import EnvMap, _wrap_owned
from ..errors import UsageError
from ..projections.base import Projection

#: default bound on the working memory of one block (bytes)
DEFAULT_CHUNK_BYTES = 256 * 2**20
#: ``auto`` normalisation switches to the discrete kernel when the analytic kernel sum
#: ``(n+1)/(2π) Σ Ω_i K_i`` deviates from 1 by more than this anywhere on the target
DEFAULT_KERNEL_TOL = 1e-2
#: float64 matrices alive at once per block (dot products, weights, scratch)
_MATRICES_PER_BLOCK = 3

NORMALIZATIONS = ("auto", "analytic", "discrete")


def _source(em: EnvMap) -> tuple[NDArray, NDArray, NDArray]:
    """Valid source texels: directions ``(S, 3)``, Ω ``(S,)``, radiance ``(S, C)`` (f64)."""
    omega = em.solid_angle.reshape(-1)
    keep = em.valid.reshape(-1) & (omega > 0)
    d = em.directions(np.float64).reshape(-1, 3)[keep]
    px = em.pixels.reshape(-1, em.channels)[keep].astype(np.float64)
    px = np.nan_to_num(px, nan=0.0, posinf=0.0, neginf=0.0)
    return np.ascontiguousarray(d), omega[keep], px


def _block_rows(n_src: int, chunk_bytes: int) -> int:
    return max(1, int(chunk_bytes) // (8 * _MATRICES_PER_BLOCK * max(n_src, 1)))


def _sums(
    ds: NDArray, omega: NDArray, src_px: NDArray, dt: NDArray, n: float, chunk: int
) -> tuple[NDArray, NDArray, NDArray]:
    """Per target direction: ``Σ Ω K̃ L`` ``(T, C)``, ``Σ Ω K̃`` and ``log max K``, with
    ``K̃ = K / max_row K`` (so nothing over- or underflows)."""
    n_t, ch = dt.shape[0], src_px.shape[1]
    num = np.zeros((n_t, ch))
    wsum = np.zeros(n_t)
    logmax = np.zeros(n_t)
    rows = _block_rows(ds.shape[0], chunk)
    for lo in range(0, n_t, rows):
        hi = min(lo + rows, n_t)
        c = dt[lo:hi] @ ds.T  # (B, S) cosines
        np.clip(c, -1.0, 1.0, out=c)
        pos = c > 0.0
        if n == 0.0:
            k = pos.astype(np.float64)
            lm = np.zeros(hi - lo)
        else:
            np.maximum(c, 1e-300, out=c)
            np.log(c, out=c)  # ≤ 0
            lm = c.max(axis=1)  # every row has some c > 0 (the sphere is covered)
            c -= lm[:, None]
            c *= n
            k = np.exp(c, out=c)  # relative weights in (0, 1], max 1 per row
            k *= pos
            lm = n * lm
        k *= omega
        num[lo:hi] = k @ src_px
        wsum[lo:hi] = k.sum(axis=1)
        logmax[lo:hi] = lm
        del c, k, pos
    return num, wsum, logmax


def prefilter_brute_at(
    em: EnvMap,
    lobe_exponent: float,
    dirs: NDArray,
    *,
    normalization: str = "analytic",
    chunk: int = DEFAULT_CHUNK_BYTES,
) -> NDArray[np.float64]:
    """The brute-force ``P_n`` (§4.1) at arbitrary unit directions ``dirs (T, 3)`` →
    ``(T, C)`` float64 — the reference for spot checks of large maps, where the full
    ``O(T·S)`` integral is too slow.  ``normalization`` is ``analytic`` or
    ``discrete`` (no ``auto``: that rule needs the whole target map)."""
    if normalization not in ("analytic", "discrete"):
        raise UsageError(f"normalization must be analytic or discrete, got {normalization!r}")
    n = float(lobe_exponent)
    if not math.isfinite(n) or n < 0:
        raise UsageError(f"the Phong exponent must be finite and ≥ 0, got {n}")
    d = np.asarray(dirs, dtype=np.float64).reshape(-1, 3)
    ds, omega, src_px = _source(em)
    num, wsum, logmax = _sums(ds, omega, src_px, d, n, chunk)
    if normalization == "analytic":
        return num * ((n + 1.0) / (2.0 * math.pi) * np.exp(logmax))[:, None]
    return num / np.where(wsum > 0, wsum, 1.0)[:, None]


def prefilter_brute(
    em: EnvMap,
    lobe_exponent: float,
    to: str | Projection | None = None,
    size: int | None = None,
    *,
    chunk: int = DEFAULT_CHUNK_BYTES,
    normalization: str = "auto",
    kernel_tol: float = DEFAULT_KERNEL_TOL,
) -> EnvMap:
    """Prefilter ``em`` with the normalised Phong lobe of exponent ``n`` (§4.1).

    Parameters
    ----------
    em : EnvMap
        Source radiance (any projection; invalid texels and non-finite values ignored).
    lobe_exponent : float
        Phong exponent, ``n ≥ 0`` (``0``: the hemisphere average ``(1/2π) ∫ L dω``;
        any large value, e.g. ``1e5``, is safe: powers are taken as ``exp(n·log c)``
        relative to each row's largest weight, so nothing overflows or underflows to a
        zero sum).
    to : str or Projection, optional
        Target projection (default: the source's).
    size : int, optional
        Target size as in :func:`envmap.convert` (default: the source's).
    chunk : int
        Memory bound in bytes for one block of target texels; each block holds
        ``3 × rows × S`` float64 values (S = valid source texels).
    normalization : {'auto', 'analytic', 'discrete'}
        ``analytic`` multiplies by ``(n+1)/(2π)`` (§4.1 reference); ``discrete`` divides
        by ``Σ Ω_i K_i`` (cmft style, exact for constant maps); ``auto`` uses the
        analytic factor unless the analytic kernel sum ``(n+1)/(2π) Σ Ω_i K_i``
        deviates from 1 by more than ``kernel_tol`` at some target texel (a lobe too
        narrow for the source grid, HWHM ≲ 1–2 texels, or a too-coarse grid for
        ``n = 0``'s hard edge), then the discrete kernel everywhere on that map, so a
        lobe narrower than a texel converges to the nearest-texel lookup instead of
        black.  The choice is recorded in the provenance.
    kernel_tol : float
        Threshold of ``auto``.

    Returns
    -------
    EnvMap
        ``P_n`` at the target texel centres, float32 (accumulated in float64); invalid
        target texels are 0.  Metadata carried over with a provenance entry.

    Notes
    -----
    Cost O(T·S·C): fine for faces up to ~64–128 texels; no cut-off pruning is done (the
    dense ``dirs_t @ dirs_s.T`` block is BLAS-bound; the lobe's ε cut-off of §3.4 is
    therefore exactly 0, nothing is skipped).
    """
    if not isinstance(em, EnvMap):
        raise UsageError(f"prefilter_brute needs an EnvMap, got {type(em).__name__}")
    n = float(lobe_exponent)
    if not math.isfinite(n) or n < 0:
        raise UsageError(f"the Phong exponent must be finite and ≥ 0, got {n}")
    if normalization not in NORMALIZATIONS:
        raise UsageError(f"normalization must be one of {NORMALIZATIONS}, got {normalization!r}")
    dst = em.projection if to is None else projections.get(to)
    size = em.size if size is None else int(size)
    dst_shape = dst.check_shape(dst.shape(size))

    ds, omega, src_px = _source(em)
    dt_all = dst.texel_dirs(dst_shape, np.float64)[0].reshape(-1, 3)
    tvalid = dst.valid_mask(dst_shape).reshape(-1)
    dt = dt_all[tvalid]
    n_t, ch = dt.shape[0], em.channels
    num, wsum, logmax = _sums(ds, omega, src_px, dt, n, chunk)

    norm = (n + 1.0) / (2.0 * math.pi)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        ksum = norm * np.exp(logmax) * wsum  # analytic kernel sum, ideally 1
        dev = float(np.max(np.abs(ksum - 1.0))) if n_t else 0.0
        mode = normalization
        if mode == "auto":
            mode = "analytic" if dev <= kernel_tol else "discrete"
        if mode == "analytic":
            out_v = num * (norm * np.exp(logmax))[:, None]
        else:
            out_v = num / np.where(wsum > 0, wsum, 1.0)[:, None]
    out = np.zeros((dt_all.shape[0], ch), dtype=np.float32)
    out[tvalid] = out_v
    step = (
        f"prefilter brute phong n={n:g} {em.projection.name}{list(em.shape)} → "
        f"{dst.name}{list(dst_shape)} normalization={mode} (max |ΣΩK−1| = {dev:.3g})"
    )
    md = dict(em.meta)
    md["provenance"] = tuple(md.get("provenance", ())) + (step,)
    return _wrap_owned(out.reshape(dst_shape + (ch,)), dst, md)


def kernel_sum_deviation(em: EnvMap, lobe_exponent: float, to=None, size=None) -> float:
    """``max |(n+1)/(2π) Σ Ω_i K_i − 1|`` over the target texels (a constant-1 map
    prefiltered analytically): the analytic kernel's quadrature error on ``em``'s grid."""
    one = em.with_pixels(np.ones(em.shape + (1,), np.float32) * em.valid[..., None])
    p = prefilter_brute(one, lobe_exponent, to, size, normalization="analytic")
    v = p.valid
    return float(np.max(np.abs(p.pixels[..., 0][v].astype(np.float64) - 1.0)))
