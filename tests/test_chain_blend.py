"""Blending two mip levels in exponent (``MipChain.lookup``, issue 13 part 3).

The lookup at an exponent between two levels blends them with
``envmap.prefilter.mipchain.blend_weight``: the blended kernel gets the requested lobe's
spread ``1 − â_1`` (first-order correct), where the old blend was linear in the level
coordinate ``m`` (linear in ``log h``).  References, all written here independently of
the code under test:

* the kernels' spreads by a fine midpoint rule in θ (Phong and Karis' GGX kernel written
  out below);
* the exact filter at the requested exponent: the full-resolution integral over the
  source texels, ``((n+1)/2π) Σ Ω L max(R·d, 0)^n`` (the analytic normalisation, which
  is what every level here uses: each lobe spans ≥ 2 source texels), and for GGX
  ``Σ Ω L K_α(R·d) / I(α)`` with ``I(α) = ∫ K_α dω`` by the midpoint rule;
* the old blend, written here: ``(1 − t)·lookup(h_m0) + t·lookup(h_m1)`` with ``t``
  the fractional level (the lookups at level exponents are the levels themselves).

Relative error: ``|got − ref| / max(ref, 1e-3 × mean radiance)`` per channel (mean
radiance ``Σ Ω L / 4π`` of the source), the largest channel per direction, as in
``test_chain_sun.py``: the floor keeps near-black values from inflating it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from full_res_reference import ggx_kernel, mean_radiance, phong_reference, rel_error, texels

import envmap
import probes_synth as ps
from envmap.prefilter import MipChain
from envmap.prefilter.brute import prefilter_brute
from envmap.prefilter.ggx import prefilter_ggx_brute
from envmap.prefilter.mipchain import blend_weight
from envmap.sampling import sample
from probes_synth.scene import DaylightSky, Scene

SUN_DIR = (0.35, 0.6, 0.55)
#: Phong levels 64, 16, 4, 1 (s = 6, b = 0, M = 4): the narrowest lobe's HWHM (8.4°) spans
#: 2.4 centre texels of a 6×32² source; halfway in log n: 32, 8, 2 (m = 0.5, 1.5, 2.5)
LEVELS = dict(levels=4, gloss_scale=6.0, gloss_bias=0.0)
PHONG_N = (64.0, 16.0, 4.0, 1.0)
HALFWAY = (32.0, 8.0, 2.0)


# ---- independent references --------------------------------------------------------------
_TH = (np.arange(200000) + 0.5) / 200000 * (math.pi / 2)  # midpoint rule on [0, π/2]


def _moments(kernel):
    """(∫ k dω, ∫ (1 − cos θ) k dω) of a radial kernel on the upper hemisphere."""
    w = kernel(np.cos(_TH)) * np.sin(_TH) * 2 * math.pi * (math.pi / 2) / _TH.size
    return float(w.sum()), float(np.sum(w * (1.0 - np.cos(_TH))))


def _ggx_reference(em, dirs, alpha):
    """Σ Ω L K_α(R·d) / ∫ K_α dω over the texels of ``em`` (one α for all)."""
    px, om, d = texels(em)
    total = _moments(lambda c: ggx_kernel(c, alpha))[0]
    return (ggx_kernel(dirs @ d.T, alpha) * om) @ px / total


@pytest.fixture(scope="module")
def probes():
    """A smooth daylight sky (no sun) and probes_synth's sky_sun (0.27° sun at 1e5 × the
    zenith), 6 × 32² cubes."""
    smooth = ps.render_probe(Scene(sky=DaylightSky(SUN_DIR)), "cubemap", 32, samples_per_axis=2)
    sky_sun = ps.render_probe(ps.get_scene("sky_sun"), "cubemap", 32, samples_per_axis=2)
    return {"smooth": smooth, "sky_sun": sky_sun}


# ---- the weights ---------------------------------------------------------------------------
@pytest.mark.parametrize(("n0", "n1", "n"), [(64.0, 16.0, 32.0), (2048.0, 861.0, 1300.0),
                                             (4.0, 1.0, 2.0), (1.0, 0.0, 0.5)])  # fmt: skip
def test_phong_weight_matches_band_one(n0, n1, n):
    """The blended Phong kernel's mean of 1 − cos θ equals the requested lobe's, both by the
    midpoint rule; and the weight is 0 and 1 at the two levels."""
    w = float(blend_weight(n, n0, n1, "phong"))

    def spread(k):
        m0, m1 = _moments(lambda c: (k + 1) / (2 * math.pi) * np.maximum(c, 0.0) ** k)
        return m1 / m0

    blended = (1.0 - w) * spread(n0) + w * spread(n1)
    # measured ≤ 3.0e-9 relative (n = 0.5 between 1 and 0; ≤ 5e-16 for n ≥ 32): the
    # midpoint rule's error; bound 1e-7
    assert abs(blended - spread(n)) <= 1e-7 * spread(n)
    assert float(blend_weight(n0, n0, n1)) == 0.0 and float(blend_weight(n1, n0, n1)) == 1.0


@pytest.mark.parametrize(("r0", "r1", "r"), [(0.134, 0.293, 0.2), (0.5, 1.0, 0.8),
                                             (0.0, 0.134, 0.07), (0.97, 1.0, 0.99)])  # fmt: skip
def test_ggx_weight_matches_band_one(r0, r1, r):
    """As for Phong, with Karis' GGX kernel of α = r² (written out here); r = 0 is a
    mirror (spread 0); r = 0.97 … 1 exercises the quadrature branch near α = 1."""
    w = float(blend_weight(r, r0, r1, "ggx"))

    def spread(rr):
        if rr == 0.0:
            return 0.0
        m0, m1 = _moments(lambda c: ggx_kernel(c, rr * rr))
        return m1 / m0

    blended = (1.0 - w) * spread(r0) + w * spread(r1)
    # measured ≤ 5.0e-8 relative (r = 0.07, α = 4.9e-3: the midpoint rule near the sharp
    # peak; ≤ 2e-10 elsewhere); bound 1e-6
    assert abs(blended - spread(r)) <= 1e-6 * spread(r)


# ---- blend error alone: levels of one size, read at their texel centres ------------------
def _one_size_chain(em):
    lv = [prefilter_brute(em, n, normalization="analytic") for n in PHONG_N]
    return MipChain(tuple(lv), "phong", PHONG_N, PHONG_N, 6.0, 0.0)


def _print(label, e_new, e_old):
    print(f"\n{label}: new max {e_new.max():.3e} median {np.median(e_new):.3e} "
          f"rms {np.sqrt(np.mean(e_new**2)):.3e}; old max {e_old.max():.3e} median "
          f"{np.median(e_old):.3e} rms {np.sqrt(np.mean(e_old**2)):.3e}")  # fmt: skip


def _rms(e):
    return float(np.sqrt(np.mean(e**2)))


def _check(e_new, e_old, bounds, ratios):
    """``e_new``'s max and median under ``bounds``; the new/old ratios of the max, the
    median and the rms under ``ratios``."""
    got = (e_new.max() / e_old.max(), np.median(e_new) / np.median(e_old),
           _rms(e_new) / _rms(e_old))  # fmt: skip
    print(f"  new/old: max {got[0]:.3f} median {got[1]:.3f} rms {got[2]:.3f}")
    assert e_new.max() <= bounds[0] and np.median(e_new) <= bounds[1]
    assert all(g <= r for g, r in zip(got, ratios, strict=True)), got


@pytest.mark.parametrize("name", ["smooth", "sky_sun"])
def test_blend_vs_exact_filter_one_size(probes, name):
    """Levels all 6×32² (brute, from the source itself, the sun left in) read at their own
    texel centres, so the bilinear read is exact and only the exponent blend errs: at
    every texel, at n = 32 and 8 (halfway in log n between levels 64, 16, 4) vs the
    exact filter at n (written here), pooled; new blend vs old.  At n = 2 (between 4
    and 1) both weights are ½."""
    em = probes[name]
    chain = _one_size_chain(em)
    d = em.directions().reshape(-1, 3).astype(np.float64)
    floor = 1e-3 * mean_radiance(em)
    # the exact property: at a level's exponent the lookup is that level's texels
    for m, n in enumerate(PHONG_N):
        np.testing.assert_array_equal(chain.lookup(d, n), sample(chain.levels[m], d))
    e_new, e_old = [], []
    for m, n in enumerate(HALFWAY):
        new = chain.lookup(d, n).astype(np.float64)
        old = 0.5 * (chain.lookup(d, PHONG_N[m]).astype(np.float64)
                     + chain.lookup(d, PHONG_N[m + 1]))  # fmt: skip
        if n == 2.0:  # w = 1/2 both ways between n = 4 and 1: (1/4 − 1/6)/(1/3 − 1/6)
            np.testing.assert_allclose(new, old, rtol=1e-6, atol=0)
            continue
        ref = phong_reference(em, d, np.full(len(d), n))
        _print(f"{name} one size, n={n:g}", rel_error(new, ref, floor), rel_error(old, ref, floor))
        e_new.append(rel_error(new, ref, floor))
        e_old.append(rel_error(old, ref, floor))
    e_new, e_old = np.concatenate(e_new), np.concatenate(e_old)
    _print(f"{name} one size, n = 32 and 8 pooled", e_new, e_old)
    _check(e_new, e_old, *ONE_SIZE[name])


#: {probe: ((max, median) bounds, new/old ratio bounds (max, median, rms))}; measured,
#: pooled over n = 32 and 8 (new / old):
#:   smooth   max 5.68e-2 / 6.30e-2 (0.90), median 1.09e-2 / 1.01e-2 (1.08), rms 0.92
#:   sky_sun  max 0.441 / 0.597 (0.74), median 1.90e-2 / 1.67e-2 (1.14), rms 0.84
#: per n: at n = 32 the new blend is better in max and median (smooth median 5.05e-3 vs
#: 7.86e-3); at n = 8 the smooth median (1.50e-2 vs 1.23e-2) and the sky_sun max (0.321
#: vs 0.290) are worse: band 1 is matched exactly, bands l ≳ 3 would want more of the
#: wide level (docs/prefilter.md, "Blending between levels").  Bounds: 1.2 × the
#: measured max and median; ratios: measured + 0.05 (deterministic inputs; the margin
#: is for BLAS summation order)
ONE_SIZE = {
    "smooth": ((0.068, 0.0131), (0.95, 1.13, 0.97)),
    "sky_sun": ((0.53, 0.0229), (0.79, 1.19, 0.89)),
}


# ---- a chain as built: level sizes halve, random directions --------------------------------
@pytest.mark.parametrize(("name", "sun"), [("smooth", "off"), ("sky_sun", "auto"),
                                           ("sky_sun", "off")])  # fmt: skip
def test_blend_vs_exact_filter_chain(probes, name, sun):
    """``envmap.prefilter`` (``auto``, 6×32² → levels 32², 16², 8², 4² at n = 64, 16, 4,
    1), 2000 random directions at n halfway between levels (32 or 8), vs the
    full-resolution integral (the sun's texels included); the old blend gets the same
    sun term at n."""
    em = probes[name]
    chain = envmap.prefilter(em, "phong", size=32, method="auto", sun=sun, **LEVELS)
    assert chain.lobe_exponents == PHONG_N and bool(chain.suns) == (sun == "auto")
    rng = np.random.default_rng(3)
    d = rng.normal(size=(2000, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    m = rng.integers(0, 2, 2000)
    n = np.asarray(HALFWAY)[m]
    ref = phong_reference(em, d, n)
    new = chain.lookup(d, n).astype(np.float64)
    lo = np.asarray(PHONG_N)[m]
    hi = np.asarray(PHONG_N)[m + 1]
    old = (0.5 * (chain.lookup(d, lo, suns=False).astype(np.float64)
                  + chain.lookup(d, hi, suns=False)) + chain.sun_term(d, n))  # fmt: skip
    floor = 1e-3 * mean_radiance(em)
    e_new, e_old = rel_error(new, ref, floor), rel_error(old, ref, floor)
    _print(f"{name} chain sun={sun}", e_new, e_old)
    _check(e_new, e_old, *CHAIN[name, sun])


#: measured (new / old): smooth, off: max 5.34e-2 / 7.18e-2 (0.74), median 1.078e-2 /
#: 1.096e-2 (0.98), rms 0.81; sky_sun, auto: 5.34e-2 / 7.18e-2 (0.74), 9.10e-3 / 9.18e-3
#: (0.99), rms 0.80; sky_sun, off: 0.397 / 0.644 (0.62), 1.92e-2 / 1.64e-2 (1.17), rms
#: 0.80.  The medians include the direction (bilinear) error of the 8² and 4² levels,
#: which the blend does not change.  Bounds and ratios as ONE_SIZE
CHAIN = {
    ("smooth", "off"): ((0.064, 0.0130), (0.79, 1.03, 0.86)),
    ("sky_sun", "auto"): ((0.064, 0.0110), (0.79, 1.04, 0.85)),
    ("sky_sun", "off"): ((0.48, 0.0231), (0.67, 1.22, 0.85)),
}


# ---- GGX -------------------------------------------------------------------------------
M_GGX = 6
#: Filament's level roughness r_m = 1 − sqrt(1 − m/(M − 1)), M = 6: 0, 0.106, 0.225,
#: 0.368, 0.553, 1; levels 3 … 5 (HWHM 9.9°, 22°, 60°) are resolved by a 6×32² source
GGX_R = tuple(1.0 - math.sqrt(1.0 - m / (M_GGX - 1.0)) for m in range(M_GGX))


@pytest.mark.parametrize("name", ["smooth", "sky_sun"])
def test_ggx_blend_vs_exact_filter_one_size(probes, name):
    """GGX levels 3 … 5 of a 6-level chain (6×32², brute, analytic normalisation; levels
    0 … 2 are never read here and hold the source) at their texel centres; lookups at
    levels 3.5 and 4.5 of Filament's coordinate (r(2 − r) = (m + ½)/(M − 1)) vs
    Σ Ω L K_α / I(α) written here, pooled; new vs old."""
    em = probes[name]
    lv = [em] * 3 + [prefilter_ggx_brute(em, r, normalization="analytic") for r in GGX_R[3:]]
    ns = tuple((2.0 / max(r**4, 1e-6) - 2.0) / 4.0 for r in GGX_R)
    chain = MipChain(tuple(lv), "ggx", ns, tuple(4 * x for x in ns), roughness=GGX_R)
    d = em.directions().reshape(-1, 3).astype(np.float64)
    floor = 1e-3 * mean_radiance(em)
    for k in range(3, M_GGX):
        np.testing.assert_array_equal(chain.lookup(d, roughness=GGX_R[k]), sample(lv[k], d))
    e_new, e_old = [], []
    for k in (3, 4):
        r = 1.0 - math.sqrt(1.0 - (k + 0.5) / (M_GGX - 1.0))
        ref = _ggx_reference(em, d, r * r)
        new = chain.lookup(d, roughness=r).astype(np.float64)
        old = 0.5 * (chain.lookup(d, roughness=GGX_R[k]).astype(np.float64)
                     + chain.lookup(d, roughness=GGX_R[k + 1]))  # fmt: skip
        e_new.append(rel_error(new, ref, floor))
        e_old.append(rel_error(old, ref, floor))
        _print(f"{name} ggx r={r:.3f}", e_new[-1], e_old[-1])
    e_new, e_old = np.concatenate(e_new), np.concatenate(e_old)
    _print(f"{name} ggx pooled", e_new, e_old)
    _check(e_new, e_old, *GGX[name])


#: measured, pooled over levels 3.5 and 4.5 (new / old): smooth max 2.88e-2 / 5.72e-2
#: (0.50), median 8.75e-3 / 9.75e-3 (0.90), rms 0.64; sky_sun (the sun in the levels)
#: max 0.378 / 0.285 (1.33, worse: the GGX tails carry the sun far from it, where the
#: spread-matched blend has more of the wide level's tail than the exact kernel), median
#: 1.60e-2 / 2.40e-2 (0.67), rms 0.83.  Bounds and ratios as ONE_SIZE
GGX = {
    "smooth": ((0.035, 0.0105), (0.55, 0.95, 0.69)),
    "sky_sun": ((0.45, 0.0192), (1.38, 0.72, 0.88)),
}
