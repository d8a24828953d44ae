"""Every chain level is filtered from the full-resolution source (issue 13, bullet 4).

Probe: a daylight sky with a compact 2°-radius sun at 1000 × the sky's mean radiance
(``probes_synth``), a 6 × 64² cube map; chains of 4 levels at N_0 = 16 with Phong
exponents n = 512, 64, 8, 1 (s = 9, b = 0: the exponents of the issue's table), and
GGX chains of 4 levels (Filament's roughness 0, 0.18, 0.42, 1).

Reference, written here independently of the code under test: the full-resolution
discrete integral at every target texel centre R,

* Phong: ``P(R) = (n+1)/(2π) Σ Ω_i L_i max(R·d_i, 0)^n`` over the *source* texels,
  normalised as :func:`envmap.prefilter.prefilter_brute` documents (analytic unless the
  analytic kernel sum deviates from 1 by more than 1e-2 somewhere; it does not here);
* GGX: ``Σ Ω K_α L / I_α`` with Karis' split-sum kernel written out,
  ``K_α(c) = D(h) max(c, 0)/4``, ``(n·h)² = (1 + c)/2``, and ``I_α = ∫ K_α dω`` by a
  fine midpoint rule in θ (the analytic normalisation of ``prefilter_ggx_brute``).

Relative error per texel: ``|got − ref| / max(ref, 1e-3 × mean radiance)`` per
channel, the largest channel; "terminator" texels are those with ``|R·s| < 0.25`` (s the
sun direction), where the sun's share of a wide lobe changes fastest with R.

The old chain (before this change) filtered ``brute``/``sh``/``fis``/``spatial`` levels
from the source area-downsampled while the lobe HWHM spanned ≥ 4 texels (GGX: ≥ 8 of
the equal-width Phong lobe); :func:`_old_level` rebuilds that source to show the old
levels fail the bounds the new ones meet.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from full_res_reference import ggx_kernel, mean_radiance, texels

import envmap
import probes_synth as ps
from envmap.prefilter import GGX_METHODS, PREFILTER_METHODS
from envmap.prefilter.lobes import source_size_for
from envmap.projections import get as get_projection
from probes_synth.scene import DaylightSky, Scene, Sun

SUN_DIR = np.array([0.35, 0.6, 0.55]) / np.linalg.norm([0.35, 0.6, 0.55])
SRC, SIZE, LEVELS = 64, 16, 4
GLOSS = {"gloss_scale": 9.0, "gloss_bias": 0.0}  # h = 512, 64, 8, 1
CUBE = get_projection("cubemap")


@pytest.fixture(scope="module")
def probe():
    sky = DaylightSky(tuple(SUN_DIR))
    mean = mean_radiance(ps.render_probe(Scene(sky=sky), "cubemap", 16, samples_per_axis=2))
    scene = Scene(sky=sky, sun=Sun.from_degrees(tuple(SUN_DIR), 2.0, tuple(1000.0 * mean)))
    return ps.render_probe(scene, "cubemap", SRC, samples_per_axis=2)


def _targets(size):
    return CUBE.texel_dirs(CUBE.shape(size), np.float64)[0].reshape(-1, 3)


def _phong_reference(em, n, size):
    """((n+1)/2π) Σ Ω L max(R·d, 0)^n at the texel centres of a 6 × size² cube."""
    px, om, d = texels(em)
    c = np.maximum(_targets(size) @ d.T, 0.0)
    with np.errstate(divide="ignore"):
        k = np.exp(n * np.log(c)) * om  # 0^n = 0 for n > 0
    norm = (n + 1.0) / (2.0 * math.pi)
    dev = float(np.max(np.abs(norm * k.sum(axis=1) - 1.0)))
    assert dev <= 1e-2  # the analytic normalisation applies (prefilter_brute's rule)
    return norm * (k @ px)


def _ggx_reference(em, alpha, size):
    """Σ Ω K_α L / ∫ K_α dω at the texel centres (the integral by 4·10⁵ midpoints in θ)."""
    th = (np.arange(400_000) + 0.5) / 400_000 * (math.pi / 2)
    total = 2 * math.pi * np.sum(ggx_kernel(np.cos(th), alpha) * np.sin(th)) * (math.pi / 2) / 4e5
    px, om, d = texels(em)
    k = ggx_kernel(np.clip(_targets(size) @ d.T, -1.0, 1.0), alpha) * om
    return (k @ px) / total


def _errors(lv, ref, floor):
    got = lv.pixels.reshape(-1, lv.channels).astype(np.float64)
    e = (np.abs(got - ref) / np.maximum(ref, floor)).max(axis=1)
    term = np.abs(lv.directions().reshape(-1, 3) @ SUN_DIR) < 0.25
    return float(e.max()), float(e[term].max()) if term.any() else 0.0


def _old_level(em, method, par, n_phong, size, per_hwhm, registry):
    """The level as the old chain built it: from the area reduction of the source."""
    s = source_size_for(n_phong, em.size, per_hwhm)
    src = em if s == em.size else em.to("cubemap", size=s, filter="area")
    return registry.get(method)(src, par, CUBE, size), s


# Per method and level (n = 512, 64, 8, 1): the bound on the new chain's max relative
# error against the full-resolution integral, ≈ 1.5 × the measured value (2 × below 1e-5,
# where float32 storage, ~6e-8, and the cut-off's few 1e-6 dominate).  Every method now
# gets the source itself, so what remains is the method's own error:
#   brute   measured 5.9e-8 / 5.8e-8 / 5.2e-8 / 5.7e-8  (float32 rounding: exact)
#   cube    3.1e-6 / 2.9e-6 / 1.2e-6 / 5.7e-8          (lobe cut-off ε = 1e-5; n = 1 → brute)
#   auto    = cube on every level here
#   spatial 3.5e-4 / 5.3e-4 / 3.7e-4 / 5.7e-8          (cut-off ε = 1e-4; n = 1 keeps all)
#   sh      10.3 / 0.114 / 6.0e-4 / 9.4e-3             (band limit: order capped at 24 is
#           useless at n ≥ 64 next to a 1000× sun — the planner never picks it there)
#   fis     1.47 / 0.60 / 0.38 / 0.27                   (64 samples on mip reads)
PHONG_BOUNDS = {
    "brute": (2e-7, 2e-7, 2e-7, 2e-7),
    "cube": (6e-6, 6e-6, 3e-6, 2e-7),
    "auto": (6e-6, 6e-6, 3e-6, 2e-7),
    "spatial": (5.5e-4, 8e-4, 5.5e-4, 2e-7),
    "sh": (15.0, 0.17, 9e-4, 1.4e-2),
    "fis": (2.2, 0.9, 0.57, 0.41),
}
# The old chains, same levels (printed by the test):
#   brute   n = 8 from 32²: 2.27e-3 (terminator 1.43e-3); n = 1 from 8²: 4.67e-2
#   spatial n = 8 from 32²: 2.27e-3 (1.26e-3);             n = 1 from 8²: 4.67e-2
#   sh      n = 8 from 32²: 2.35e-3 (1.73e-3);             n = 1 from 8²: 4.37e-2
#   fis     n = 8 from 32²: 0.373;  n = 1 from 8²: 0.270 — its own error dominates, the
#           reduction changes it by < 2 %, so fis is not asserted to fail the old way
#: methods that filtered wide levels from a reduced source before (cube and auto already
#: used the full-resolution input)
OLD_REDUCED = {"brute", "sh", "fis", "spatial"}
#: of those, the ones whose old levels must fail the new bounds (fis: see above)
OLD_FAILS = {"brute", "sh", "spatial"}


PHONG_N = (512.0, 64.0, 8.0, 1.0)  # 2^{9 (1 − m/3)}; the phong lobe filters with n = h


@pytest.fixture(scope="module")
def phong_refs(probe):
    return [_phong_reference(probe, n, max(1, SIZE >> m)) for m, n in enumerate(PHONG_N)]


@pytest.mark.parametrize("method", sorted(PREFILTER_METHODS.names()))
def test_phong_chain_levels_vs_full_resolution(method, probe, phong_refs):
    floor = 1e-3 * mean_radiance(probe)
    chain = envmap.prefilter(probe, "phong", levels=LEVELS, size=SIZE, method=method, **GLOSS)
    assert chain.lobe_exponents == pytest.approx(PHONG_N)
    bounds = PHONG_BOUNDS[method]
    print(f"\n{method}:")
    for m, (lv, n) in enumerate(zip(chain.levels, chain.lobe_exponents, strict=True)):
        err, term = _errors(lv, phong_refs[m], floor)
        line = f"  n={n:g}: max {err:.3e} (terminator {term:.3e})"
        old = None
        if method in OLD_REDUCED and source_size_for(n, SRC) < SRC:
            olv, s = _old_level(probe, method, n, n, lv.size, 4.0, PREFILTER_METHODS)
            old = _errors(olv, phong_refs[m], floor)
            line += f"; old (source {s}²) max {old[0]:.3e} (terminator {old[1]:.3e})"
        print(line)
        assert err <= bounds[m]
        if old is not None and method in OLD_FAILS:
            assert old[0] > bounds[m]  # the downsampled source moved the sun's energy


GGX_ALPHA = tuple((1.0 - math.sqrt(1.0 - m / 3.0)) ** 2 for m in range(LEVELS))  # α = r²


@pytest.fixture(scope="module")
def ggx_refs(probe):
    return {m: _ggx_reference(probe, GGX_ALPHA[m], max(1, SIZE >> m)) for m in (1, 2, 3)}


# GGX levels 1–3 (α = 0.034, 0.18, 1; level 0 is the input resampled): bound ≈ 1.5 × the
# measured max relative error of the new chain (2 × below 1e-5):
#   brute      5.6e-8 / 5.8e-8 / 5.7e-8   (float32 rounding)
#   cube       1.06e-3 / 5.5e-5 / 2.5e-4  (the cut-off keeps all but 1e-4 of the lobe's mass;
#              GGX's long tails drop a little of the 1000× sun: cube's own error)
#   auto       1.27e-4 / 2.64e-4 / 3.32e-4 (prefilter_ggx_multires: the lobe's far parts
#              read from the source's mip levels; level 1 keeps more of the tail than the
#              plain cut-off, levels 2–3 pay the mip reads)
#   fis        0.46 / 0.38 / 0.56         (64 samples on mip reads)
# old chains (≥ 8 texels per HWHM of the equal-width Phong lobe): α = 1 from 16²: 6.6e-3
# for brute / cube / auto, fis 0.559 (its own error dominates; not asserted to fail)
GGX_BOUNDS = {
    "brute": (2e-7, 2e-7, 2e-7),
    "cube": (1.6e-3, 1e-4, 4e-4),
    "auto": (2e-4, 4e-4, 5e-4),
    "fis": (0.7, 0.58, 0.84),
}
GGX_OLD_FAILS = {"brute", "cube", "auto"}


@pytest.mark.parametrize("method", sorted(GGX_METHODS.names()))
def test_ggx_chain_levels_vs_full_resolution(method, probe, ggx_refs):
    floor = 1e-3 * mean_radiance(probe)
    chain = envmap.prefilter(probe, "ggx", levels=LEVELS, size=SIZE, method=method)
    assert np.square(chain.roughness) == pytest.approx(GGX_ALPHA)
    print(f"\nggx {method}:")
    for m in (1, 2, 3):
        lv, r = chain.levels[m], chain.roughness[m]
        err, term = _errors(lv, ggx_refs[m], floor)
        line = f"  α={r * r:.3g}: max {err:.3e} (terminator {term:.3e})"
        n_eq = (2.0 / max(r * r, 1e-3) ** 2 - 2.0) / 4.0  # the old rule's equal-width Phong
        old = None
        if source_size_for(n_eq, SRC, 8.0) < SRC:
            olv, s = _old_level(probe, method, r, n_eq, lv.size, 8.0, GGX_METHODS)
            old = _errors(olv, ggx_refs[m], floor)
            line += f"; old (source {s}²) max {old[0]:.3e} (terminator {old[1]:.3e})"
        print(line)
        bound = GGX_BOUNDS[method][m - 1]
        assert err <= bound
        if old is not None and method in GGX_OLD_FAILS:
            assert old[0] > bound  # the downsampled source moved the sun's energy
