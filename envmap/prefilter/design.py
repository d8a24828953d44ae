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
* **filtering** — each level against the full-resolution integral: the lobe cut-off
  ε and float32 kernel blocks (``FILTER_SHARE`` of the tolerance: ε = ``EPS_PER_TOL``·T,
  :func:`cutoff_eps`) plus, for a cube-map input, the reduced source of the wide levels:
  ``e_src ≈ C_SRC / k_s^P_SRC`` with ``k_s`` face-centre texels of the source per lobe
  HWHM (:func:`source_size`).

Every level is filtered to the lobe cut-off ε from the input's own texels — by
:func:`~envmap.prefilter.cubesym.prefilter_cube` for a cube-map input, by
:func:`~envmap.prefilter.tiled.prefilter_tiled` for any other — or, for a cube-map
input and a lobe at least ``k_s`` source texels wide, from the input's 2^j × 2^j box
average (:func:`~envmap.prefilter.reduced.reduce_cube`: each coarse texel the exact
flux of the fine ones it covers), not from a resampled copy, whose point sum is off by
up to 6e-2 even at n = 10 on a real probe (a Catmull–Rom or area copy on a cube of as
many texels; the copy cannot keep a sub-texel bright spot's weight).  The box average
keeps the flux where it was to within a coarse texel, so its error falls with ``k_s``:
measured on esplanade's residual (6×256², four suns out, max/mean 1.3e3) at the texel
centres of levels n = 8 … 512 (max over texels, float32 blocks against the
full-resolution float64 filter): 5.9e-2 (k_s = 3.3), 1.2e-2 (6.6), 2.3e-3 (13),
3.5e-4 (26) — ``e_src = 1.1 / k_s^2.4``.  Each level costs (its targets) × (source
texels in its cut-off cone), so a reduced level costs ∝ k_s² n and the chain's wide
levels become nearly free; the levels sharp enough to need the whole source cost about
the same each (LEVEL_COSTS).

The sun's cap quadrature (64-point Gauss–Legendre over the cap,
:func:`~envmap.prefilter.sun.sun_lobe_integral`) is exact to ≈ 1e-4 and is reported
separately.  :func:`plan_chain` picks the ladder (ρ) and, level by level, the size
(k) and source (the input, a box or a moment source) of least predicted build cost
whose direction and source errors fit what the blend and the filtering leave of the
tolerance (``T − e_exp − FILTER_SHARE·T``), and records the choice and the prediction
in :attr:`MipChain.design`.
"""

from __future__ import annotations

import functools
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
#: error of each level's own filtering (cut-off and float32 blocks): the planner asks
#: the level methods for this share of the tolerance
FILTER_SHARE = 0.1
#: the lobe cut-off ε per unit tolerance (:func:`cutoff_eps`).  Measured on esplanade's
#: residual at n = 2048 (6×256², texel centres, relative to max(value, 1e-3 × mean)):
#: the cut-off costs ≈ 60–100 ε (6.2e-4 at ε = 1e-5, 1.05e-2 at 1e-4: the lobe mass
#: beyond θ_ε lands on texels up to 1e3 × the mean), so ε = 5e-4·T keeps it under half
#: the filtering share (5e-4 at T = 1e-2; ε = 5e-6 there, 1e-6 before)
EPS_PER_TOL = 5e-4
#: float32 kernel blocks: a weight is off by ≲ n·1.2e-7 (cube method, cubesym.cube_filter);
#: used where that stays under half the filtering share at the chain's sharpest level
FLOAT32_WEIGHT_ERROR = 1.2e-7
#: e_src = C_SRC / k_s^P_SRC: the reduced source's error (:mod:`~envmap.prefilter.reduced`:
#: measured 3.0e-2, 4.7e-3, 9.3e-4, 1.4e-4 at k_s ≈ 3.3, 6.6, 13, 26 on esplanade's
#: 6×256² residual, 1.4e-2 at 4.7 on its 6×64² one; the law passes above each)
C_SRC = 0.7
P_SRC = 2.5
#: source texels per lobe HWHM the planner considers for the reduced sources of a
#: cube-map input (``inf``: every level from the whole input)
SOURCE_TEXELS_PER_HWHM = (8.0, 12.0, 16.0, 24.0, 32.0, math.inf)
#: e_mom = C_MOM / k_m^P_MOM: a level from the moment source
#: (:func:`~envmap.prefilter.reduced.moment_source` of the hot-capped rest, the hot
#: texels summed exactly within the cut-off), ``k_m`` its face-centre texels per lobe
#: HWHM.  Measured on esplanade's 6×256² cube, with its suns in the map and with them
#: out (1500 texel centres of each level against the full-resolution float64 sum):
#: 2.7e-4 at k_m = 2.64 (n = 203 from 64²), 1.4e-4 at 3.33 (n = 128 from 64²), 3.1e-4
#: at 2.66 (n = 50 from 32²), 5e-5 at 4.7 (n = 16 from 32²), 4.3e-5 at 4.2 (n = 5 from
#: 16²) (the box average of the same sources: 7.7e-2 … 2.9e-1 with the suns in,
#: 1.4e-2 … 6.5e-2 out; the moments without the hot split: up to 8.5e-3 with the suns
#: in).  Down to k_m = 1.25 (the same measure, suns in and out, 64², 32², 16² and 8²
#: sources, levels at the planner's k = 3 sizes): err·k_m⁴ = 1.2e-2 … 2.6e-2 at
#: k_m = 1.25 … 2.64 (5.3e-3 … 9.3e-3 at k_m = 1.25, 3.0e-3 … 4.7e-3 at 1.5,
#: 7.6e-4 … 1.6e-3 at 2) — fourth order there; the law passes above each by ≥ 1.15×
C_MOM = 0.03
P_MOM = 4.0
#: moment-source texels per HWHM the planner considers (``inf``: no moment sources;
#: none under 1.25, the smallest measured)
MOMENT_TEXELS_PER_HWHM = (1.25, 1.5, 1.75, 2.0, 2.25, 2.5, 3.0, 3.5, 4.0, 5.0, math.inf)
#: moment sources for lobes this sharp or sharper (below, ``K''`` of the horizon kink
#: grows without bound as n → 1; the box average with the hot split serves there)
MOMENT_MIN_EXPONENT = 4.0
#: the smallest reduction of a moment source (a 2× one costs about a full level: six
#: weight and moment blocks for a quarter of the pairs, measured 0.71 vs 0.85 s)
MOMENT_MIN_FACTOR = 4
#: cost of a moment-source pair relative to a plain one: 6.5–8× the float32 pair of a
#: level from the full input (esplanade 6×256² at T = 1e-2, levels n = 181 … 512 from
#: its 4× moment source against n = 512 … 1722 from the input; CPU s per model unit,
#: once the plain blocks took ln c from its series and their sources without a KD-tree)
MOMENT_PAIR_COST = 7.0
#: default material-exponent range of an auto chain (lookups outside clamp to the end
#: levels; the sun term still uses the requested exponent)
DEFAULT_EXPONENT_RANGE = (1.0, 2048.0)
DEFAULT_TOLERANCE = 1e-2
#: the ladders and level densities the planner considers
RATIOS = tuple(2.0 ** (1.0 / j) for j in range(1, 9))
TEXELS_PER_HWHM = (2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0, 8.0)
#: fixed cost of a level in the planner's units (:data:`LEVEL_COSTS`: 1e9 ≈ 0.16 s CPU
#: of a level from the full input, measured as above): its setup and the hot texels'
#: term, ≈ 0.01 s for the 16² levels
LEVEL_OVERHEAD = 6e7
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
    predicted_filter: float  #: cut-off and float32 share plus ``predicted_source``
    predicted_error: float
    cost: float
    memory_bytes: int
    interpolation: str = "catmull_rom"
    blend: str = "cubic"
    #: face size of the (box-reduced) source each level is filtered from; ``None``: the
    #: input itself for every level (a non-cube input)
    source_sizes: tuple[int, ...] | None = None
    #: ``k_s``: the reduced sources' face-centre texels per lobe HWHM (``None``: none)
    source_texels_per_hwhm: float | None = None
    predicted_source: float = 0.0  #: the larger of the box and moment sources' errors
    #: per level: ``full`` (the input), ``box`` (box average + hot texels) or ``moments``
    #: (:data:`~envmap.prefilter.reduced.SOURCE_KINDS`); ``None``: the input throughout
    source_kinds: tuple[str, ...] | None = None
    #: ``k_m``: the moment sources' face-centre texels per lobe HWHM (``None``: none)
    moment_texels_per_hwhm: float | None = None
    eps: float = 1e-6  #: the lobe cut-off of every level
    block_dtype: str = "float64"  #: kernel blocks of the ``cube`` levels
    #: each level's face-centre texels per lobe HWHM (``texels_per_hwhm``: the least)
    level_texels_per_hwhm: tuple[float, ...] | None = None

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


@functools.lru_cache(maxsize=4096)
def face_size_for(lobe_exponent: float, texels_per_hwhm: float) -> int:
    """Even cube face size whose face-centre texel (``2/N`` rad) is ``θ½/k`` wide."""
    half = float(phong_hwhm(lobe_exponent))
    n = math.ceil(2.0 * texels_per_hwhm / max(math.tan(half), 1e-9))
    return max(MIN_FACE, n + (n % 2))


def cutoff_eps(tolerance: float) -> float:
    """The lobe cut-off ε of every level of a chain for ``tolerance``: ``EPS_PER_TOL·T``
    (no larger than 1e-4)."""
    return min(1e-4, EPS_PER_TOL * float(tolerance))


@functools.lru_cache(maxsize=4096)
def source_size(lobe_exponent: float, size: int, texels_per_hwhm: float) -> int:
    """Face size of the box-reduced source of a level: ``size`` halved while the coarse
    face-centre texel spans at most ``θ½ / k_s`` (``k_s = texels_per_hwhm``;
    :func:`~envmap.prefilter.lobes.source_size_for`, the same rule), never below 32
    (the n ≈ 1 lobe's kink at the horizon needs texels there); ``inf`` gives ``size``."""
    from .lobes import source_size_for

    s = source_size_for(float(lobe_exponent), int(size), float(texels_per_hwhm))
    while s < 32 and s < size:
        s *= 2
    return s


@functools.lru_cache(maxsize=4096)
def moment_size(lobe_exponent: float, size: int, texels_per_hwhm: float) -> int:
    """Face size of a level's moment source: ``size`` divided by the largest power of
    two (≥ ``MOMENT_MIN_FACTOR``) whose face-centre texel still spans at most
    ``θ½ / k_m`` (``k_m = texels_per_hwhm``); ``size`` itself where none does, where the
    lobe is wider than ``MOMENT_MIN_EXPONENT`` allows or for ``k_m = inf``."""
    n = float(lobe_exponent)
    if not math.isfinite(texels_per_hwhm) or n < MOMENT_MIN_EXPONENT:
        return int(size)
    half = float(phong_hwhm(n))
    s = int(size)
    while s % 2 == 0 and (s // 2) * half / 2.0 >= texels_per_hwhm:
        s //= 2
    return s if s * MOMENT_MIN_FACTOR <= size else int(size)


@functools.lru_cache(maxsize=4096)
def _cutoff(n: float, eps: float) -> float:
    from .lobes import phong_cutoff

    return float(phong_cutoff(n, eps))


def _cube_cost(n: float, size: int, src_texels: int, channels: int, eps: float) -> float:
    """The ``cube`` method: pairs in the cut-off cone widened by its tile dilation, at
    the symmetric BLAS product's work per pair (:mod:`envmap.prefilter.planner`)."""
    theta = min(math.pi, 1.5 * _cutoff(n, eps / 10))
    pairs = 6 * size * size * max(1.0, src_texels * (1 - math.cos(theta)) / 2)
    return pairs * (0.2 * channels + 20 / 24)


def _tiled_cost(n: float, size: int, src_texels: int, channels: int, eps: float) -> float:
    """``prefilter_tiled``: pairs in the cut-off cone widened by the tile, a kernel
    evaluation and ``C`` multiply-adds each."""
    theta = min(math.pi, 1.3 * _cutoff(n, eps))
    pairs = 6 * size * size * max(1.0, src_texels * (1 - math.cos(theta)) / 2)
    return pairs * (channels + 20.0)


#: predicted cost (the planner's units) of one level by each level filter
#: (:data:`~envmap.prefilter.mipchain.LEVEL_FILTERS`): ``(n, face size, source texels,
#: channels, ε) → cost``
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
        The input is a cube map (levels by the ``cube`` method, of face size
        ``√(source_texels/6)``, wide levels from its box averages, :func:`source_size`)
        or not (``tiled``, every level from the input).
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
    eps = cutoff_eps(tol)
    share = FILTER_SHARE * tol
    face = math.isqrt(int(source_texels) // 6) if cube_source else 0
    method = "cube" if cube_source else "tiled"
    level_cost = functools.lru_cache(maxsize=None)(LEVEL_COSTS.get(method))  # per plan
    best = None
    for rho in RATIOS:
        m_count = max(4, math.ceil(span / math.log(rho) - 1e-9) + 1)
        r = math.exp(span / (m_count - 1))
        e_exp = C_EXP * math.log(r) ** 3
        # every level's direction and source errors share what the blend and the
        # filtering leave: a lookup reads neighbouring levels (weights summing to 1), so
        # the largest level's, not their sum
        budget = tol - e_exp - share
        if budget <= 0:
            continue
        hs = [h_hi / r**m for m in range(m_count)]
        ns = [float(lob.conv(h)) for h in hs]
        picks = []
        for n in ns:
            pick = _cheapest_level(n, budget, face, int(source_texels), cube_source, channels,
                                   eps, share, max_size, level_cost)  # fmt: skip
            if pick is None:
                break
            picks.append(pick)
        else:
            cost = sum(p.cost for p in picks)
            if best is None or cost < best[0]:
                best = (cost, r, e_exp, hs, ns, picks)
    if best is None:
        raise UsageError(
            f"no chain meets tolerance {tol:g} within the size cap {max_size}: raise the "
            "tolerance or the cap"
        )
    cost, r, e_exp, hs, ns, picks = best
    kinds = tuple(p.kind for p in picks)
    e_dir = max(p.e_dir for p in picks)
    e_src = max(p.e_src for p in picks)
    total = max(p.e_dir + p.e_src for p in picks) + e_exp + share
    ks = [p.source_k for p in picks if p.kind == "box"]
    km = [p.source_k for p in picks if p.kind == "moments"]
    f32 = cube_source and ns[0] * FLOAT32_WEIGHT_ERROR <= share / 2
    sizes = tuple(p.size for p in picks)
    return ChainDesign(
        tol, (h_lo, h_hi), r, min(p.k for p in picks), tuple(hs), tuple(ns), sizes, method,
        e_dir, e_exp, share + e_src, total, cost, sum(6 * s * s * channels * 4 for s in sizes),
        source_sizes=tuple(p.source_size for p in picks) if cube_source else None,
        source_texels_per_hwhm=min(ks) if ks else None, predicted_source=e_src, eps=eps,
        block_dtype="float32" if f32 else "float64",
        source_kinds=kinds if cube_source else None,
        moment_texels_per_hwhm=min(km) if km else None,
        level_texels_per_hwhm=tuple(p.k for p in picks),
    )  # fmt: skip


@dataclass(frozen=True)
class _LevelPick:
    cost: float
    kind: str
    size: int
    source_size: int
    k: float
    source_k: float
    e_dir: float
    e_src: float


def _cheapest_level(n, budget, face, source_texels, cube_source, channels, eps, share,
                    max_size, level_cost) -> _LevelPick | None:  # fmt: skip
    """The cheapest (face size, source) of the level of Phong exponent ``n`` whose
    direction and source errors stay within ``budget``: ``k`` from
    :data:`TEXELS_PER_HWHM`; for a cube-map input the input itself, its box reduction
    at ``k_s`` (:func:`source_size`) or its moment source at ``k_m``
    (:func:`moment_size`; float32 blocks only, lobes n ≥ ``MOMENT_MIN_EXPONENT``)."""
    srcs = [("full", face, 0.0, 1.0, source_texels, math.inf)]
    if cube_source:
        for ks in SOURCE_TEXELS_PER_HWHM:
            sb = source_size(n, face, ks) if math.isfinite(ks) else face
            if sb < face:
                srcs.append(("box", sb, C_SRC / ks**P_SRC, 1.0, 6 * sb * sb, ks))
        if n * FLOAT32_WEIGHT_ERROR <= share / 2:
            for km in MOMENT_TEXELS_PER_HWHM:
                sm = moment_size(n, face, km)
                if sm < face:
                    srcs.append(("moments", sm, C_MOM / km**P_MOM, MOMENT_PAIR_COST,
                                 6 * sm * sm, km))  # fmt: skip
    tan_half = math.tan(float(phong_hwhm(n)))
    best = None
    for k in TEXELS_PER_HWHM:
        size = face_size_for(n, k)
        e_dir = C_DIR / k**3
        if max_size is not None and size > int(max_size):
            size = int(max_size)
            e_dir = C_DIR * (2.0 / (size * tan_half)) ** 3
        for kind, ss, e_src, factor, texels, sk in srcs:
            if e_dir + e_src > budget:
                continue
            cost = factor * level_cost(n, size, texels, channels, eps) + LEVEL_OVERHEAD
            if best is None or cost < best.cost:
                best = _LevelPick(cost, kind, size, ss, k, sk, e_dir, e_src)
    return best
