"""Phong prefiltering by filtered importance sampling (docs/conventions.md §3.5, §4.1).

Colbert & Křivánek's estimator of ``P_n(R) = (n+1)/(2π) ∫ L(ω) max(R·ω, 0)^n dω`` at each
target texel centre R: ``N_s`` directions ``ω_k`` distributed ∝ ``cos^n`` about R (pdf
``p = (n+1)/(2π) cos^n θ``), each read from the source's solid-angle weighted mip
pyramid at

    ``Ω_s = 1/(N_s p(ω_k))``,  ``Ω_p`` = base-level texel solid angle at ``ω_k``,
    ``lod_k = max(½ log2(Ω_s/Ω_p) + 1, 0)``  (clamped to the pyramid's last level),

with trilinear lookups (seam-aware bilinear on the two bracketing levels, blended by the
fractional lod).  Because the lobe is normalised and sampled exactly by its own pdf, the
weight ``K/p`` is 1 and the estimator is the plain mean of the filtered lookups (a
constant map stays constant).

The sample set is a deterministic Hammersley set in ``(cos θ = u₁^{1/(n+1)}, φ = 2π u₂)``,
optionally Cranley–Patterson shifted by ``seed``, and the *same* set is rotated into an
orthonormal frame about every R.  The lobe is the Phong lobe about R, so the result is
view-independent (no ``n = v = R`` assumption is needed: it is exact for Phong).

Cost: ``texels × samples`` directions, each ≤ 2 bilinear lookups (``≈ 2 T·N_s``), plus
one pyramid build — independent of the source resolution, unlike
:func:`~envmap.prefilter.prefilter_brute`'s ``O(T·S)``.  Work is done in chunks of target
texels so memory stays bounded.  The result is biased (the mip filter is a box
footprint, not the lobe) and noisy/aliased for few samples; it converges toward the
brute-force reference as ``samples`` grows.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .. import projections
from ..envmap import EnvMap, _wrap_owned
from ..errors import UsageError
from ..projections.base import Projection
from ..sampling import sample as _sample
from ..sampling.mip import mip_pyramid

#: directions processed at once (texels × samples per chunk)
DEFAULT_CHUNK_DIRS = 1 << 18


def _radical_inverse2(i: NDArray[np.int64]) -> NDArray[np.float64]:
    """Van der Corput radical inverse in base 2 (32 bits)."""
    b = i.astype(np.uint64) & np.uint64(0xFFFFFFFF)
    b = ((b << np.uint64(16)) | (b >> np.uint64(16))) & np.uint64(0xFFFFFFFF)
    b = ((b & np.uint64(0x55555555)) << np.uint64(1)) | (
        (b & np.uint64(0xAAAAAAAA)) >> np.uint64(1)
    )
    b = ((b & np.uint64(0x33333333)) << np.uint64(2)) | (
        (b & np.uint64(0xCCCCCCCC)) >> np.uint64(2)
    )
    b = ((b & np.uint64(0x0F0F0F0F)) << np.uint64(4)) | (
        (b & np.uint64(0xF0F0F0F0)) >> np.uint64(4)
    )
    b = ((b & np.uint64(0x00FF00FF)) << np.uint64(8)) | (
        (b & np.uint64(0xFF00FF00)) >> np.uint64(8)
    )
    return b.astype(np.float64) / 2.0**32


def hammersley(samples: int, seed: int | None = 0) -> tuple[NDArray, NDArray]:
    """Hammersley points ``u₁ = (i + ½)/N_s``, ``u₂ = radical_inverse₂(i)``, optionally
    Cranley–Patterson shifted by ``default_rng(seed)`` (mod 1); ``u₁`` kept ≥ 1e-12."""
    i = np.arange(samples, dtype=np.int64)
    u1 = (i + 0.5) / samples
    u2 = _radical_inverse2(i)
    if seed is not None:
        shift = np.random.default_rng(seed).random(2)
        u1 = np.mod(u1 + shift[0], 1.0)
        u2 = np.mod(u2 + shift[1], 1.0)
    return np.clip(u1, 1e-12, 1.0), u2


def phong_sample_set(
    n: float, samples: int, seed: int | None = 0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Local lobe samples about +z: directions ``(N_s, 3)`` and their pdf ``(N_s,)``.

    Hammersley points ``u₁ = (i + ½)/N_s``, ``u₂ = radical_inverse₂(i)``; with ``seed``
    not ``None`` both are Cranley–Patterson shifted by ``default_rng(seed)`` (mod 1).
    ``cos θ = u₁^{1/(n+1)}``, ``φ = 2π u₂``; pdf ``(n+1)/(2π) cos^n θ`` per steradian.
    """
    u1, u2 = hammersley(samples, seed)  # u₁ = 0 would be the horizon (pdf 0 for n > 0)
    # cos θ = u₁^{1/(n+1)} via exp/log so huge n stays finite
    ct = np.exp(np.log(u1) / (n + 1.0))
    st = np.sqrt(np.maximum(0.0, 1.0 - ct * ct))
    phi = 2.0 * math.pi * u2
    local = np.stack([st * np.cos(phi), st * np.sin(phi), ct], axis=-1)
    with np.errstate(divide="ignore"):
        pdf = (n + 1.0) / (2.0 * math.pi) * np.exp(n * np.log(ct))
    return local, pdf


def _frames(r: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Branchless orthonormal tangents ``(t, b)`` about unit normals ``r (B, 3)``
    (Duff et al. 2017)."""
    x, y, z = r[:, 0], r[:, 1], r[:, 2]
    s = np.where(z >= 0.0, 1.0, -1.0)
    a = -1.0 / (s + z)
    b = x * y * a
    t = np.stack([1.0 + s * x * x * a, s * b, -s * x], axis=-1)
    bb = np.stack([b, s + y * y * a, -y], axis=-1)
    return t, bb


def _texel_solid_angle_at(proj: Projection, shape: tuple[int, ...], d: NDArray) -> NDArray:
    """Base-level source texel solid angle at directions ``d`` (density based)."""
    gh, gw = proj.uv_grid_shape(shape)
    with np.errstate(invalid="ignore"):
        om = proj.uv_density(proj.dir_to_uv(d)).astype(np.float64) / (gh * gw)
    return np.where(np.isfinite(om) & (om > 0), om, np.inf)


def fis_filter(
    em: EnvMap,
    dst: Projection,
    size: int,
    local: NDArray,
    pdf: NDArray,
    weights: NDArray | None = None,
    chunk: int = DEFAULT_CHUNK_DIRS,
) -> tuple[NDArray[np.float32], tuple[int, ...], float, int]:
    """The filtered-importance-sampling core: at every target texel centre R, the
    sample set ``local (N_s, 3)`` (about +z, rotated into R's frame) is read from the
    source's mip pyramid at the Colbert–Křivánek lod of its ``pdf`` and averaged with
    ``weights`` (``Σ w_k L_k / Σ w_k``; ``None``: the plain mean).

    Returns ``(pixels dst_shape + (C,) float32, dst_shape, mean lod, top mip level)``.
    """
    samples = local.shape[0]
    dst_shape = dst.check_shape(dst.shape(size))
    src = em.projection
    px = em.pixels
    if not np.all(np.isfinite(px)):
        px = np.nan_to_num(px, nan=0.0, posinf=0.0, neginf=0.0)
    px = px * em.valid[..., None]
    pyr = mip_pyramid(np.asarray(px, np.float32), src, 64)
    levels = [EnvMap(p, src) for p in pyr]
    top = len(levels) - 1
    with np.errstate(divide="ignore"):
        omega_s = 1.0 / (samples * pdf)  # (N_s,)
    wn = (
        np.full(samples, 1.0 / samples)
        if weights is None
        else np.asarray(weights, np.float64) / np.sum(weights)
    )

    dt_all, tvalid = dst.texel_dirs(dst_shape, np.float64)
    dt_all = dt_all.reshape(-1, 3)
    tvalid = tvalid.reshape(-1)
    dt = dt_all[tvalid]
    n_t, ch = dt.shape[0], em.channels
    out_v = np.zeros((n_t, ch), np.float64)
    rows = max(1, int(chunk) // samples)
    lod_sum = 0.0
    for lo in range(0, n_t, rows):
        hi = min(lo + rows, n_t)
        r = dt[lo:hi]
        t, b = _frames(r)
        w = (
            local[None, :, 0:1] * t[:, None, :]
            + local[None, :, 1:2] * b[:, None, :]
            + local[None, :, 2:3] * r[:, None, :]
        ).reshape(-1, 3)  # (B·N_s, 3)
        om_p = _texel_solid_angle_at(src, em.shape, w)
        os_ = np.broadcast_to(omega_s[None, :], (hi - lo, samples)).reshape(-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            lod = 0.5 * np.log2(os_ / om_p) + 1.0
        lod = np.clip(np.nan_to_num(lod, nan=0.0, posinf=top, neginf=0.0), 0.0, top)
        lod_sum += float(lod.sum())
        l0 = np.minimum(np.floor(lod).astype(np.int64), top)
        f = lod - l0
        val = np.zeros((w.shape[0], ch), np.float64)
        for k in range(top + 1):
            # hat weight of level k: (1 − f) from below, f from above
            wk = np.where(l0 == k, 1.0 - f, 0.0) + np.where(l0 + 1 == k, f, 0.0)
            sel = np.nonzero(wk > 0.0)[0]
            if sel.size == 0:
                continue
            v = _sample(levels[k], w[sel]).astype(np.float64)
            val[sel] += wk[sel, None] * v
        out_v[lo:hi] = np.einsum("bsc,s->bc", val.reshape(hi - lo, samples, ch), wn)

    out = np.zeros((dt_all.shape[0], ch), np.float32)
    out[tvalid] = out_v
    mean_lod = lod_sum / max(n_t * samples, 1)
    return out.reshape(tuple(dst_shape) + (ch,)), tuple(dst_shape), mean_lod, top


def prefilter_fis(
    em: EnvMap,
    lobe_exponent: float,
    to: str | Projection | None = None,
    size: int | None = None,
    *,
    samples: int = 64,
    seed: int | None = 0,
    chunk: int = DEFAULT_CHUNK_DIRS,
) -> EnvMap:
    """Prefilter ``em`` with the normalised Phong lobe of exponent ``n`` by filtered
    importance sampling (§3.5).

    Parameters
    ----------
    em : EnvMap
        Source radiance (any projection; non-finite values read as 0).
    lobe_exponent : float
        Phong exponent ``n ≥ 0``.
    to : str or Projection, optional
        Target projection (default: the source's).
    size : int, optional
        Target size (default: the source's).
    samples : int
        ``N_s``, lobe samples per target texel (≥ 1).
    seed : int or None
        Cranley–Patterson shift of the Hammersley set (``None``: unshifted).  The
        result is a deterministic function of ``seed``.
    chunk : int
        Upper bound on the directions (texels × samples) handled at once.

    Returns
    -------
    EnvMap
        ``P_n`` at the target texel centres, float32; invalid target texels are 0.

    Notes
    -----
    Cost ≈ ``T · N_s`` directions × ≤ 2 bilinear lookups each (trilinear mip reads), plus
    one mip-pyramid build of the source; view-independent (the Phong lobe about R).
    """
    if not isinstance(em, EnvMap):
        raise UsageError(f"prefilter_fis needs an EnvMap, got {type(em).__name__}")
    n = float(lobe_exponent)
    if not math.isfinite(n) or n < 0:
        raise UsageError(f"the Phong exponent must be finite and ≥ 0, got {n}")
    samples = int(samples)
    if samples < 1:
        raise UsageError(f"samples must be ≥ 1, got {samples}")
    dst = em.projection if to is None else projections.get(to)
    size = em.size if size is None else int(size)
    local, pdf = phong_sample_set(n, samples, seed)
    out, dst_shape, mean_lod, top = fis_filter(em, dst, size, local, pdf, None, chunk)
    src = em.projection
    step = (
        f"prefilter fis phong n={n:g} samples={samples} seed={seed} "
        f"{src.name}{list(em.shape)} → {dst.name}{list(dst_shape)} "
        f"(mip levels {top + 1}, mean lod {mean_lod:.3g})"
    )
    md = dict(em.meta)
    md["provenance"] = tuple(md.get("provenance", ())) + (step,)
    return _wrap_owned(out, dst, md)
