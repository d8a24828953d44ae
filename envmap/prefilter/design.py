"""``levels="auto"``: the chain a map needs for a lookup tolerance (issue 13's planner).

A lookup ``MipChain.lookup(R, h)`` of a chain with an analytic sun is the residual's
prefiltered value, read between texel centres (in direction) and between levels (in
exponent), plus the sun's exact cap integral.  Its error against the full-resolution
integral therefore has three parts, each with a model measured on real probes
(docs/prefilter.md, "Designing a chain for a tolerance"; the constants below are those
measurements, rounded up):

* **direction** — Catmull–Rom reads (:mod:`envmap.prefilter.interp`) of a level with
  ``k`` face-centre texels per lobe HWHM θ½(n): ``e_dir ≈ C_DIR / k³``;
* **exponent** — four-level Lagrange interpolation in the lobe spread between levels
  whose material exponents are a ratio ρ apart: ``e_exp ≈ C_EXP · (ln ρ)³``;
Every level is filtered exactly (to the lobe cut-off ε) from the input's own texels:
by :func:`~envmap.prefilter.cubesym.prefilter_cube` for a cube-map input, by
:func:`~envmap.prefilter.tiled.prefilter_tiled` for any other — not from a resampled
copy, whose point sum is off by up to 6e-2 even at n = 10 on a real probe (a
Catmull–Rom or area copy on a cube of as many texels; the copy cannot keep a sub-texel
bright spot's weight).

The sun's cap quadrature (64-point Gauss–Legendre over the cap,
:func:`~envmap.prefilter.sun.sun_lobe_integral`) is exact to ≈ 1e-4 and is reported
separately.  :func:`plan_chain` picks the ladder (ρ) and the sizes (k) of least
predicted build cost whose predicted total stays under the tolerance, and records the
choice and the prediction in :attr:`MipChain.design`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from ..errors import UsageError
from ..registry import Registry
from .lobes import get_lobe, phong_hwhm

#: e_dir = C_DIR / k³ (Catmull–Rom, measured max over 300 directions on esplanade and
#: dawn at n = 4 … 1024: 1.4e-2 at k = 2, 4.7e-3 at k = 3, 2.0e-3 at k = 4)
C_DIR = 0.11
#: e_exp = C_EXP (ln ρ)³ (cubic blend in the spread; measured 7.0e-2 at ρ = 2 on dawn)
C_EXP = 0.21
#: error of each level's own filtering: the planner asks the level methods for this
#: share of the tolerance
FILTER_SHARE = 0.1
#: default material-exponent range of an auto chain (lookups outside clamp to the end
#: levels; the sun term still uses the requested exponent)
DEFAULT_EXPONENT_RANGE = (1.0, 2048.0)
DEFAULT_TOLERANCE = 1e-2
#: the ladders and level densities the planner considers
RATIOS = tuple(2.0 ** (1.0 / j) for j in range(1, 9))
TEXELS_PER_HWHM = (2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0, 8.0)
#: no level coarser than this face size: the n ≈ 1 lobe's kink at the horizon makes
#: interpolation first order there (4.7e-2 bilinear at 12 texels per face)
MIN_FACE = 16


@dataclass(frozen=True)
class ChainDesign:
    """What :func:`plan_chain` chose and what it predicts (JSON-able via :meth:`as_dict`)."""

    tolerance: float
    exponent_range: tuple[float, float]
    ratio: float
    texels_per_hwhm: float
    material_exponents: tuple[float, ...]
    lobe_exponents: tuple[float, ...]
    sizes: tuple[int, ...]
    method: str  #: how every level is filtered: ``cube`` (cube input) or ``tiled``
    predicted_direction: float
    predicted_exponent: float
    predicted_filter: float
    predicted_error: float
    cost: float
    memory_bytes: int
    interpolation: str = "catmull_rom"
    blend: str = "cubic"

    @property
    def gloss_scale(self) -> float:
        return math.log2(self.material_exponents[0] / self.material_exponents[-1])

    @property
    def gloss_bias(self) -> float:
        return math.log2(self.material_exponents[-1])

    def as_dict(self) -> dict:
        out = asdict(self)
        out["gloss_scale"], out["gloss_bias"] = self.gloss_scale, self.gloss_bias
        return out


def face_size_for(lobe_exponent: float, texels_per_hwhm: float) -> int:
    """Even cube face size whose face-centre texel (``2/N`` rad) is ``θ½/k`` wide."""
    half = float(phong_hwhm(lobe_exponent))
    n = math.ceil(2.0 * texels_per_hwhm / max(math.tan(half), 1e-9))
    return max(MIN_FACE, n + (n % 2))


def _cube_cost(n: float, size: int, src_texels: int, channels: int) -> float:
    """The ``cube`` method: pairs in the cut-off cone widened by its tile dilation, at
    the symmetric BLAS product's work per pair (:mod:`envmap.prefilter.planner`)."""
    from .cubesym import DEFAULT_EPS
    from .lobes import phong_cutoff

    theta = min(math.pi, 1.5 * float(phong_cutoff(n, DEFAULT_EPS / 10)))
    pairs = 6 * size * size * max(1.0, src_texels * (1 - math.cos(theta)) / 2)
    return pairs * (0.2 * channels + 20 / 24)


def _tiled_cost(n: float, size: int, src_texels: int, channels: int) -> float:
    """``prefilter_tiled``: pairs in the cut-off cone widened by the tile, a kernel
    evaluation and ``C`` multiply-adds each."""
    from .lobes import phong_cutoff
    from .tiled import DEFAULT_EPS

    theta = min(math.pi, 1.3 * float(phong_cutoff(n, DEFAULT_EPS)))
    pairs = 6 * size * size * max(1.0, src_texels * (1 - math.cos(theta)) / 2)
    return pairs * (channels + 20.0)


#: predicted cost (the planner's units) of one level by each level filter
#: (:data:`~envmap.prefilter.mipchain.LEVEL_FILTERS`): ``(n, face size, source texels,
#: channels) → cost``
LEVEL_COSTS: Registry = Registry("level cost")
LEVEL_COSTS.add("cube", _cube_cost)
LEVEL_COSTS.add("tiled", _tiled_cost)


def plan_chain(
    lobe: str,
    tolerance: float = DEFAULT_TOLERANCE,
    *,
    exponent_range: tuple[float, float] = DEFAULT_EXPONENT_RANGE,
    source_texels: int,
    cube_source: bool = True,
    channels: int = 3,
    max_size: int | None = None,
) -> ChainDesign:
    """The cheapest ``levels="auto"`` chain for ``tolerance`` (module notes).

    Parameters
    ----------
    lobe : str
        A Phong-type lobe (:data:`~envmap.prefilter.lobes.LOBES`; not ``ggx``).
    tolerance : float
        Largest relative lookup error asked for, in (0, 0.5].
    exponent_range : (float, float)
        Material exponents ``(h_lo, h_hi)`` the levels span.
    source_texels : int
        Valid texels of the source the levels are filtered from (cost model).
    cube_source : bool
        The input is a cube map (levels by the ``cube`` method) or not (``tiled``).
    max_size : int, optional
        Largest face size allowed (memory cap); the prediction says what it costs.
    """
    lob = get_lobe(lobe)
    if lob.kind != "phong":
        raise UsageError(
            f"levels='auto' designs Phong-type chains; a {lobe} chain uses Filament's "
            "roughness ladder (pass levels=N)"
        )
    tol = float(tolerance)
    if not (0.0 < tol <= 0.5) or not math.isfinite(tol):
        raise UsageError(f"tolerance must be in (0, 0.5], got {tolerance}")
    h_lo, h_hi = (float(x) for x in exponent_range)
    if not (0.0 < h_lo < h_hi) or not math.isfinite(h_hi):
        raise UsageError(f"exponent_range must be 0 < low < high, got {exponent_range}")
    span = math.log(h_hi / h_lo)
    best = None
    for rho in RATIOS:
        m_count = max(4, math.ceil(span / math.log(rho) - 1e-9) + 1)
        r = math.exp(span / (m_count - 1))
        e_exp = C_EXP * math.log(r) ** 3
        hs = [h_hi / r**m for m in range(m_count)]
        ns = [float(lob.conv(h)) for h in hs]
        for k in TEXELS_PER_HWHM:
            e_dir = C_DIR / k**3
            sizes = [face_size_for(n, k) for n in ns]
            if max_size is not None:
                sizes = [min(s, int(max_size)) for s in sizes]
                e_dir = max(
                    C_DIR * (2.0 / (s * math.tan(float(phong_hwhm(n))))) ** 3
                    for s, n in zip(sizes, ns, strict=True)
                )
            e_filter = FILTER_SHARE * tol
            total = e_dir + e_exp + e_filter
            if total > tol:
                continue
            method = "cube" if cube_source else "tiled"
            level_cost = LEVEL_COSTS.get(method)
            cost = sum(
                level_cost(n, s, source_texels, channels) for n, s in zip(ns, sizes, strict=True)
            )
            mem = sum(6 * s * s * channels * 4 for s in sizes)
            cand = ChainDesign(tol, (h_lo, h_hi), r, k, tuple(hs), tuple(ns), tuple(sizes),
                               method, e_dir, e_exp, e_filter, total, cost, mem)  # fmt: skip
            if best is None or cand.cost < best.cost:
                best = cand
    if best is None:
        raise UsageError(
            f"no chain meets tolerance {tol:g} within the size cap {max_size}: raise the "
            "tolerance or the cap"
        )
    return best
