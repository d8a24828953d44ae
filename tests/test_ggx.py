"""GGX split-sum prefiltering (envmap.prefilter.ggx): closed-form lobe integral,
Filament's roughness ↔ level map, constant environments, fis / cube vs brute."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy.integrate import quad

import envmap
import envmap.cli
import probes_synth as ps
from envmap import metrics
from envmap.errors import UsageError
from envmap.prefilter import get_lobe
from envmap.prefilter.ggx import (
    ggx_cutoff,
    ggx_hwhm,
    ggx_kernel,
    ggx_kernel_integral,
    level_roughness,
    prefilter_ggx_brute,
    prefilter_ggx_brute_at,
    prefilter_ggx_cube,
    prefilter_ggx_fis,
    prefilter_ggx_multires,
    roughness_level,
)
from envmap.prefilter.mipchain import build_mipchain, load_mipchain, save_mipchain


@pytest.fixture(scope="module")
def probe():
    return ps.render(ps.DEFAULT_PROBE, "cubemap", 32, samples_per_axis=4)


@pytest.mark.parametrize("alpha", [0.02, 0.1, 0.3, 0.7, 1.0])
def test_lobe_integral_closed_form(alpha):
    """∫ K_α dω over the hemisphere (and over a cap c ≥ 0.5) by adaptive quadrature of
    the kernel in θ vs the closed form: agree to quadrature precision (1e-9)."""
    for c0 in (0.0, 0.5):
        num = quad(
            lambda t: ggx_kernel(math.cos(t), alpha) * 2 * math.pi * math.sin(t),
            0.0,
            math.acos(c0),
            points=[min(alpha, math.acos(c0) / 2)],
            limit=200,
            epsabs=1e-13,
        )[0]
        assert ggx_kernel_integral(alpha, c0) == pytest.approx(num, rel=1e-9, abs=1e-12)
    # anchors: I(1) = 1/4 exactly (D = 1/π: ∫_{1/2}^{1} (2x − 1) dx); small α:
    # I = 1 + α²(1 + 2 ln 2α²) + O(α⁴ ln α) (expanding the closed form)
    assert ggx_kernel_integral(1.0) == pytest.approx(0.25, abs=1e-15)
    a2 = 1e-8
    assert ggx_kernel_integral(1e-4) == pytest.approx(
        1 + a2 * (1 + 2 * math.log(2 * a2)), abs=1e-13
    )


def test_cutoff_and_hwhm():
    """The cut-off leaves exactly the requested mass outside (closed form), and the
    HWHM is where the kernel is half its peak; α = 1: K ∝ cos θ, HWHM = 60°."""
    for a in (0.01, 0.1, 0.5):
        th = ggx_cutoff(a, 1e-3)
        inside = ggx_kernel_integral(a, math.cos(th)) / ggx_kernel_integral(a)
        assert 1.0 - inside == pytest.approx(1e-3, rel=1e-6) or th >= math.pi / 2 - 1e-9
        w = ggx_hwhm(a)
        assert ggx_kernel(math.cos(w), a) == pytest.approx(0.5 * ggx_kernel(1.0, a), rel=1e-9)
    assert math.degrees(ggx_hwhm(1.0)) == pytest.approx(60.0, abs=1e-9)


def test_filament_roughness_level_map():
    """Filament: lod = (M − 1) r (2 − r); cmgen's inverse r = 1 − sqrt(1 − m/(M − 1))."""
    m = np.linspace(0.0, 8.0, 17)
    r = level_roughness(m, 9)
    assert np.allclose(roughness_level(r, 9), m, atol=1e-12)
    assert level_roughness(0, 9) == 0.0 and level_roughness(8, 9) == 1.0
    assert roughness_level(0.5, 5) == pytest.approx(4 * 0.5 * 1.5)


def _ggx_k(c, alpha):
    """GGX split-sum kernel written out (module notes of envmap.prefilter.ggx, Karis
    2013): ``D(h) max(c, 0)/4``, ``(n·h)² = (1 + c)/2``, ``D = α²/(π(x(α² − 1) + 1)²)``."""
    a2 = alpha * alpha
    x = 0.5 * (1.0 + c)
    return a2 / (math.pi * (x * (a2 - 1.0) + 1.0) ** 2) * np.maximum(c, 0.0) / 4.0


@pytest.mark.parametrize("alpha", [0.05, 0.4, 1.0])
def test_constant_environment_stays_constant(probe, alpha):
    """L ≡ 2: the discrete normalisation is exact (measured 0; bound 1 float32 ulp of
    2); the analytic one gives 2 ΣΩK/I, the kernel's own quadrature on the 32² source —
    checked texel by texel against that sum written out here (brute force over every
    source texel, I by adaptive quadrature)."""
    one = probe.with_pixels(np.full(probe.pixels.shape, 2.0, np.float32))
    r = math.sqrt(alpha)  # the filters take perceptual roughness, α = r²
    i_num = quad(lambda t: _ggx_k(math.cos(t), alpha) * 2 * math.pi * math.sin(t), 0.0,
                 math.pi / 2, points=[min(alpha, 0.7)], limit=200, epsabs=1e-14)[0]  # fmt: skip
    src, om = one.directions().reshape(-1, 3), one.solid_angle.reshape(-1)
    for name, fn in (
        ("brute", lambda e, **k: prefilter_ggx_brute(e, r, "cubemap", 8, **k)),
        ("cube", lambda e, **k: prefilter_ggx_cube(e, r, 8, **k)),
    ):
        p = fn(one, normalization="discrete")
        assert np.abs(p.pixels - 2.0).max() <= 2.4e-7
        p = fn(one, normalization="analytic")
        want = (_ggx_k(p.directions().reshape(-1, 3) @ src.T, alpha) * om).sum(1) / i_num
        got = p.pixels.reshape(-1, p.pixels.shape[-1])[:, 0].astype(np.float64) / 2.0
        # measured max |ΣΩK/I − 1| = 2.4e-3, 1.4e-4, 5.0e-5 (α = 0.05, 0.4, 1): the test
        # sees the quadrature error, not float noise.  got vs want: brute ≤ 6e-8 (float32
        # storage; bound 2.4e-7), cube ≤ 1.5e-5 (its cut-off drops ≤ 1e-4 of the mass;
        # bound 1e-4, the cut-off's contract)
        assert np.abs(want - 1.0).max() > 2e-5
        assert np.abs(got / want - 1.0).max() <= (2.4e-7 if name == "brute" else 1e-4)
    f = prefilter_ggx_fis(one, r, "cubemap", 8)  # a weighted mean of exact 2s
    assert np.abs(f.pixels - 2.0).max() <= 2.4e-7  # measured 0; bound 1 ulp


@pytest.mark.parametrize("alpha", [0.1, 0.3, 0.6])
def test_cube_and_fis_against_brute(probe, alpha):
    """Sky + sun + patches, 6×32² → 6×16².  The symmetric cut-off filter drops 1e-4 of
    the lobe mass: within 1e-4 of brute (its contract), measured ≤ 1.5e-6 (bound 3e-6:
    a cut-off dropping more mass shows).  Karis-style FIS with 256 samples (fixed seed)
    is biased by its box-filtered mip reads: measured 2.16 %, 3.09 %, 4.69 %
    (α = 0.1, 0.3, 0.6); bound 1.25× those."""
    r = math.sqrt(alpha)  # the filters take perceptual roughness, α = r²
    ref = prefilter_ggx_brute(probe, r, "cubemap", 16)
    cube = prefilter_ggx_cube(probe, r, 16)
    assert metrics.rel_rmse_luminance(cube, ref) <= 3e-6
    fis = prefilter_ggx_fis(probe, r, "cubemap", 16, samples=256)
    assert metrics.rel_rmse_luminance(fis, ref) <= {0.1: 0.027, 0.3: 0.039, 0.6: 0.059}[alpha]
    # spot reference at arbitrary directions agrees with the map
    d = ref.directions().reshape(-1, 3)[::97]
    mode = "analytic" if "normalization=analytic" in ref.meta["provenance"][-1] else "discrete"
    at = prefilter_ggx_brute_at(probe, r, d, normalization=mode)
    # the same sums, float32 storage of the map: measured ≤ 5.7e-8 relative; bound 2 ulp
    assert np.allclose(at, ref.pixels.reshape(-1, 3)[::97], rtol=2.4e-7, atol=0)


@pytest.fixture(scope="module")
def probe64():
    return ps.render(ps.DEFAULT_PROBE, "cubemap", 64, samples_per_axis=2)


@pytest.mark.parametrize("r", [0.5, 1.0])
def test_multires_against_brute(probe64, r):
    """The mip-level (multires) GGX filter, 6×64² → 6×8², against the brute-force sum
    over every source texel written out here (kernel ``_ggx_k``, I by quadrature; the
    same normalisation mode as the filter chose).  The default probe's sun (60 vs a
    mean of 0.48) is summed at full resolution, the rest read from level 1 beyond
    ``t_1`` (r = 1: levels 1 and 2 only): measured relative RMS 5.5e-5 / 1.3e-4, max
    |Δ|/mean 2.0e-4 / 7.8e-4 (r = 0.5 / 1); bounds 2× (the coarse levels' quadrature
    error, (h_k/θ)²-small; the plain cut-off integral is within 1e-6 here, so the
    bounds see the mip reads)."""
    alpha = r * r
    m = prefilter_ggx_multires(probe64, r, 8)
    step = m.meta["provenance"][-1]
    read = [int(x) for x in re.search(r"mip levels \[([\d, ]+)\]", step).group(1).split(",")]
    assert max(read) >= 1  # a coarse level was read
    i_num = quad(lambda t: _ggx_k(math.cos(t), alpha) * 2 * math.pi * math.sin(t), 0.0,
                 math.pi / 2, points=[min(alpha, 0.7)], limit=200, epsabs=1e-14)[0]  # fmt: skip
    src = probe64.directions().reshape(-1, 3).astype(np.float64)
    om = probe64.solid_angle.reshape(-1)
    px = probe64.pixels.reshape(-1, probe64.pixels.shape[-1]).astype(np.float64)
    dt = m.directions().reshape(-1, 3).astype(np.float64)
    num, wsum = np.zeros((dt.shape[0], px.shape[1])), np.zeros((dt.shape[0], 1))
    for lo in range(0, dt.shape[0], 128):  # 128 targets × 24 576 sources at a time
        k = _ggx_k(dt[lo : lo + 128] @ src.T, alpha) * om
        num[lo : lo + 128], wsum[lo : lo + 128, 0] = k @ px, k.sum(axis=1)
    want = num / (i_num if "normalization=analytic" in step else wsum)
    got = m.pixels.reshape(want.shape).astype(np.float64)
    rel_rms = math.sqrt(float(np.mean((got - want) ** 2)) / float(np.mean(want**2)))
    worst = float(np.abs(got - want).max()) / float(want.mean())
    assert rel_rms <= {0.5: 1.1e-4, 1.0: 2.7e-4}[r]
    assert worst <= {0.5: 4.1e-4, 1.0: 1.6e-3}[r]


def test_multires_falls_back_to_the_cutoff_integral(probe):
    """No coarse level to read (6×32² at r = 0.1: t_1 beyond the cut-off), an odd
    target, or more bright texels than ``max_bright`` (the probe's sun: > 0 of them):
    the plain cut-off integral, bit for bit; the ``auto`` GGX method is the multires
    filter for cube → cube (at r = 0.3 it reads level 1)."""
    from envmap.prefilter.ggx import ggx_cutoff, ring_starts
    from envmap.prefilter.methods import GGX_METHODS
    from envmap.projections import get

    def same(a, b):
        return np.array_equal(a.pixels, b.pixels)

    assert ring_starts(0.01, 32, ggx_cutoff(0.01)) == [(0, 0.0)]
    assert np.max(probe.pixels) > 16 * np.mean(probe.pixels)  # bright texels exist
    for r, n, kw in ((0.1, 16, {}), (0.3, 15, {}), (0.3, 16, {"max_bright": 0})):
        assert same(prefilter_ggx_multires(probe, r, n, **kw), prefilter_ggx_cube(probe, r, n))
    auto = GGX_METHODS.get("auto")(probe, 0.3, get("cubemap"), 16)
    assert same(auto, prefilter_ggx_multires(probe, 0.3, 16))
    assert "multires ggx α=0.09 eps=0.0001 mip levels [0, 1]" in auto.meta["provenance"][-1]


def test_ggx_chain_roughness_manifest_and_lookup(probe, tmp_path):
    """A ggx chain: level 0 is the input resampled (r = 0), level m has Filament's
    roughness, the manifest stores it, and lookup by roughness at a level's r is that
    level's lookup; looking a ggx chain up by exponent is a usage error."""
    chain = build_mipchain(probe, "ggx", levels=4, size=16, method="auto")
    assert chain.roughness == pytest.approx(tuple(level_roughness(m, 4) for m in range(4)))
    lv0 = probe.to("cubemap", size=16, filter="area")
    assert np.array_equal(chain.levels[0].pixels, lv0.pixels)
    ref = prefilter_ggx_brute(probe, chain.roughness[2], "cubemap", 4)
    # own 8-texel source: measured 7.1e-6; bound 1e-5 (1.4×)
    assert metrics.rel_rmse_luminance(chain.levels[2], ref) <= 1e-5
    save_mipchain(chain, tmp_path / "c")
    back = load_mipchain(tmp_path / "c")
    assert back.roughness == chain.roughness and back.lobe == "ggx"
    d = envmap.EnvMap(chain.levels[2].pixels, "cubemap").directions().reshape(-1, 3)[:50]
    assert np.allclose(
        back.lookup(d, roughness=chain.roughness[2]), chain.lookup(d, roughness=chain.roughness[2])
    )
    assert np.allclose(
        chain.lookup(d, roughness=chain.roughness[2]), envmap.sample(chain.levels[2], d)
    )
    with pytest.raises(UsageError):
        chain.lookup(d, 64.0)
    assert get_lobe("ggx").kind == "ggx"


def test_cli_ggx(tmp_path):
    src = ps.render(ps.DEFAULT_PROBE, "cubemap", 16, samples_per_axis=1)
    envmap.save(src, tmp_path / "in.exr", layout="hstrip")
    rc = envmap.cli.main(
        ["prefilter", str(tmp_path / "in.exr"), str(tmp_path / "out"), "--lobe", "ggx",
         "--levels", "3", "--method", "auto"]
    )  # fmt: skip
    assert rc == 0
    assert load_mipchain(tmp_path / "out").roughness == pytest.approx(
        (0.0, 1 - math.sqrt(0.5), 1.0)
    )
