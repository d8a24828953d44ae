"""GGX (Trowbridge–Reitz) prefiltering, split-sum style (Karis 2013; Filament ``cmgen``).

With the split-sum approximation and ``N = V = R`` (the lobe is centred on the
reflected direction and the view is the normal), the prefiltered radiance is
Karis' importance-sampled estimator ``Σ_k L(l_k)(n·l_k) / Σ_k (n·l_k)`` with half
vectors drawn from ``D(h)(n·h)`` and ``l = 2(n·h)h − n``; the pdf of ``l`` is
``D(h)(n·h)/(4 v·h) = D(h)/4``.  Its limit is a normalised radial kernel about R:

``P_α(R) = ∫ L(ω) K_α(R·ω) dω / ∫ K_α dω``,
``K_α(c) = D(h)·max(c, 0)/4``, ``(n·h)² = (1 + c)/2``,
``D = α² / (π ((n·h)²(α² − 1) + 1)²)``

(``α`` = GGX roughness = perceptual roughness², Burley/Filament).  The kernel's
integral over the hemisphere ``c ≥ c₀`` has a closed form (substitute
``x = (n·h)²``, ``dω_l = 4 (n·h) dω_h``, ``a = α² − 1``):

``∫_{c ≥ c₀} K_α dω = α² ∫_{x₀}^{1} (2x − 1)/(1 + a x)² dx
 = (α²/a²) [2 ln(1 + a x) + (2 + a)/(1 + a x)]_{x₀}^{1}``, ``x₀ = (1 + c₀)/2``

(``a = 0``, i.e. α = 1: ``x² − x``).  The whole lobe (``c₀ = 0``) gives
``I(α) → 1`` as α → 0 and ``I(1) = 1/4``.  The cut-off angle keeps all but a
fraction ``ε`` of that mass (GGX has long tails: the dropped mass decays only as
``≈ 4α²/θ²``).

Level ↔ roughness (Filament, ``shaders/src/surface_light_indirect.fs``,
``perceptualRoughnessToLod``): ``lod = L₁ · r (2 − r)`` with ``L₁`` =
``iblRoughnessOneLevel`` = the last level ``M − 1``; so level ``m`` holds perceptual
roughness ``r_m = 1 − sqrt(1 − m/(M − 1))`` (cmgen's ``lodToPerceptualRoughness``;
level 0 is r = 0, the unfiltered mirror image).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import projections
from ..envmap import EnvMap, _wrap_owned
from ..errors import UsageError
from .brute import DEFAULT_KERNEL_TOL, _source
from .cubesym import RadialKernel, check_args, cube_filter

#: default fraction of the lobe's mass dropped by the cut-off
DEFAULT_MASS_EPS = 1e-4
#: α below this is treated as a mirror (the level is the source resampled)
ALPHA_MIRROR = 1e-6


def _check_alpha(alpha: float) -> float:
    a = float(alpha)
    if not math.isfinite(a) or not 0.0 < a <= 1.0:
        raise UsageError(f"GGX α must be in (0, 1], got {alpha}")
    return a


def roughness_to_alpha(roughness: ArrayLike) -> NDArray[np.float64] | float:
    """GGX ``α = r²`` of the perceptual roughness ``r`` (Burley 2012; Filament)."""
    a = np.square(np.asarray(roughness, dtype=np.float64))
    return float(a) if a.ndim == 0 else a


def _alpha_of(roughness: float) -> float:
    """α = r² of a public ``roughness`` argument, checked: r in (0, 1]."""
    r = float(roughness)
    if not math.isfinite(r) or not 0.0 < r <= 1.0:
        raise UsageError(f"GGX roughness must be in (0, 1], got {roughness}")
    return _check_alpha(r * r)


def level_roughness(level: ArrayLike, levels: int) -> NDArray[np.float64] | float:
    """Perceptual roughness of (fractional) level ``m = level`` of ``levels``:
    ``r = 1 − sqrt(1 − m/(M − 1))`` (Filament cmgen); a one-level chain is r = 0."""
    m = np.asarray(level, dtype=np.float64)
    lod = np.clip(m / (levels - 1), 0.0, 1.0) if levels > 1 else np.zeros_like(m)
    r = 1.0 - np.sqrt(1.0 - lod)
    return float(r) if r.ndim == 0 else r


def roughness_level(roughness: ArrayLike, levels: int) -> NDArray[np.float64] | float:
    """Fractional level of perceptual roughness ``r = roughness``: ``(M − 1) · r (2 − r)``
    (Filament ``perceptualRoughnessToLod``), ``r`` clamped to [0, 1]."""
    r = np.clip(np.asarray(roughness, dtype=np.float64), 0.0, 1.0)
    m = (levels - 1) * r * (2.0 - r)
    return float(m) if m.ndim == 0 else m


def ggx_kernel(c: ArrayLike, alpha: float) -> NDArray[np.float64]:
    """``K_α(c) = D(h) max(c, 0)/4`` with ``(n·h)² = (1 + c)/2`` (module notes)."""
    a2 = _check_alpha(alpha) ** 2
    c = np.asarray(c, dtype=np.float64)
    x = 0.5 * (1.0 + c)
    d = a2 / (math.pi * (x * (a2 - 1.0) + 1.0) ** 2)
    return d * np.maximum(c, 0.0) / 4.0


def _ggx_weight(c: NDArray, alpha: float) -> NDArray:
    """:func:`ggx_kernel` of float64 cosines ``c`` in fewer passes, overwriting ``c``
    (the filters' inner loop: ``D = α² / (π ((n·h)²(α² − 1) + 1)²)`` with ``(n·h)² =
    (1 + c)/2``, times ``max(c, 0)/4``)."""
    a2 = alpha * alpha
    half = 0.5 * (a2 - 1.0)
    pos = np.maximum(c, 0.0)
    c *= half
    c += half + 1.0  # (n·h)²(α² − 1) + 1
    c *= c
    np.divide(a2 / (4.0 * math.pi), c, out=c)
    c *= pos
    return c


def _primitive(x: NDArray | float, alpha: float) -> NDArray | float:
    a2 = alpha * alpha
    a = a2 - 1.0
    if abs(a) < 1e-6:  # α = 1: the integrand is 2x − 1
        return x * x - x
    u = (1.0 - x) + a2 * x  # = 1 + a x, without cancellation near x = 1 for small α
    return a2 / (a * a) * (2.0 * np.log(u) + (1.0 + a2) / u)


def ggx_kernel_integral(alpha: float, c0: ArrayLike = 0.0) -> NDArray[np.float64] | float:
    """Closed form of ``∫_{R·ω ≥ c₀} K_α dω`` (module notes; ``c₀ ≥ 0``)."""
    a = _check_alpha(alpha)
    x0 = 0.5 * (1.0 + np.clip(np.asarray(c0, dtype=np.float64), 0.0, 1.0))
    v = _primitive(1.0, a) - _primitive(x0, a)
    return float(v) if np.ndim(v) == 0 else np.asarray(v)


def ggx_cutoff(alpha: float, eps: float = DEFAULT_MASS_EPS) -> float:
    """Angle θ (rad) about R outside which the GGX kernel holds a fraction ``ε`` of its
    mass (closed form + bisection); ≤ π/2."""
    a = _check_alpha(alpha)
    if not 0.0 < eps < 1.0:
        raise UsageError(f"eps must be in (0, 1), got {eps}")
    total = float(ggx_kernel_integral(a))
    lo, hi = 0.0, 1.0  # the mass outside the cone c' ≥ c grows with c: bisect on c
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if 1.0 - float(ggx_kernel_integral(a, mid)) / total > eps:
            hi = mid
        else:
            lo = mid
    return math.acos(lo)


def ggx_hwhm(alpha: float) -> float:
    """Half width at half maximum (rad) of ``K_α`` about R (bisection)."""
    a = _check_alpha(alpha)
    peak = float(ggx_kernel(1.0, a))
    lo, hi = 0.0, 1.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if float(ggx_kernel(mid, a)) < 0.5 * peak:
            lo = mid
        else:
            hi = mid
    return math.acos(hi)


def ggx_radial(alpha: float, eps: float = DEFAULT_MASS_EPS) -> RadialKernel:
    """The GGX kernel as a :class:`~envmap.prefilter.cubesym.RadialKernel`."""
    a = _check_alpha(alpha)

    def weight(c: NDArray, cmax: NDArray) -> NDArray:
        return _ggx_weight(c, a)

    return RadialKernel(
        f"ggx α={a:g}",
        weight,
        lambda cmax: np.zeros_like(cmax),
        float(ggx_kernel_integral(a)),
        ggx_cutoff(a, eps),
    )


def _finish(em: EnvMap, out: NDArray, dst, step: str) -> EnvMap:
    md: dict[str, Any] = dict(em.meta)
    md["provenance"] = tuple(md.get("provenance", ())) + (step,)
    return _wrap_owned(out, dst, md)


def _mode(num, wsum, integral, normalization, kernel_tol):
    """Normalise the sums like brute's ``auto`` rule → ``(values, mode, deviation)``."""
    dev = float(np.max(np.abs(wsum / integral - 1.0))) if wsum.size else 0.0
    mode = normalization
    if mode == "auto":
        mode = "analytic" if dev <= kernel_tol else "discrete"
    if mode == "analytic":
        return num / integral, mode, dev
    return num / np.where(wsum > 0, wsum, 1.0)[:, None], mode, dev


def prefilter_ggx_brute_at(
    em: EnvMap, roughness: float, dirs: ArrayLike, *, normalization: str = "analytic"
) -> NDArray[np.float64]:
    """Brute-force GGX prefiltered radiance at directions ``(T, 3)`` → ``(T, C)`` for
    perceptual ``roughness`` r ∈ (0, 1] (α = r²; ``analytic``: divided by the
    closed-form ``I(α)``; ``discrete``: by ``Σ Ω K``)."""
    if normalization not in ("analytic", "discrete"):
        raise UsageError(f"normalization must be analytic or discrete, got {normalization!r}")
    a = _alpha_of(roughness)
    d = np.asarray(dirs, dtype=np.float64).reshape(-1, 3)
    num, wsum = _ggx_sums(em, a, d)
    return _mode(num, wsum, float(ggx_kernel_integral(a)), normalization, 0.0)[0]


def _ggx_sums(em: EnvMap, a: float, dt: NDArray) -> tuple[NDArray, NDArray]:
    ds, omega, px = _source(em)
    num = np.zeros((dt.shape[0], px.shape[1]))
    wsum = np.zeros(dt.shape[0])
    rows = max(1, (32 * 2**20) // (8 * max(ds.shape[0], 1)))
    for lo in range(0, dt.shape[0], rows):
        k = ggx_kernel(dt[lo : lo + rows] @ ds.T, a) * omega
        num[lo : lo + rows] = k @ px
        wsum[lo : lo + rows] = k.sum(axis=1)
    return num, wsum


def prefilter_ggx_brute(
    em: EnvMap,
    roughness: float,
    to=None,
    size: int | None = None,
    *,
    normalization: str = "auto",
    kernel_tol: float = DEFAULT_KERNEL_TOL,
) -> EnvMap:
    """GGX prefiltered radiance (module notes) for perceptual ``roughness`` r ∈ (0, 1]
    (α = r²) by the direct discrete integral over every valid source texel, at the
    texel centres of ``to``/``size`` (default: the source's); ``normalization`` as
    :func:`~envmap.prefilter.prefilter_brute` (analytic: the closed-form ``I(α)``)."""
    a = _alpha_of(roughness)
    dst = em.projection if to is None else projections.get(to)
    shape = dst.check_shape(dst.shape(em.size if size is None else int(size)))
    dt_all, valid = dst.texel_dirs(shape, np.float64)
    dt_all = dt_all.reshape(-1, 3)
    valid = valid.reshape(-1)
    num, wsum = _ggx_sums(em, a, dt_all[valid])
    val, mode, dev = _mode(num, wsum, float(ggx_kernel_integral(a)), normalization, kernel_tol)
    out = np.zeros((dt_all.shape[0], em.channels), np.float32)
    out[valid] = val
    step = (
        f"prefilter brute ggx α={a:g} {em.projection.name}{list(em.shape)} → "
        f"{dst.name}{list(shape)} normalization={mode} (max |ΣΩK/I−1| = {dev:.3g})"
    )
    return _finish(em, out.reshape(shape + (em.channels,)), dst, step)


def prefilter_ggx_cube(
    em: EnvMap,
    roughness: float,
    size: int | None = None,
    *,
    eps: float = DEFAULT_MASS_EPS,
    normalization: str = "auto",
    kernel_tol: float = DEFAULT_KERNEL_TOL,
) -> EnvMap:
    """GGX prefiltering cube → cube for perceptual ``roughness`` r ∈ (0, 1] (α = r²)
    with the 24-fold symmetric cut-off integral of :mod:`envmap.prefilter.cubesym`;
    ``eps`` is the dropped fraction of the lobe's mass."""
    nt = check_args(em, size, eps, normalization)
    a = _alpha_of(roughness)
    if nt % 2:
        return prefilter_ggx_brute(em, roughness, em.projection, nt, normalization=normalization)
    out, mode, dev, per_cone = cube_filter(em, nt, ggx_radial(a, eps), normalization, kernel_tol)
    step = (
        f"prefilter cube ggx α={a:g} eps={eps:g} cubemap{list(em.shape)} → cubemap"
        f"{[6, nt, nt]} normalization={mode} (max |ΣΩK/I−1| = {dev:.3g}, {per_cone:.0f}"
        " texels/cone, 24-fold symmetry)"
    )
    return _finish(em, out, em.projection, step)


#: texels of a mip level per radian of the kernel's scale where
#: :func:`prefilter_ggx_multires` starts to read that level (blended in over a further
#: factor :data:`BLEND_WIDTH`).  12: on the esplanade probe (2048×1024 → 6×256², GGX 5
#: levels 256→16) the levels' errors vs the full-resolution integral are those of the
#: plain cut-off integral within 1.2× at levels 1–3 (16: 1.05×, 8: 2.5× at level 3) and
#: 2.1× at level 4 (1.9e-4 vs 9.1e-5), at 0.57× the time of 16 for level 1
#: (benchmarks/bench_ggx.py, BENCHMARKS.md "GGX")
DEFAULT_RING_TEXELS = 12.0


#: ratio of the scales where a mip level's blend starts and completes
BLEND_WIDTH = math.sqrt(2.0)
#: texels brighter than this × the map's mean (its brightest channel's) are summed at
#: full resolution by :func:`prefilter_ggx_multires` (the rest is clamped there)
DEFAULT_BRIGHT_FACTOR = 16.0
#: more bright texels than this: the plain cut-off integral instead (the sparse sum would
#: cost more than it saves; at most ``1/factor`` of the sphere can be that bright)
DEFAULT_MAX_BRIGHT = 4096


def ring_starts(
    alpha: float, face: int, theta_cut: float, r: float = DEFAULT_RING_TEXELS
) -> list[tuple[int, float]]:
    """The mip levels :func:`prefilter_ggx_multires` reads, as ``(k, t_k)``: level
    ``k ≥ 1`` (face ``face / 2^k``, texel pitch ``h_k = (π/2) / (face / 2^k)``) enters at
    the kernel scale ``s = t_k = r·h_k`` (``s(θ) = max(θ, HWHM)``, radians), level 0 has
    ``t_0 = 0``.  Level ``k`` carries weight for ``s`` in ``(t_k, B·t_{k+1})`` with
    ``B =`` :data:`BLEND_WIDTH` and ``t_{k+1} = 2 t_k`` (the last one for every ``s``
    beyond ``t_k``, level 0 below ``B·t_1``): levels whose range misses
    ``[HWHM, theta_cut]`` are left out, as are faces below 8² or not halving evenly.
    ``[(0, 0.0)]``: level 0 alone (the plain cut-off integral)."""
    w = ggx_hwhm(alpha)
    t = [0.0]
    while face >> len(t) >= 8 and face % (1 << len(t)) == 0:
        tk = r * (0.5 * math.pi) / (face >> len(t))
        if tk >= theta_cut:
            break
        t.append(tk)
    # level k's weight ends where level k + 1's blend completes, at BLEND_WIDTH · t_{k+1}
    reach = [BLEND_WIDTH * x for x in t[1:]] + [math.inf]
    return [(k, t[k]) for k in range(len(t)) if reach[k] > w]


def _blend_table(t: float, t_next: float | None, w: float) -> tuple[list, list]:
    """``b = g_t − g_{t_next}`` as a piecewise-linear function of ``c = cos θ`` for
    ``np.interp`` (increasing ``xp``): ``g_t`` is 0 where the scale ``s = max(θ, w)``
    is below ``t``, 1 above ``BLEND_WIDTH · t``, linear in ``cos s`` between (``g_0 ≡
    1``; the two ramps do not overlap, ``t_next = 2t > BLEND_WIDTH · t``).  One point:
    ``b ≡ fp[0]``."""
    xp = sorted(
        {math.cos(x) for u in (t, t_next) if u and BLEND_WIDTH * u > w
         for x in (max(u, w), BLEND_WIDTH * u)}
    )  # fmt: skip
    if not xp:
        return [1.0], [_blend_value(1.0, t, t_next, w)]
    return xp, [_blend_value(x, t, t_next, w) for x in xp]


def _blend_value(c: float, t: float, t_next: float | None, w: float) -> float:
    """``g_t(c) − g_{t_next}(c)`` at one cosine (see :func:`_blend_table`)."""

    def g(t: float) -> float:
        hi = BLEND_WIDTH * t
        if t <= 0.0 or hi <= w:
            return 1.0
        ct, ch = math.cos(t), math.cos(hi)
        return min(max((ct - min(c, math.cos(w))) / (ct - ch), 0.0), 1.0)

    return g(t) - (g(t_next) if t_next is not None else 0.0)


class _BrightSplit:
    """A cube map ``L`` as its bright texels (``L > τ`` in any channel, ``τ`` =
    ``factor`` × the mean of the brightest channel): ``dirs (B, 3)``, ``omega (B,)``,
    ``excess = L − min(L, τ)`` ``(B, C)`` float64 — and the mip pyramid of ``min(L, τ)``
    with a channel of ones (:meth:`level`, made on first use and kept, with the rotated
    copies :func:`~envmap.prefilter.cubesym.cube_filter` caches on each level), shared
    by the levels of a chain."""

    def __init__(self, em: EnvMap, factor: float) -> None:
        omega = em.solid_angle
        flux = np.tensordot(omega, em.pixels.astype(np.float64), axes=3)
        tau = np.float32(factor * max(float(flux.max()) / (4.0 * math.pi), 0.0))
        clamped = np.minimum(em.pixels, tau) if tau > 0 else em.pixels
        self.bright = np.flatnonzero(np.any(em.pixels > clamped, axis=-1).reshape(-1))
        ch = em.channels
        self.excess = (em.pixels - clamped).reshape(-1, ch)[self.bright].astype(np.float64)
        self.dirs = em.directions(np.float64).reshape(-1, 3)[self.bright]
        self.omega = omega.reshape(-1)[self.bright]
        ones = np.ones(em.shape + (1,), np.float32)
        self._levels = [EnvMap(np.concatenate([clamped, ones], axis=-1), em.projection)]

    def level(self, k: int) -> EnvMap:
        """Mip level ``k`` of ``[min(L, τ), 1]`` (Ω-weighted 2×2 boxes)."""
        from ..sampling.mip import downsample2

        while len(self._levels) <= k:
            top = self._levels[-1]
            self._levels.append(EnvMap(downsample2(top.pixels, top.projection), top.projection))
        return self._levels[k]


def prefilter_ggx_multires(
    em: EnvMap,
    roughness: float,
    size: int | None = None,
    *,
    eps: float = DEFAULT_MASS_EPS,
    ring_texels: float = DEFAULT_RING_TEXELS,
    bright_factor: float = DEFAULT_BRIGHT_FACTOR,
    max_bright: int = DEFAULT_MAX_BRIGHT,
    normalization: str = "auto",
    kernel_tol: float = DEFAULT_KERNEL_TOL,
) -> EnvMap:
    """GGX prefiltering cube → cube like :func:`prefilter_ggx_cube` (same cut-off ``eps``
    of the lobe's mass), with the far parts of the lobe read from the source's mip
    levels: where the kernel's local scale ``s(θ) = max(θ, HWHM)`` spans at least
    ``ring_texels`` texels of level ``k`` the weight moves to level ``k``, blended over
    a factor :data:`BLEND_WIDTH` in ``s`` by a partition of unity (``b_k = g_k −
    g_{k+1}``, ``g_k`` rising from 0 at ``s = t_k`` to 1 at ``BLEND_WIDTH · t_k``,
    linear in ``cos s``; ``t_k`` from :func:`ring_starts`).  Each level
    is :func:`~envmap.prefilter.cubesym.cube_filter` of ``K_α · b_k`` on that level (a
    solid-angle weighted 2×2 box pyramid, so ``Σ Ω L`` is kept), with a channel of ones
    that carries ``Σ Ω K`` for the normalisation.  GGX's tails hold most of the cut-off
    cone's texels (≈ 4α²/θ² of the mass beyond θ), where the kernel varies on scale θ:
    reading them ``2^k`` times coarser costs a quadrature error ∝ ``(h_k / θ)²`` of
    their small share.  Cost per target ≈ ``8π r²`` texels per level (a disc of radius
    ``2√2 r`` texels of that level) instead of the whole cone; a lobe that no coarser
    level may carry is the plain cut-off integral (the same numbers as
    :func:`prefilter_ggx_cube`).  Texels brighter than ``bright_factor`` × the map's
    mean (a sun) would be blurred by the coarse levels: their excess over that
    threshold is summed at full resolution (exact kernel, every target); more than
    ``max_bright`` of them: the plain cut-off integral instead.

    Parameters
    ----------
    em : EnvMap
        Cube map source (``(6, N, N, C)``).
    roughness : float
        Perceptual roughness r ∈ (0, 1] (α = r²).
    size : int, optional
        Target face size (default ``N``); odd: the plain cut-off integral.
    eps, normalization, kernel_tol
        As :func:`prefilter_ggx_cube` (mass cut-off, ``auto``/``analytic``/
        ``discrete``, the ``auto`` switch on ``max |ΣΩK/I − 1|``).
    ring_texels, bright_factor, max_bright
        :data:`DEFAULT_RING_TEXELS`, :data:`DEFAULT_BRIGHT_FACTOR`,
        :data:`DEFAULT_MAX_BRIGHT`.

    Returns
    -------
    EnvMap
        ``(6, size, size, C)`` float32 cube map, the step in its provenance (mip levels
        read, texels per cone).
    """
    nt = check_args(em, size, eps, normalization)
    a = _alpha_of(roughness)
    theta_cut = ggx_cutoff(a, eps)
    starts = ring_starts(a, em.size, theta_cut, ring_texels)
    if nt % 2 or starts == [(0, 0.0)]:
        return prefilter_ggx_cube(em, roughness, nt, eps=eps, normalization=normalization,
                                  kernel_tol=kernel_tol)  # fmt: skip
    split = em.derived(("ggx-multires", float(bright_factor)),
                       lambda: _BrightSplit(em, bright_factor))  # fmt: skip
    if split.bright.size > max_bright:
        return prefilter_ggx_cube(em, roughness, nt, eps=eps, normalization=normalization,
                                  kernel_tol=kernel_tol)  # fmt: skip
    w_half = ggx_hwhm(a)
    integral = float(ggx_kernel_integral(a))
    total = np.zeros((6, nt, nt, em.channels + 1))
    if split.bright.size:
        dt = em.projection.texel_dirs((6, nt, nt), np.float64)[0].reshape(-1, 3)
        flat = total.reshape(-1, em.channels + 1)
        wb = split.omega / integral
        rows = max(1, (16 * 2**20) // (8 * split.bright.size))
        for lo in range(0, dt.shape[0], rows):
            k = _ggx_weight(dt[lo : lo + rows] @ split.dirs.T, a)
            k *= wb
            flat[lo : lo + rows, :-1] += k @ split.excess
    per_cone = 0.0
    for i, (k, t) in enumerate(starts):
        t_next = starts[i + 1][1] if i + 1 < len(starts) else None
        # this level's reach: its weight ends where the next level's blend completes
        reach = theta_cut if t_next is None else min(theta_cut, BLEND_WIDTH * t_next)

        xp, fp = _blend_table(t, t_next, w_half)

        def weight(c: NDArray, cmax: NDArray, xp: list = xp, fp: list = fp) -> NDArray:
            b = np.interp(c, xp, fp) if len(xp) > 1 else None
            c = _ggx_weight(c, a)
            if b is not None:
                c *= b
            return c

        spec = RadialKernel(f"ggx α={a:g} mip {k}", weight, lambda cmax: np.zeros_like(cmax),
                            integral, reach)  # fmt: skip
        out, _, _, cone = cube_filter(split.level(k), nt, spec, "analytic", kernel_tol)
        total += out
        per_cone += cone
    num, wsum = total[..., :-1], total[..., -1]
    dev = float(np.max(np.abs(wsum - 1.0)))
    mode = normalization
    if mode == "auto":
        mode = "analytic" if dev <= kernel_tol else "discrete"
    if mode == "discrete":
        num = num / np.where(wsum > 0, wsum, 1.0)[..., None]
    step = (
        f"prefilter multires ggx α={a:g} eps={eps:g} mip levels {[k for k, _ in starts]} "
        f"(r = {ring_texels:g}) cubemap{list(em.shape)} → cubemap{[6, nt, nt]} "
        f"normalization={mode} (max |ΣΩK/I−1| = {dev:.3g}, {per_cone:.0f} texels/cone)"
    )
    return _finish(em, num.astype(np.float32), em.projection, step)


def prefilter_ggx_auto(em: EnvMap, roughness: float, to=None, size: int | None = None) -> EnvMap:
    """GGX method ``auto``: cube → cube by :func:`prefilter_ggx_multires` (the cut-off
    integral with the lobe's far parts read from mip levels; an odd target face size is
    the plain cut-off integral), any other pair by brute force.  Measured on the
    esplanade probe (2048×1024 → working cube 6×256², levels 128² … 16²): relative RMS
    vs the full-resolution integral 4.0e-3 (level 1, the working cube's resolution; the
    plain cut-off integral has the same) to 1.3e-4 (level 4: 1.9e-4, the plain integral
    9.1e-5), at 0.4× (level 1), 0.36× (level 2)
    and 0.25× (level 3) the plain cut-off integral's CPU time (one thread, loaded
    2-core VM, in process)."""
    dst = em.projection if to is None else projections.get(to)
    if dst.name == "cubemap" and em.projection.name == "cubemap":
        return prefilter_ggx_multires(em, roughness, size)
    return prefilter_ggx_brute(em, roughness, dst, size)


def ggx_sample_set(alpha: float, samples: int, seed: int | None = 0):
    """Karis' GGX samples about +z with ``N = V``: light directions ``(N_s, 3)``, their
    pdf ``D(h)/4`` per steradian and the weights ``max(n·l, 0)``.  Half vectors from
    ``cos²θ_h = (1 − u₁)/(1 + (α² − 1)u₁)``, ``φ = 2π u₂`` on the Hammersley set of
    :func:`envmap.prefilter.fis.phong_sample_set`."""
    from .fis import hammersley

    a = _check_alpha(alpha)
    u1, u2 = hammersley(samples, seed)
    a2 = a * a
    ct2 = (1.0 - u1) / (1.0 + (a2 - 1.0) * u1)
    ct = np.sqrt(np.clip(ct2, 0.0, 1.0))
    st = np.sqrt(np.clip(1.0 - ct2, 0.0, 1.0))
    phi = 2.0 * math.pi * u2
    h = np.stack([st * np.cos(phi), st * np.sin(phi), ct], axis=-1)
    light = 2.0 * ct[:, None] * h - np.array([0.0, 0.0, 1.0])
    d = a2 / (math.pi * (ct2 * (a2 - 1.0) + 1.0) ** 2)
    return light, d / 4.0, np.maximum(light[:, 2], 0.0)


def prefilter_ggx_fis(
    em: EnvMap,
    roughness: float,
    to=None,
    size: int | None = None,
    *,
    samples: int = 64,
    seed: int | None = 0,
) -> EnvMap:
    """GGX prefiltering for perceptual ``roughness`` r ∈ (0, 1] (α = r²) by Karis'
    filtered importance sampling (``n·l`` weighted, normalised by ``Σ n·l``;
    mip-filtered reads at Colbert–Křivánek lods) onto ``to``/``size`` (default: the
    source's), as Filament's cmgen does; see :func:`envmap.prefilter.fis.fis_filter`."""
    from .fis import fis_filter

    a = _alpha_of(roughness)
    local, pdf, w = ggx_sample_set(a, int(samples), seed)
    keep = w > 0
    dst = em.projection if to is None else projections.get(to)
    size = em.size if size is None else int(size)
    out, shape, lod, _ = fis_filter(em, dst, size, local[keep], pdf[keep], w[keep])
    step = (
        f"prefilter fis ggx α={a:g} samples={samples} seed={seed} {em.projection.name}"
        f"{list(em.shape)} → {dst.name}{list(shape)} (mean lod {lod:.3g})"
    )
    return _finish(em, out, dst, step)
