"""Exact cut-off Phong prefiltering from any projection, by tiles of target texels.

``P_n(R) = ((n+1)/2π) Σ_i Ω_i L_i max(R·d_i, 0)^n`` (docs/conventions.md §4.1, analytic
normalisation) summed over the source texels within ``θ_ε + r_tile`` of a tile of
neighbouring target texels (θ_ε = acos(ε^{1/n}), §3.4; ``r_tile`` the tile's angular
radius), found with one :class:`scipy.spatial.cKDTree` ball query per tile; the sum
itself is a dense ``(tile, gathered)`` kernel block times the ``(gathered, C)``
radiance block.  Every source texel inside the cut-off cone of every target is
included, so the result differs from :func:`~envmap.prefilter.prefilter_brute`
(analytic) only by the lobe mass beyond θ_ε, at most ``ε^{(n+1)/n}`` of the local
radiance — and it works on the input's own texels, so a lat-long input is not
resampled (a resampled copy's point sum is ``O((Δ/θ½)²)`` off, 1.8e-2 at n = 512 on a
512 × 256 probe).  Cost ``O(T · K)`` with ``K`` the source texels in a tile's cone;
memory one block at a time.  Used by ``levels="auto"`` chains for the levels whose lobe
is too narrow for a cube copy of the input (:mod:`envmap.prefilter.design`).
"""

from __future__ import annotations

import math
import os

import numpy as np

from .. import projections
from ..envmap import EnvMap, _wrap_owned
from ..errors import UsageError
from .lobes import phong_cutoff

DEFAULT_EPS = 1e-6
#: bound on the kernel block (tile texels × gathered source texels) evaluated at once
_BLOCK = 2_000_000
#: tiles gathering at least this many source texels are evaluated one at a time (one
#: BLAS product each); smaller ones in padded batches (Python overhead per tile)
_BIG_TILE = 512


def _one_blas_thread():
    """A context limiting BLAS to one thread (threadpoolctl), or nothing without it."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        from contextlib import nullcontext

        return nullcontext()
    return threadpool_limits(1, user_api="blas")


def _tiles(valid, tile: int):
    """Flat target indices grouped by ``tile × tile`` blocks of the image's last two
    axes (leading axes, e.g. cube faces, kept apart)."""
    shape = valid.shape
    h, w = shape[-2], shape[-1]
    lead = int(np.prod(shape[:-2])) if len(shape) > 2 else 1
    f, i, j = np.meshgrid(np.arange(lead), np.arange(h), np.arange(w), indexing="ij")
    key = (f * ((h + tile - 1) // tile) + i // tile) * ((w + tile - 1) // tile) + j // tile
    key = key.reshape(-1)
    idx = np.flatnonzero(valid.reshape(-1))
    order = idx[np.argsort(key[idx], kind="stable")]
    ks = key[order]
    cuts = np.flatnonzero(np.diff(ks)) + 1
    return np.split(order, cuts)


def prefilter_tiled(
    em: EnvMap, lobe_exponent: float, to=None, size: int | None = None, *, eps: float = DEFAULT_EPS
) -> EnvMap:
    """``P_n`` of ``em`` (any projection) at the texel centres of ``to``/``size`` (module
    notes): the analytic-normalised discrete integral over ``em``'s own texels, cut off
    at the lobe's relative level ``eps``.  Returns float32, invalid target texels 0."""
    from scipy.spatial import cKDTree

    if not isinstance(em, EnvMap):
        raise UsageError(f"prefilter_tiled needs an EnvMap, got {type(em).__name__}")
    n = float(lobe_exponent)
    if not math.isfinite(n) or n <= 0:
        raise UsageError(f"the Phong exponent must be finite and > 0, got {n}")
    if not 0.0 < eps < 1.0:
        raise UsageError(f"eps must be in (0, 1), got {eps}")
    dst = em.projection if to is None else projections.get(to)
    size = em.size if size is None else int(size)
    shape = tuple(dst.check_shape(dst.shape(size)))
    om = (em.solid_angle * em.valid).reshape(-1)
    keep = om > 0
    ds = em.directions(np.float64).reshape(-1, 3)[keep]
    px = np.nan_to_num(em.pixels.reshape(-1, em.channels)[keep].astype(np.float64))
    wl = px * om[keep, None]
    dt, valid = dst.texel_dirs(shape, np.float64)
    dt = dt.reshape(-1, 3)
    theta = float(phong_cutoff(n, eps))
    # the largest target texel's angular size, sqrt(max Ω): 2/N for a cube, 2π/W for a
    # lat-long — any projection alike
    texel = math.sqrt(float(np.max(dst.texel_solid_angle(shape) * valid)))
    tile = int(min(16, max(3, theta / max(texel, 1e-9) / 2.0)))
    groups = _tiles(valid, tile)
    cent = np.stack([dt[g].mean(axis=0) for g in groups])
    cent /= np.maximum(np.linalg.norm(cent, axis=1, keepdims=True), 1e-300)
    low = [float(np.min(dt[g] @ c)) for g, c in zip(groups, cent, strict=True)]
    rad = np.arccos(np.clip(np.array(low), -1.0, 1.0))
    cone = np.minimum(theta + rad + 1e-9, math.pi)
    chord = 2.0 * np.sin(cone / 2.0) * (1.0 + 1e-12) + 1e-15
    tree = cKDTree(ds)
    hits = tree.query_ball_point(cent, chord, return_sorted=False)
    out = np.zeros((dt.shape[0], em.channels))
    norm = (n + 1.0) / (2.0 * math.pi)
    dt32, ds32 = dt.astype(np.float32), ds.astype(np.float32)
    # tiles padded to a common (targets, gathered) block and evaluated many at once:
    # padding rows read target 0 and are dropped; padding columns carry zero radiance
    sizes_t = np.array([len(g) for g in groups])
    sizes_s = np.array([len(j) for j in hits])
    order = np.argsort(sizes_s, kind="stable")
    wl_pad = np.concatenate([wl, np.zeros((1, wl.shape[1]))])
    ds_pad = np.concatenate([ds32, np.zeros((1, 3), np.float32)])
    pad_s = len(ds32)

    def run(chunk) -> None:
        bt, bs = int(sizes_t[chunk].max()), int(sizes_s[chunk].max())
        if bs == 0:
            return
        ti = np.zeros((len(chunk), bt), np.int64)
        tv = np.zeros((len(chunk), bt), bool)
        si = np.full((len(chunk), bs), pad_s, np.int64)
        for r, q in enumerate(chunk):
            ti[r, : sizes_t[q]], tv[r, : sizes_t[q]] = groups[q], True
            si[r, : sizes_s[q]] = hits[q]
        # float32 kernel: |Δ ln c| ≤ 6e-8 / c, so a weight is off by ≤ n·6e-8 relative
        # (1.2e-4 at n = 2048, inside an auto chain's filtering share); sums in float64
        c = np.matmul(dt32[ti], ds_pad[si].transpose(0, 2, 1))
        np.maximum(c, np.float32(1e-30), out=c)
        np.log(c, out=c)
        c *= np.float32(n)
        np.exp(c, out=c)
        val = np.matmul(c.astype(np.float64), wl_pad[si])
        out[ti[tv]] = norm * val[tv]

    def run_one(q) -> None:  # a large gathered set: one BLAS product per tile
        g, j = groups[q], np.asarray(hits[q])
        c = np.maximum(dt32[g] @ ds32[j].T, np.float32(1e-30))
        np.log(c, out=c)
        c *= np.float32(n)
        np.exp(c, out=c)
        out[g] = norm * (c.astype(np.float64) @ wl[j])

    big = sizes_s >= _BIG_TILE
    chunks, cur, load = [], [], 0
    for q in order[~big[order]]:
        cost = int(sizes_t[q]) * max(int(sizes_s[q]), 1)
        if cur and load + cost > _BLOCK:
            chunks.append(np.array(cur))
            cur, load = [], 0
        cur.append(q)
        load += cost
    if cur:
        chunks.append(np.array(cur))

    from concurrent.futures import ThreadPoolExecutor

    workers = max(1, min(len(os.sched_getaffinity(0)), 8))
    # one BLAS thread per worker: the products are small, and BLAS threads spinning
    # beside our own cost 6× the CPU time on a busy 2-core machine (measured)
    with _one_blas_thread(), ThreadPoolExecutor(workers) as pool:  # ufuncs release the GIL
        list(pool.map(run, chunks))
        list(pool.map(run_one, np.flatnonzero(big)))
    prov = tuple(em.meta.get("provenance", ())) + (
        f"prefilter tiled phong n={n:g} eps={eps:g} {em.projection.name}{list(em.shape)}"
        f" → {dst.name}{list(shape)} (tiles of {tile}², analytic normalisation)",
    )
    md = dict(em.meta)
    md["provenance"] = prov
    return _wrap_owned(out.astype(np.float32).reshape(shape + (em.channels,)), dst, md)
