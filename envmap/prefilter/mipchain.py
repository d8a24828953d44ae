"""Prefiltered mip chains: gloss → level mapping (docs/conventions.md §3.5), build, lookup, I/O.

Level ``m`` of ``M`` has size ``N_m = max(1, N_0 >> m)``, glossiness
``g_m = 1 − m/(M − 1)``, material exponent ``h_m = 2^{s·g_m + b}`` and is filtered with the
Phong exponent ``n_m = conv(h_m)`` of the lobe (:mod:`envmap.prefilter.lobes`).  A
material exponent ``h`` is looked up at the fractional level
``m(h) = (M − 1)(1 − (log2 h − b)/s)``, clamped to ``[0, M − 1]``: bilinear reads in
the two bracketing levels, blended with :func:`blend_weight` (the blended kernel has the
requested lobe's spread ``1 − â_1``, so the blend is the filter at ``h`` to first order).

Analytic suns (``sun=`` of :func:`build_mipchain`, :data:`SUN_MODES`): the compact
bright sources are split out with :func:`~envmap.prefilter.sun.extract_suns`, only the
residual is filtered into the levels, and :meth:`MipChain.lookup` adds each sun's exact
lobe integral over its cap (:func:`~envmap.prefilter.sun.sun_lobe_integral`) at the
same exponent (or roughness) the level blend uses, so a terminator stays sharp at every
level.

Files: :func:`save_mipchain` writes one image per level plus ``manifest.json``;
:func:`save_mipchain_exr` one tiled, mip-mapped float OpenEXR (one MIP level per chain
level, :mod:`envmap.prefilter.mipchain_exr`).  Both read back bit-exactly.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import projections
from ..envmap import EnvMap
from ..errors import InputFileError, UsageError
from ..lights import DirectionalLight
from ..metrics import luminance
from ..registry import Registry
from .interp import LOOKUP_FILTERS
from .lobes import get_lobe, phong_hwhm
from .methods import GGX_METHODS, PREFILTER_METHODS
from .sun import cap_radius, extract_suns, sun_lobe_integral

MANIFEST = "manifest.json"
MANIFEST_VERSION = 1


def level_material_exponent(level: ArrayLike, levels: int, scale: float = 10.0, bias: float = 1.0):
    """``h_m = 2^{s·(1 − m/(M−1)) + b}`` of (fractional) level ``m = level`` (§3.5); a
    one-level chain is level 0 (g = 1)."""
    m = np.asarray(level, dtype=np.float64)
    g = 1.0 - m / (levels - 1) if levels > 1 else np.ones_like(m)
    h = np.exp2(scale * g + bias)
    return float(h) if h.ndim == 0 else h


def material_exponent_level(
    exponent: ArrayLike, levels: int, scale: float = 10.0, bias: float = 1.0
):
    """``m(h) = (M − 1)(1 − (log2 h − b)/s)`` for the material exponent ``h = exponent``,
    clamped to ``[0, M − 1]`` (fractional)."""
    h = np.asarray(exponent, dtype=np.float64)
    with np.errstate(divide="ignore"):
        m = (levels - 1) * (1.0 - (np.log2(np.maximum(h, 0.0)) - bias) / scale)
    m = np.clip(np.nan_to_num(m, nan=levels - 1.0, posinf=levels - 1.0), 0.0, levels - 1.0)
    return float(m) if m.ndim == 0 else m


# ---- blending two levels in exponent (docs/prefilter.md, "Blending between levels") -----
def phong_spread(lobe_exponent: ArrayLike) -> NDArray[np.float64]:
    """``1 − â_1(n) = 1/(n + 2)``: the mean of ``1 − R·ω`` under the normalised Phong lobe
    ``(n+1)/2π max(R·ω, 0)^n`` (docs/conventions.md §4.5, ``â_1 = (n+1)/(n+2)``), ≈ half
    the lobe's mean squared angle; ``n = lobe_exponent ≥ 0`` (any shape)."""
    n = np.asarray(lobe_exponent, dtype=np.float64)
    return 1.0 / (n + 2.0)


#: Gauss–Legendre nodes for the GGX moments where ``|α² − 1|`` is too small for the
#: closed form (its ``1/(α² − 1)³`` prefactor cancels): the integrand is then smooth
_GGX_NEAR_ONE = 0.05
_GGX_GL = np.polynomial.legendre.leggauss(16)


def ggx_spread(roughness: ArrayLike) -> NDArray[np.float64]:
    """``1 − â_1(α)``, the mean of ``1 − R·ω`` under Karis' normalised split-sum GGX kernel
    ``K_α`` (:mod:`envmap.prefilter.ggx`), ``α = r²`` for perceptual ``r = roughness``
    (clamped to [0, 1]; ``r = 0``, a mirror, gives 0).

    With ``x = (n·h)² = (1 + c)/2`` (``c = R·ω``) the kernel measure is
    ``K_α dω = α² (2x − 1)/(1 + a x)² dx`` on ``[½, 1]``, ``a = α² − 1``, so with
    ``u = 1 + a x``, ``q = α²``::

        M₀ = ∫ K dω = (q/a²) [2 ln u + (1 + q)/u]
        ∫ (1 − c) K dω = α² ∫ (2x − 1)·2(1 − x)/(1 + a x)² dx
                       = (2q/a³) [−2u + (3q + 1) ln u + (1 + q) q/u]

    both from ``u = 1 + a/2`` to ``u = q``; the spread is their ratio.  For
    ``|a| < 0.05`` both integrals are taken by 16-node Gauss–Legendre in ``x``.
    """
    r = np.clip(np.asarray(roughness, dtype=np.float64), 0.0, 1.0)
    q = r**4  # α²
    a = q - 1.0
    out = np.zeros(r.shape)
    far = (np.abs(a) >= _GGX_NEAR_ONE) & (q > 0)
    if np.any(far):
        qf, af = q[far], a[far]
        u1, u2 = 1.0 + 0.5 * af, qf

        def m0(u):
            return 2.0 * np.log(u) + (1.0 + qf) / u

        def m1(u):
            return -2.0 * u + (3.0 * qf + 1.0) * np.log(u) + (1.0 + qf) * qf / u

        tot = qf / af**2 * (m0(u2) - m0(u1))
        out[far] = 2.0 * qf / af**3 * (m1(u2) - m1(u1)) / tot
    near = np.abs(a) < _GGX_NEAR_ONE
    if np.any(near):
        x = 0.75 + 0.25 * _GGX_GL[0]  # nodes on [½, 1]
        an = a[near][..., None]
        den = (1.0 + an * x) ** 2
        tot = np.sum(_GGX_GL[1] * (2.0 * x - 1.0) / den, axis=-1)
        out[near] = np.sum(_GGX_GL[1] * (2.0 * x - 1.0) * 2.0 * (1.0 - x) / den, axis=-1) / tot
    return out


#: lobe kind (:attr:`envmap.prefilter.lobes.Lobe.kind`) → its spread ``1 − â_1`` of the
#: per-level parameter (Phong exponent ``n``, or perceptual roughness for ``ggx``)
BLEND_SPREADS: Registry = Registry("blend spread")
BLEND_SPREADS.add("phong", phong_spread)
BLEND_SPREADS.add("ggx", ggx_spread)


def blend_weight(
    parameter: ArrayLike, lower: ArrayLike, upper: ArrayLike, kind: str = "phong"
) -> NDArray[np.float64]:
    """Weight ``w`` of level ``upper`` in ``(1 − w)·P_lower + w·P_upper`` that stands for
    the filter at ``parameter``, correct to first order in the lobe's spread.

    ``w = (v(p) − v(p₀)) / (v(p₁) − v(p₀))`` with ``v = 1 − â_1`` the kernel's spread
    (:data:`BLEND_SPREADS`): the blended kernel ``(1 − w) k₀ + w k₁`` then has exactly
    the spread of ``k_p``, i.e. band 1 is exact and, for a field smooth over the lobe,
    the blend is exact to first order in the lobe's second moment (every band ``l`` of a
    narrow zonal kernel is ``â_l ≈ 1 − l(l+1)/2 · v``; derivation in docs/prefilter.md).
    For Phong-type lobes this is ``w = (n₀ − n)(n₁ + 2) / ((n₀ − n₁)(n + 2))``: linear in
    ``1/(n + 2)``, not in ``log n``.

    Parameters
    ----------
    parameter, lower, upper : array_like
        Phong exponent ``n`` (``kind="phong"``) or perceptual roughness (``"ggx"``) of the
        lookup and of the two levels, broadcast together.
    kind : str
        :data:`BLEND_SPREADS` key.

    Returns
    -------
    ndarray of float64
        ``w`` clipped to [0, 1]; 0 where the two levels have the same spread.
    """
    spread = BLEND_SPREADS.get(kind)
    v, v0, v1 = spread(parameter), spread(lower), spread(upper)
    den = v1 - v0
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(den != 0.0, (v - v0) / np.where(den != 0.0, den, 1.0), 0.0)
    return np.clip(w, 0.0, 1.0)


@dataclass(frozen=True)
class LookupParameter:
    """How a chain of one lobe kind is looked up: the keyword a caller passes, the
    per-level table the level blend weighs between, and the conversions of the
    requested value to the blend's and to the sun kernel's parameter."""

    keyword: str  #: ``exponent`` (material exponent h) or ``roughness`` (perceptual r)
    table: Any  #: chain → per-level parameter (``(M,)``) of :func:`blend_weight`
    blend: Any  #: (lobe, requested value) → :func:`blend_weight` parameter
    sun: Any  #: (lobe, requested value) → :func:`~envmap.prefilter.sun.sun_lobe_integral` parameter


def _phong_blend(lob, exponent) -> NDArray:
    # as m(h): h ≤ 0 or NaN reads the last level, +inf the first (t = 0 there)
    h = np.nan_to_num(np.asarray(exponent, dtype=np.float64), nan=0.0, posinf=1e300)
    return np.asarray(lob.conv_fn(np.clip(h, 0.0, 1e300)), dtype=np.float64)


def _clipped_roughness(lob, roughness) -> NDArray:
    return np.clip(np.asarray(roughness, dtype=np.float64), 0.0, 1.0)


#: lobe kind (:attr:`envmap.prefilter.lobes.Lobe.kind`) → :class:`LookupParameter`:
#: Phong-type chains are read by the material exponent (blend and sun on the lobe's own
#: ``n = conv(h)``), ``ggx`` chains by perceptual roughness (sun kernel on ``α = r²``)
LOOKUP_PARAMETERS: Registry[LookupParameter] = Registry("lookup parameter")
LOOKUP_PARAMETERS.add("phong", LookupParameter(
    "exponent",
    lambda chain: chain.lobe_exponents,
    _phong_blend,
    lambda lob, h: np.asarray(lob.conv(np.asarray(h, dtype=np.float64)), dtype=np.float64),
))  # fmt: skip
LOOKUP_PARAMETERS.add("ggx", LookupParameter(
    "roughness",
    lambda chain: chain.roughness,
    _clipped_roughness,
    lambda lob, r: np.square(_clipped_roughness(lob, r)),
))  # fmt: skip


def _blend_linear(m, par, table, kind) -> tuple[NDArray, NDArray]:
    """The two levels bracketing ``m``, weighted by :func:`blend_weight` (an integer
    level alone)."""
    last = len(table) - 1
    m0 = np.clip(np.floor(m).astype(np.int64), 0, last)
    m1 = np.minimum(m0 + 1, last)
    w = np.where(m - m0 > 0, blend_weight(par, table[m0], table[m1], kind), 0.0)
    return np.stack([m0, m1], axis=1), np.stack([1.0 - w, w], axis=1)


def _blend_cubic(m, par, table, kind) -> tuple[NDArray, NDArray]:
    """Four levels about ``m`` (``⌊m⌋ − 1 … ⌊m⌋ + 2``, shifted inside the chain),
    weighted by Lagrange interpolation in the lobe spread ``v = 1 − â_1``
    (:data:`BLEND_SPREADS`): exact for a prefiltered value that is a cubic in ``v``
    (every band of a narrow lobe is ``â_l ≈ 1 − l(l+1)/2 · v + O(v²)``), so the
    exponent interpolation error falls as the cube of the level spacing where the
    two-level :func:`blend_weight` falls as its square.  An integer or clamped ``m``
    reads that level alone."""
    last = len(table) - 1
    spread = BLEND_SPREADS.get(kind)
    j0 = np.clip(np.floor(m).astype(np.int64) - 1, 0, last - 3)
    idx = j0[:, None] + np.arange(4)[None, :]
    vs = spread(table[idx])
    v = spread(par)[:, None]
    w = np.ones_like(vs)
    for j in range(4):
        for i in range(4):
            if i != j:
                w[:, j] *= (v[:, 0] - vs[:, i]) / (vs[:, j] - vs[:, i])
    exact = (m == np.round(m)) | (m <= 0) | (m >= last)
    one = np.clip(np.round(m).astype(np.int64), 0, last)
    w = np.where(exact[:, None], (idx == one[:, None]).astype(np.float64), w)
    return idx, w


#: ``blend=`` of a chain: how a lookup between levels is interpolated in the exponent:
#: name → ``(m (K,), lobe parameter (K,), per-level parameters (M,), kind) →
#: (levels (K, S), weights (K, S))``
@dataclass(frozen=True)
class ExponentBlend:
    """How a lookup between levels is weighted (:data:`EXPONENT_BLENDS`)."""

    weights: Any  #: ``(m, lobe parameter, per-level parameters, kind) → (levels, weights)``
    min_levels: int = 1  #: the chain needs at least this many levels
    phong_only: bool = False  #: only for Phong-type chains (not ``ggx``)
    clamp: bool = False  #: negative weights: lookups are clamped at 0


EXPONENT_BLENDS: Registry[ExponentBlend] = Registry("exponent blend")
EXPONENT_BLENDS.add("linear", ExponentBlend(_blend_linear))
EXPONENT_BLENDS.add("cubic", ExponentBlend(_blend_cubic, 4, True, True))


@dataclass(frozen=True)
class MipChain:
    """A prefiltered chain of environment maps (level 0 sharpest).

    Attributes
    ----------
    levels : tuple of EnvMap
        Level ``m`` at size ``max(1, N_0 >> m)``, all in one projection.
    lobe : str
        Lobe registry name (:data:`envmap.prefilter.lobes.LOBES`).
    lobe_exponents : tuple of float
        Phong lobe exponent ``n_m = conv(h_m)`` each level was filtered with.
    material_exponents : tuple of float
        Material exponent ``h_m`` of each level (what :meth:`lookup` takes as
        ``exponent``).
    gloss_scale, gloss_bias : float
        ``s`` and ``b`` of §3.5.
    roughness : tuple of float, optional
        Perceptual roughness of each level (``ggx`` chains, Filament's mapping
        ``r_m = 1 − sqrt(1 − m/(M − 1))``); ``None`` for Phong-type chains.  For a
        ``ggx`` chain ``lobe_exponents`` hold the Phong exponent of equal width,
        ``(2/α² − 2)/4`` (Walter et al. 2007, α = r² floored at 1e-3), and
        ``material_exponents`` the Blinn–Phong one, ``2/α² − 2`` — informational.
    suns : tuple of DirectionalLight
        Suns split out of the source before filtering (empty: none).  Directions are in
        the levels' own frame (the frame of :meth:`lookup`'s ``dirs``), each a uniform
        cap of ``solid_angle`` Ω and radiance ``irradiance()/Ω``; the levels hold the
        residual only and :meth:`lookup` adds the suns analytically.
    interpolation : str
        :data:`~envmap.prefilter.interp.LOOKUP_FILTERS` key: how :meth:`lookup` reads a
        level between its texel centres by default (``bilinear``, what engines do;
        ``catmull_rom`` for ``levels="auto"`` chains, whose level sizes assume it).
    blend : str
        :data:`EXPONENT_BLENDS` key: how :meth:`lookup` interpolates between levels in
        the exponent — ``linear`` (two levels, :func:`blend_weight`) or ``cubic`` (four
        levels, Lagrange in the lobe spread; ``levels="auto"`` chains).
    design : dict, optional
        What :func:`~envmap.prefilter.design.plan_chain` chose for a ``levels="auto"``
        chain (tolerance, exponent ratio, texels per HWHM, predicted errors); JSON values,
        written to the chain's files and shown by ``envmap info``.
    """

    levels: tuple[EnvMap, ...]
    lobe: str
    lobe_exponents: tuple[float, ...]
    material_exponents: tuple[float, ...]
    gloss_scale: float = 10.0
    gloss_bias: float = 1.0
    roughness: tuple[float, ...] | None = None
    suns: tuple[DirectionalLight, ...] = ()
    interpolation: str = "bilinear"
    blend: str = "linear"
    design: Any = None

    def __post_init__(self) -> None:
        k = len(self.levels)
        if k == 0 or len(self.lobe_exponents) != k or len(self.material_exponents) != k:
            raise UsageError("a MipChain needs ≥ 1 level and one exponent pair per level")
        if len({lv.projection for lv in self.levels}) != 1:
            raise UsageError("all levels of a MipChain must share one projection")
        object.__setattr__(self, "levels", tuple(self.levels))
        object.__setattr__(self, "lobe_exponents", tuple(float(x) for x in self.lobe_exponents))
        object.__setattr__(
            self, "material_exponents", tuple(float(x) for x in self.material_exponents)
        )
        if self.roughness is not None:
            if len(self.roughness) != k:
                raise UsageError("a MipChain needs one roughness per level")
            object.__setattr__(self, "roughness", tuple(float(x) for x in self.roughness))
        suns = tuple(self.suns)
        for sun in suns:
            if not isinstance(sun, DirectionalLight) or not sun.solid_angle > 0:
                raise UsageError("MipChain suns must be DirectionalLights with a solid angle > 0")
            if len(sun.color) != self.levels[0].channels:
                raise UsageError(f"a sun has {len(sun.color)} channels, the levels "
                                 f"{self.levels[0].channels}")  # fmt: skip
        object.__setattr__(self, "suns", suns)
        LOOKUP_FILTERS.get(self.interpolation)
        bl = EXPONENT_BLENDS.get(self.blend)
        if k < bl.min_levels or (bl.phong_only and self.roughness is not None):
            raise UsageError(f"blend={self.blend!r} needs a Phong-type chain of ≥ "
                             f"{bl.min_levels} levels")  # fmt: skip
        if self.design is not None:
            object.__setattr__(self, "design", json.loads(json.dumps(self.design)))

    @property
    def num_levels(self) -> int:
        return len(self.levels)

    @property
    def projection(self):
        return self.levels[0].projection

    def level_to_exponent(self, level: ArrayLike):
        """Material exponent ``h`` of (fractional) level ``m = level`` (§3.5)."""
        return level_material_exponent(level, self.num_levels, self.gloss_scale, self.gloss_bias)

    def exponent_to_level(self, exponent: ArrayLike):
        """Fractional level ``m(h)`` for material exponent ``h = exponent``, clamped (§3.5)."""
        return material_exponent_level(exponent, self.num_levels, self.gloss_scale, self.gloss_bias)

    def sun_flux_shares(self) -> tuple[float, ...]:
        """Each sun's share of the whole map's luminance flux: ``Y(E⊥_sun)`` over
        ``Σ_suns Y(E⊥) + Σ Ω Y`` of the last (widest) level (normalised lobes keep the
        residual's flux)."""
        if not self.suns:
            return ()
        last = self.levels[-1]
        res = float(np.sum(last.solid_angle * last.valid * luminance(
            np.nan_to_num(last.pixels.astype(np.float64)))))  # fmt: skip
        fl = [float(luminance(s.irradiance()[None, :])[0]) if len(s.color) >= 3
              else float(s.irradiance()[0]) for s in self.suns]  # fmt: skip
        total = sum(fl) + res
        return tuple(f / total if total > 0 else 0.0 for f in fl)

    def sun_term(
        self,
        dirs: ArrayLike,
        exponent: ArrayLike | None = None,
        *,
        roughness: ArrayLike | None = None,
        normals: ArrayLike | None = None,
    ) -> NDArray:
        """The suns' filtered radiance ``Σ L_sun ∫_cap k dω`` ``(..., C)`` float64 at
        ``dirs (..., 3)`` for material ``exponent`` ``h`` (kernel: the chain lobe's
        normalised Phong lobe of ``n = conv(h)``) or, for a ``ggx`` chain, perceptual
        ``roughness`` ``r`` (GGX ``α = r²``, r clamped to [0, 1]) — the exponent that
        :meth:`lookup`'s level blend stands for inside the chain's range (its weight,
        :func:`blend_weight`, is chosen so that the blend is the filter at the requested
        exponent to first order); beyond it (the levels clamp) the sun still gets the
        requested exponent, since it can
        (:func:`~envmap.prefilter.sun.sun_lobe_integral`).  With surface ``normals
        (..., 3)`` (levels' frame) a sun below a point's horizon (``N·s ≤ 0``) adds
        nothing there (shading: the reflectance integral stops at the horizon)."""
        d = np.asarray(dirs, dtype=np.float64)
        lead = d.shape[:-1]
        out = np.zeros(lead + (self.levels[0].channels,))
        if not self.suns:
            return out
        if (exponent is None) == (roughness is None):
            raise UsageError("sun_term needs exactly one of exponent and roughness")
        lob = get_lobe(self.lobe)
        how = LOOKUP_PARAMETERS.get(lob.kind)
        value = {"exponent": exponent, "roughness": roughness}[how.keyword]
        if value is None:
            raise UsageError(f"a {self.lobe} chain is looked up by {how.keyword}=")
        kind = lob.kind
        par = np.broadcast_to(how.sun(lob, value), lead)
        nrm = None if normals is None else np.asarray(normals, dtype=np.float64)
        for sun in self.suns:
            w = sun_lobe_integral(d, sun.direction, sun.solid_angle, par, kind)
            if nrm is not None:
                w = np.where(nrm @ np.asarray(sun.direction) > 0, w, 0.0)
            out += w[..., None] * sun.radiance
        return out

    def roughness_to_level(self, roughness: ArrayLike):
        """Fractional level of perceptual roughness ``r = roughness`` (Filament:
        ``(M − 1) · r (2 − r)``, r clamped to [0, 1])."""
        from .ggx import roughness_level

        return roughness_level(roughness, self.num_levels)

    def _stencil(self, m, exponent, roughness, lead) -> tuple[NDArray, NDArray]:
        """Levels ``(K, S)`` and weights ``(K, S)`` that stand for the filter at the
        requested exponent or roughness (fractional level ``m``, flat ``(K,)``):
        :data:`EXPONENT_BLENDS` of :attr:`blend`."""
        lob = get_lobe(self.lobe)
        how = LOOKUP_PARAMETERS.get(lob.kind)
        value = {"exponent": exponent, "roughness": roughness}[how.keyword]
        par = np.broadcast_to(how.blend(lob, value), lead).reshape(-1)
        table = np.asarray(how.table(self), dtype=np.float64)
        return EXPONENT_BLENDS.get(self.blend).weights(m, par, table, lob.kind)

    def lookup(
        self,
        dirs: ArrayLike,
        exponent: ArrayLike | None = None,
        filter: str | None = None,  # noqa: A002
        *,
        roughness: ArrayLike | None = None,
        suns: bool = True,
    ) -> NDArray:
        """Prefiltered radiance for reflected directions ``dirs (..., 3)`` and material
        exponent(s) ``h = exponent`` — or, for a ``ggx`` chain, perceptual ``roughness`` — (scalar
        or broadcastable to ``dirs.shape[:-1]``) → ``(..., C)`` float32: ``filter``
        lookups (:func:`envmap.sample`) in the two levels bracketing ``m(h)`` (or
        ``m(r)``), blended (float64) with the weight :func:`blend_weight` that makes
        the blended kernel's spread ``1 − â_1`` that of the requested lobe — correct to
        first order in the lobe's width, where a blend linear in ``m`` (linear in
        ``log h``) is not (docs/prefilter.md, "Blending between levels").  At integer
        ``m`` this is exactly that level's lookup.  A chain with :attr:`suns` adds
        :meth:`sun_term` at the requested exponent or roughness, the one the blend
        stands for (``suns=False``: the residual levels only)."""
        d = np.asarray(dirs, dtype=np.float64)
        if d.shape[-1:] != (3,):
            raise UsageError(f"directions must have shape (..., 3), got {d.shape}")
        lead = d.shape[:-1]
        if (exponent is None) == (roughness is None):
            raise UsageError("lookup needs exactly one of exponent and roughness")
        if roughness is not None:
            if self.roughness is None:
                raise UsageError(f"a {self.lobe} chain is looked up by exponent=")
            lv = self.roughness_to_level(roughness)
        else:
            if self.roughness is not None:
                raise UsageError("a ggx chain is looked up by roughness=")
            lv = self.exponent_to_level(exponent)
        m = np.broadcast_to(np.asarray(lv), lead).reshape(-1)
        d = d.reshape(-1, 3)
        idx, wts = self._stencil(m, exponent, roughness, lead)
        how_read = LOOKUP_FILTERS.get(self.interpolation if filter is None else filter)
        read = how_read.read
        out = np.zeros((d.shape[0], self.levels[0].channels))
        for k in np.unique(idx[wts != 0]):
            w = np.where(idx == k, wts, 0.0).sum(axis=1)
            sel = w != 0
            if np.any(sel):
                val = read(self.levels[int(k)], d[sel]).astype(np.float64)
                out[sel] += w[sel, None] * val
        if EXPONENT_BLENDS.get(self.blend).clamp or how_read.clamp:
            np.maximum(out, 0.0, out=out)  # both can undershoot; radiance is ≥ 0
        if self.suns and suns:
            par = np.broadcast_to(np.asarray(roughness if exponent is None else exponent,
                                             dtype=np.float64), lead).reshape(-1)  # fmt: skip
            key = "exponent" if roughness is None else "roughness"
            out += self.sun_term(d, **{key: par})
        return out.astype(np.float32).reshape(lead + (out.shape[-1],))

    def _repr_html_(self) -> str:
        """Notebook display: the level strip (:func:`envmap.view.notebook.mipchain_repr_html`)."""
        from ..view.notebook import mipchain_repr_html

        return mipchain_repr_html(self)


# ---- building -------------------------------------------------------------------------
#: a chain's sun holds at least this share of the map's luminance flux (``sun="auto"`` /
#: ``"on"``): 1 %, below :func:`~envmap.prefilter.sun.extract_sun`'s 10 % — a 1° sun at
#: 300 × the sky holds 2.2 % of a 512 × 256 map's flux, yet with the sun off lookups
#: within 15° of it were 40 % off at n = 181 (1.8 % with it split out)
SUN_MIN_FLUX_SHARE = 0.01


def _suns_off(em: EnvMap) -> tuple[tuple[DirectionalLight, ...], EnvMap]:
    return (), em


def _suns_auto(em: EnvMap) -> tuple[tuple[DirectionalLight, ...], EnvMap]:
    return extract_suns(em, min_flux_share=SUN_MIN_FLUX_SHARE, disk="peak")


def _suns_on(em: EnvMap) -> tuple[tuple[DirectionalLight, ...], EnvMap]:
    suns, res = extract_suns(em, min_flux_share=SUN_MIN_FLUX_SHARE, disk="peak")
    if not suns:
        raise UsageError(
            "sun='on': the map has no compact sun (a region of ≤ 0.02 sr above 1 % of the "
            f"peak luminance holding ≥ {SUN_MIN_FLUX_SHARE:.0%} of the flux); use sun='auto' "
            "or 'off'"
        )
    return suns, res


#: ``sun=`` modes of :func:`build_mipchain`: name → ``em → (suns (world frame), residual)``
SUN_MODES: Registry = Registry("sun mode")
SUN_MODES.add("off", _suns_off)
SUN_MODES.add("auto", _suns_auto)
SUN_MODES.add("on", _suns_on)
#: default ``sun=`` of :func:`build_mipchain`: ``off``, so that by default the levels hold
#: the whole map (what engines reading the files, and the cmft-compatible per-texel
#: accuracy, expect); ``auto`` makes :meth:`MipChain.lookup` far more accurate near a
#: sun (docs/prefilter.md, "Chains with an analytic sun") and is what
#: :func:`envmap.shading.prepare_environment` uses
DEFAULT_SUN = "off"


def _to_level_frame(em: EnvMap, sun: DirectionalLight) -> DirectionalLight:
    """``sun`` (world frame) in ``em``'s own frame (``world_from_probe⁻¹``)."""
    from dataclasses import replace

    d = np.asarray(em.world_from_probe, dtype=np.float64).T @ np.asarray(sun.direction)
    return replace(sun, direction=tuple(float(x) for x in d))


def _equivalent_cube_size(em: EnvMap) -> int:
    """Face size of a cube map with as many texels as ``em`` has valid ones."""
    return max(1, int(round(math.sqrt(int(em.valid.sum()) / 6.0))))


#: methods whose runner needs a cube-map source (``cube``; ``auto``, whose cheapest
#: candidate is ``cube``): a non-cube input is resampled once to a working cube map
#: (``filter='area'``, :func:`working_cube_size`) when the target is a cube map.  Every
#: other method, and these for a cube-map input, filter every level from the input itself.
CUBE_SOURCE_METHODS = frozenset({"cube", "auto"})

#: texels of the working cube's face centre per HWHM of the chain's narrowest lobe
#: (:func:`working_cube_size`; accuracy cost measured in docs/prefilter.md, "The working
#: cube of a non-cube input")
WORKING_TEXELS_PER_HWHM = 3.0


def working_cube_size(
    em: EnvMap,
    narrowest: float | None,
    size: int | None,
    texels_per_hwhm: float | None = None,
) -> int:
    """Face size of the cube map a non-cube input is resampled to for a chain.

    ``min(N_eq, max(N_0, ⌈k / tan(θ½/2)⌉))``: as fine as the narrowest level needs —
    its lobe's HWHM θ½ (§3.2, Phong lobe exponent ``narrowest``) spans ``k =
    texels_per_hwhm`` face-centre texels (default :data:`WORKING_TEXELS_PER_HWHM`) —
    never coarser than the chain's level 0 (``N_0 = size``) and never finer than the
    input (``N_eq``, the cube of as many texels as ``em`` has valid ones).
    ``narrowest=None`` or ``size=None`` (or ``k = ∞``): ``N_eq``.  Modelling no more
    than the levels need is also the fast path: every level costs ∝ the working cube's
    texels, and its 24 rotated copies (:mod:`envmap.prefilter.cubesym`) take 72 bytes
    per texel.
    """
    eq = _equivalent_cube_size(em)
    k = WORKING_TEXELS_PER_HWHM if texels_per_hwhm is None else float(texels_per_hwhm)
    if narrowest is None or size is None or not math.isfinite(k):
        return eq
    half = float(phong_hwhm(narrowest)) / 2.0
    need = math.ceil(k / math.tan(half)) if half > 0 else eq
    return int(min(eq, max(int(size), need)))


def chain_source(
    em: EnvMap,
    method: str,
    to: str | projections.Projection,
    *,
    narrowest: float | None = None,
    size: int | None = None,
) -> EnvMap:
    """The source every level of a chain is filtered from: the input ``em`` itself, or —
    for :data:`CUBE_SOURCE_METHODS` with a non-cube input and a cube target — ``em``
    resampled to the working cube of :func:`working_cube_size` (``narrowest``: the
    largest Phong lobe exponent of the chain's filtered levels, ``size``: its ``N_0``;
    without them, as many texels as the input).  ``method``: a (canonical) method name."""
    proj = projections.get(to)
    if em.projection.name == "cubemap" or method not in CUBE_SOURCE_METHODS:
        return em
    if proj.name != "cubemap":
        return em
    from ..sampling.maps import MAP_CACHE

    # one-shot: neither the area plan nor the input's atlases and mip pyramid are kept
    # (a view of the same pixels carries the derived caches and is dropped here)
    with MAP_CACHE.bypass():
        view = EnvMap(em.pixels, em.projection, em.meta)
        return view.to("cubemap", size=working_cube_size(em, narrowest, size), filter="area")


def _ggx_levels(m_count: int) -> tuple[list[float], list[float], list[float]]:
    """Per level: perceptual roughness, equal-width Phong and Blinn exponents."""
    from .ggx import level_roughness

    r = [float(level_roughness(m, m_count)) for m in range(m_count)]
    blinn = [2.0 / max(x * x, 1e-3) ** 2 - 2.0 for x in r]
    return r, [b / 4.0 for b in blinn], blinn


def build_mipchain(
    em: EnvMap,
    lobe: str = "phong",
    levels: int | str | None = None,
    size: int | None = None,
    to: str = "cubemap",
    gloss_scale: float = 10.0,
    gloss_bias: float = 1.0,
    method: str = "auto",
    *,
    sun: str | None = None,
    tolerance: float | None = None,
    exponent_range: tuple[float, float] | None = None,
    show_progress: bool | None = False,
) -> MipChain:
    """Prefilter ``em`` into a §3.5 mip chain.

    Parameters
    ----------
    em : EnvMap
        Source radiance.
    lobe : str
        Lobe name (``phong``, ``phongbrdf``, ``blinn_phong``, ``blinnbrdf``, ``cosine``,
        ``ggx``).
    levels : int or "auto", optional
        ``M``; default ``floor(log2 N_0) + 1`` (down to one texel) — the fixed,
        cmft-compatible chain (sizes ``N_0 >> m``, material exponents of §3.5, read
        bilinearly and blended between two levels, what engines do).  ``"auto"``: the
        chain :func:`~envmap.prefilter.design.plan_chain` designs for ``tolerance``
        (Phong-type lobes, cube-map levels): exponent ladder and per-level face sizes
        chosen by the lobe, levels read by Catmull–Rom and blended cubically in the
        exponent, suns analytic (``sun`` defaults to ``auto``), the choice and the
        predicted error in :attr:`MipChain.design`.
    size : int, optional
        ``N_0``; default the input's (:attr:`EnvMap.size`).  With ``levels="auto"``:
        the largest face size any level may have (default: none).
    to : str
        Projection of the levels.
    gloss_scale, gloss_bias : float
        ``s`` and ``b`` of §3.5 (Phong-type lobes).
    method : str
        Filter method (:data:`PREFILTER_METHODS`), default ``auto``: ``brute`` (direct discrete
        integral, the reference: level 0 of a 6×256² chain from a 6×256² input is
        estimated at ~3000 s, docs/prefilter.md), ``sh``
        (frequency space, for wide lobes; capped order for narrow ones) or ``fis``
        (filtered importance sampling, 64 samples) or ``spatial`` (sparse lobe-truncated
        kernel over the texels inside the cut-off cone, ε = 1e-4) or ``cube`` (cube →
        cube, the cut-off integral with the cube's 24-fold symmetry, ε = 1e-5,
        :mod:`envmap.prefilter.cubesym`) or ``auto`` (per level the cheapest of those
        predicted to meet 1e-3, :mod:`envmap.prefilter.planner`).  ``ggx`` supports
        ``brute``, ``fis``, ``cube`` and ``auto`` (:data:`GGX_METHODS`).
    tolerance : float, optional
        ``levels="auto"`` only: the largest relative lookup error asked for (default
        :data:`~envmap.prefilter.design.DEFAULT_TOLERANCE`, 1e-2).
    exponent_range : (float, float), optional
        ``levels="auto"`` only: material exponents the levels span (default 1 … 2048).
    sun : str
        :data:`SUN_MODES`: ``off`` (default, :data:`DEFAULT_SUN`; ``auto`` with
        ``levels="auto"``) filters the whole map;
        ``auto`` splits the compact suns out with
        :func:`~envmap.prefilter.sun.extract_suns` when there are any (a region of
        ≤ 0.02 sr above 1 % of the peak luminance with ≥ 1 % of the luminance flux,
        :data:`SUN_MIN_FLUX_SHARE`, at most 4), filters only the residual and keeps the suns in
        :attr:`MipChain.suns` for :meth:`MipChain.lookup` (each sun a uniform disk of
        its flux at the region's peak radiance, ``disk="peak"``); ``on`` the same but a
        map without such a sun is an error.  A chain with suns is only complete through
        :meth:`MipChain.lookup`: its level images lack the suns.
    show_progress : bool or None
        A progress bar over the levels (``None``: only on a terminal,
        :func:`envmap.progress.progress`).

    Notes
    -----
    Every level is filtered from the **full-resolution** input (:func:`chain_source`): the
    input itself, or, for :data:`CUBE_SOURCE_METHODS` (``cube``, ``auto``) with a non-cube
    input and a cube target, the input resampled once to a working cube map as fine as the
    narrowest level needs (:func:`working_cube_size`: 3 texels per HWHM, never below ``N_0``
    nor above as many texels as the input; 2048×1024 → 6×256² for the default 9-level 6×256²
    chain, docs/prefilter.md "The working cube of a non-cube input" for its accuracy cost).
    Otherwise no level is filtered from a downsampled source, so no reduction error is added
    to the method's own (docs/prefilter.md, "Every level from the full-resolution source":
    the old area reduction at 4 texels per HWHM,
    :func:`~envmap.prefilter.lobes.source_size_for`, put a 2° sun's n = 1 level 4.7e-2
    off; measured there, per method, each method's own error against the
    full-resolution integral).  The cost stays that of level 0: level ``m`` has ``4^{-m}``
    of its targets, so a ``T·S`` method (``brute``) costs at most 4/3 of level 0 for the
    whole chain.  Levels whose lobe is narrower than the input allows fall back to the
    discrete kernel normalisation (``auto`` rule of
    :func:`~envmap.prefilter.brute.prefilter_brute`).  A ``ggx`` chain's level 0 (roughness
    0) is the input resampled, as in Filament's cmgen.
    """
    from ..progress import progress

    if isinstance(levels, str):
        if levels != "auto":
            raise UsageError(f"levels must be an integer or 'auto', got {levels!r}")
        return _build_auto(em, lobe, size, to, method, sun or "auto", tolerance,
                           exponent_range, show_progress)  # fmt: skip
    if tolerance is not None or exponent_range is not None:
        raise UsageError("tolerance and exponent_range apply to levels='auto' only")
    sun = DEFAULT_SUN if sun is None else sun
    lob = get_lobe(lobe)
    ggx = lob.kind == "ggx"
    registry = GGX_METHODS if ggx else PREFILTER_METHODS
    run = registry.get(method)
    split = SUN_MODES.get(sun)
    proj = projections.get(to)
    n0 = int(em.size if size is None else size)
    if n0 < 1:
        raise UsageError(f"size must be ≥ 1, got {n0}")
    m_count = int(levels) if levels is not None else int(math.floor(math.log2(n0))) + 1
    if m_count < 1:
        raise UsageError(f"levels must be ≥ 1, got {m_count}")
    rough = None
    if ggx:
        rough, ns, h = _ggx_levels(m_count)
    else:
        h = [level_material_exponent(m, m_count, gloss_scale, gloss_bias) for m in range(m_count)]
        ns = [float(lob.conv(x)) for x in h]
    suns, em = split(em)
    suns = tuple(_to_level_frame(em, s) for s in suns)
    filtered = [ns[m] for m in range(m_count) if not (ggx and rough[m] ** 2 < 1e-6)]
    src = chain_source(
        em,
        registry.canonical(method),
        proj,
        narrowest=max(filtered, default=None),
        size=n0,
    )
    out = []
    bar = progress(range(m_count), desc="prefilter", unit="level", enabled=show_progress)
    for m in bar:
        n = ns[m]
        tsize = max(1, n0 >> m)
        if ggx and rough[m] ** 2 < 1e-6:
            lv = em.to(proj, size=tsize, filter="area").add_provenance(
                "ggx roughness 0: the input resampled (mirror)"
            )
        else:
            lv = run(src, rough[m] if ggx else n, proj, tsize)
        par = f"r={rough[m]:.4g}" if ggx else f"h={h[m]:g}"
        out.append(lv.add_provenance(f"mip level {m}/{m_count} lobe={lob.name} {par}"))
    return MipChain(tuple(out), lob.name, tuple(ns), tuple(h), float(gloss_scale),
                    float(gloss_bias), None if rough is None else tuple(rough),
                    suns)  # fmt: skip


def _level_cube(src: EnvMap, n: float, size: int, plan) -> EnvMap:
    from .cubesym import prefilter_cube

    return prefilter_cube(src, n, size, eps=plan.eps, normalization="analytic",
                          block_dtype=np.dtype(plan.block_dtype).type)  # fmt: skip


def _level_tiled(src: EnvMap, n: float, size: int, plan) -> EnvMap:
    from .tiled import prefilter_tiled

    return prefilter_tiled(src, n, "cubemap", size, eps=plan.eps)


#: how a ``levels="auto"`` chain filters a level (:attr:`ChainDesign.method`):
#: name → ``(source, Phong n, face size, design) → level``; both exact to the lobe
#: cut-off ``design.eps`` over the source they are given
LEVEL_FILTERS: Registry = Registry("auto-chain level filter")
LEVEL_FILTERS.add("cube", _level_cube)
LEVEL_FILTERS.add("tiled", _level_tiled)


def _build_auto(em, lobe, size, to, method, sun, tolerance, exponent_range, show_progress):
    """``levels="auto"`` of :func:`build_mipchain`."""
    from ..progress import progress
    from . import design as dz

    lob = get_lobe(lobe)
    if projections.get(to).name != "cubemap":
        raise UsageError(f"levels='auto' builds cube-map levels, not {to}")
    if method != "auto":
        raise UsageError("levels='auto' chooses each level's method itself (method='auto')")
    tol = dz.DEFAULT_TOLERANCE if tolerance is None else float(tolerance)
    rng = dz.DEFAULT_EXPONENT_RANGE if exponent_range is None else tuple(exponent_range)
    suns, res = SUN_MODES.get(sun)(em)
    suns = tuple(_to_level_frame(res, s) for s in suns)
    cube_in = res.projection.name == "cubemap"
    plan = dz.plan_chain(
        lob.name, tol, exponent_range=rng, source_texels=int(res.valid.sum()),
        cube_source=cube_in, channels=res.channels, max_size=size,
    )  # fmt: skip
    m_count = len(plan.sizes)
    # wide levels of a cube input from its reduced copies (ChainDesign.source_sizes)
    from ..threads import threads
    from .reduced import ReducedSources
    from .tiled import _one_blas_thread

    sources = ReducedSources(res)
    filt = LEVEL_FILTERS.get(plan.method)

    def make(m: int) -> EnvMap:
        n, n_face = plan.lobe_exponents[m], plan.sizes[m]
        if plan.source_sizes is None:
            lv = filt(res, n, n_face, plan)
        else:
            kind = None if plan.source_kinds is None else plan.source_kinds[m]
            lv = sources.level(filt, n, n_face, plan.source_sizes[m], plan, kind)
        return lv.add_provenance(
            f"mip level {m}/{m_count} lobe={lob.name} h={plan.material_exponents[m]:.6g} "
            f"(levels=auto, tolerance {tol:g}, predicted {plan.predicted_error:.2g})")  # fmt: skip

    # the levels are independent: on envmap's threads (numpy and BLAS release the GIL;
    # one BLAS thread each), sharpest (dearest) first; the sources are made once, under
    # ReducedSources' lock
    workers = max(1, min(threads(), m_count))
    with progress(total=m_count, desc="prefilter", unit="level", enabled=show_progress) as bar:
        if workers == 1:
            out = []
            for m in range(m_count):
                out.append(make(m))
                bar.update(1)
        else:
            from concurrent.futures import ThreadPoolExecutor

            with _one_blas_thread(), ThreadPoolExecutor(workers) as pool:
                futs = [pool.submit(make, m) for m in range(m_count)]
                for f in futs:
                    f.add_done_callback(lambda _f: bar.update(1))
                out = [f.result() for f in futs]
    return MipChain(tuple(out), lob.name, plan.lobe_exponents, plan.material_exponents,
                    plan.gloss_scale, plan.gloss_bias, None, suns, interpolation=plan.interpolation,
                    blend=plan.blend, design=plan.as_dict())  # fmt: skip


# ---- suns in files --------------------------------------------------------------------
def suns_to_json(chain: MipChain) -> list[dict[str, Any]]:
    """The chain's suns as JSON values: ``direction`` (levels' frame), ``solid_angle``
    (sr) and ``color`` (``C_L = E⊥/π`` per channel) — what is read back, exactly (float
    reprs) — and, informational, ``radius`` (rad), ``radiance`` and ``flux_share``."""
    shares = chain.sun_flux_shares()
    return [{"direction": list(s.direction), "solid_angle": s.solid_angle,
             "color": list(s.color), "radius": float(cap_radius(s.solid_angle)),
             "radiance": [float(x) for x in s.radiance], "flux_share": f}
            for s, f in zip(chain.suns, shares, strict=True)]  # fmt: skip


def suns_from_json(entries: Any) -> tuple[DirectionalLight, ...]:
    """Inverse of :func:`suns_to_json` (``None`` or absent: no suns)."""
    if entries is None:
        return ()
    if not isinstance(entries, list):
        raise ValueError(f"suns must be a list, got {type(entries).__name__}")
    return tuple(
        DirectionalLight(
            tuple(float(x) for x in e["direction"]),
            tuple(float(x) for x in e["color"]),
            True,
            float(e["solid_angle"]),
        )  # fmt: skip
        for e in entries
    )


def lookup_fields(chain: MipChain) -> dict[str, Any]:
    """How the chain is read (:attr:`MipChain.interpolation`, :attr:`~MipChain.blend`)
    and its ``levels="auto"`` design, for the files (left out where they are the fixed
    chain's defaults, so old readers and old files agree)."""
    out: dict[str, Any] = {}
    if chain.interpolation != "bilinear":
        out["interpolation"] = chain.interpolation
    if chain.blend != "linear":
        out["blend"] = chain.blend
    if chain.design is not None:
        out["design"] = chain.design
    return out


def lookup_fields_from(entries: dict[str, Any]) -> dict[str, Any]:
    """Inverse of :func:`lookup_fields`: keyword arguments of :class:`MipChain`."""
    return {
        "interpolation": str(entries.get("interpolation", "bilinear")),
        "blend": str(entries.get("blend", "linear")),
        "design": entries.get("design"),
    }


# ---- files ----------------------------------------------------------------------------
def _chain_owns(name: str) -> bool:
    """Whether ``name`` in a chain folder is a chain's (levels, manifest, their
    temporaries from earlier versions): only such folders are replaced."""
    import re

    return (
        name == MANIFEST
        or re.fullmatch(
            r"level_\d+\.exr|\.level_\d+\.(tmp-[0-9a-f]{8}|envmap-tmp-\d+-[0-9a-f]{8})\.exr"
            r"|manifest\.json\.tmp",
            name,
        )
        is not None
    )


def save_mipchain(
    chain: MipChain,
    folder: str | os.PathLike,
    layout: str = "hstrip",
    force: bool = False,
    input_paths: Any = (),
) -> list[str]:
    """Write ``level_00.exr`` … (float EXR, cube maps in ``layout``) and ``manifest.json``.

    The folder is written as a unit (:func:`envmap.hdr.atomic._write_folder_atomically`):
    everything goes into a temporary sibling folder that is renamed into place when
    complete, so a reader never sees part of a chain.  Its parent folder must exist.
    An existing chain is replaced only with ``force``; a folder holding anything but a
    chain's files is never replaced, nor one that holds an input (``input_paths``).

    Returns the files written (levels, then the manifest).
    """
    from .. import save
    from ..hdr.atomic import _text_job, _write_folder_atomically

    cube = chain.projection.image_ndim == 3
    lay = layout if cube else None

    def fill(tmp: str) -> list[str]:
        written, entries = [], []
        for m, lv in enumerate(chain.levels):
            name = f"level_{m:02d}.exr"
            written += save(lv, Path(tmp) / name, layout=lay, dtype="float")
            entries.append({"file": name, "size": lv.size, "exponent": chain.lobe_exponents[m],
                            "material_exponent": chain.material_exponents[m]})  # fmt: skip
            if chain.roughness is not None:
                entries[-1]["roughness"] = chain.roughness[m]
        manifest: dict[str, Any] = {
            "format": "envmap-mipchain",
            "version": MANIFEST_VERSION,
            "lobe": chain.lobe,
            "projection": chain.projection.name,
            "layout": lay,
            "gloss_scale": chain.gloss_scale,
            "gloss_bias": chain.gloss_bias,
            "levels": entries,
        }
        if chain.suns:
            manifest["suns"] = suns_to_json(chain)
        manifest.update(lookup_fields(chain))
        man_path = os.path.join(tmp, MANIFEST)
        _text_job(json.dumps(manifest, indent=2) + "\n")(man_path)
        return [str(p) for p in written] + [man_path]

    nbytes = sum(int(lv.pixels.nbytes * 1.1) + 64 * 1024 for lv in chain.levels)
    return _write_folder_atomically(
        os.fspath(folder),
        fill,
        force=force,
        inputs=[os.fspath(x) for x in input_paths],
        owns=_chain_owns,
        marker=MANIFEST,
        nbytes=nbytes,
    )


def load_mipchain(folder: str | os.PathLike) -> MipChain:
    """Read a chain written by :func:`save_mipchain` (float EXR: lossless)."""
    from .. import load

    man_path = Path(folder) / MANIFEST
    try:
        man = json.loads(man_path.read_text(encoding="utf-8"))
        entries = man["levels"]
        opts = {"layout": man["layout"]} if man.get("layout") else {}
        lv = [load(Path(folder) / e["file"], man["projection"], **opts) for e in entries]
        return MipChain(
            tuple(lv),
            str(man["lobe"]),
            tuple(float(e["exponent"]) for e in entries),
            tuple(float(e.get("material_exponent", math.nan)) for e in entries),
            float(man["gloss_scale"]),
            float(man["gloss_bias"]),
            tuple(float(e["roughness"]) for e in entries) if "roughness" in entries[0] else None,
            suns_from_json(man.get("suns")),
            **lookup_fields_from(man),
        )
    except (OSError, KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, UsageError | InputFileError):
            raise
        raise InputFileError(f"{man_path}: not a readable mip-chain manifest ({exc})") from exc
