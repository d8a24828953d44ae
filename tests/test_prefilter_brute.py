"""Brute-force Phong prefiltering, lobes and mip chains (docs/conventions.md §3, §3.5, §4.1)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import envmap
import probes_synth as ps
from envmap.errors import OutputFileError, UsageError
from envmap.prefilter.brute import DEFAULT_KERNEL_TOL, kernel_sum_deviation, prefilter_brute
from envmap.prefilter.lobes import LOBES, get_lobe, phong_cutoff, phong_hwhm, source_size_for
from envmap.prefilter.mipchain import (
    MipChain,
    build_mipchain,
    level_material_exponent,
    load_mipchain,
    material_exponent_level,
    save_mipchain,
)

#: float32 storage of values O(1): a few ulps
TOL_F32 = 2e-6


def const_cube(n: int, value: float = 1.0) -> envmap.EnvMap:
    return envmap.EnvMap(np.full((6, n, n, 1), value, np.float32), "cubemap")


def angles_to(em: envmap.EnvMap, axis) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.arccos(np.clip(em.directions() @ a, -1, 1))


# ---- constant maps -------------------------------------------------------------------
@pytest.mark.parametrize("n", [0.0, 1.0, 8.0, 64.0, 1e5])
def test_constant_map_is_preserved(n):
    # auto normalisation: analytic while the kernel sum is within DEFAULT_KERNEL_TOL of 1,
    # else the discrete kernel (exact for constants) → |P − L| ≤ tol · L everywhere (the
    # rule's contract, so the bound is tol itself; measured 0, 5.2e-4, 6.2e-3 at n = 0,
    # 1, 8, 0 for the discrete n ≥ 64); for n = 1e5 (lobe ≪ a texel) the result must be
    # L, not black or NaN
    p = prefilter_brute(const_cube(8, 3.0), n)
    assert np.all(np.isfinite(p.pixels))
    assert np.abs(p.pixels - 3.0).max() <= 3.0 * DEFAULT_KERNEL_TOL
    if n >= 64:  # the 8² grid under-resolves these lobes → discrete → exact
        assert "normalization=discrete" in p.meta["provenance"][-1]
        assert np.abs(p.pixels - 3.0).max() <= 3.0 * TOL_F32


def test_analytic_kernel_quadrature_error():
    # measured max |(n+1)/2π ΣΩK − 1| on a 16² cube: n=1: 1.6e-4, n=8: 1.7e-3, n=64: 7.2e-3
    # (HWHM 8.4° ≈ 1.5 texels), n=362: 0.12 (HWHM < 1 texel: under-resolved, §4.1)
    # (deterministic quadratures; bounds ~1.25× those, the last a lower bound at 0.4×)
    em = const_cube(16)
    assert kernel_sum_deviation(em, 1) < 2e-4
    assert kernel_sum_deviation(em, 8) < 2.2e-3
    assert kernel_sum_deviation(em, 64) < 9e-3
    assert kernel_sum_deviation(em, 362) > 5e-2
    p = prefilter_brute(em, 8, normalization="analytic")
    assert "normalization=analytic" in p.meta["provenance"][-1]


def test_chunking_does_not_change_the_result(render_cached):
    em = render_cached("smooth", "cubemap", 8, 4)
    a = prefilter_brute(em, 8, chunk=1 << 30)
    b = prefilter_brute(em, 8, chunk=20_000)  # ≈ 1 target row per block
    # measured 0 (the same sums in the same order); bound 1 float32 ulp
    assert np.abs(a.pixels - b.pixels).max() <= 1.2e-7 * np.abs(a.pixels).max()


# ---- irradiance, flux ----------------------------------------------------------------
def test_p1_is_irradiance_of_linear_sky():
    # L = 1 + y → Ē(N) = 1 + (2/3) N_y (§4.2, exact).  Measured error with a 16² source
    # (texel averages, 4² samples each) → 8² target: 6.9e-4 (the midpoint quadrature of the
    # clipped cosine on the source grid, deterministic); bound 9e-4 (1.3×)
    em = ps.render(lambda d: 1.0 + d[..., 1:2], "cubemap", 16, samples_per_axis=4)
    p = prefilter_brute(em, 1.0, "cubemap", 8)
    ref = 1.0 + (2.0 / 3.0) * p.directions()[..., 1]
    err = np.abs(p.pixels[..., 0] - ref).max()
    assert err < 9e-4
    lob = get_lobe("cosine")
    assert lob.conv(123.0) == 1.0


@pytest.mark.parametrize("n", [1.0, 8.0])
def test_flux_preserved(render_cached, n):
    # ∫ P_n dR = ∫ L dω (§4.1); measured relative error 16² → 16² smooth sky: 2.1e-5
    # (n = 1) and 8.0e-5 (n = 8; the kernel's quadrature error); bound 1.4× those
    em = render_cached("smooth", "cubemap", 16, 4)
    p = prefilter_brute(em, n, normalization="analytic")
    rel = np.abs(p.flux() - em.flux()) / em.flux()
    assert rel.max() < {1.0: 3e-5, 8.0: 1.1e-4}[n]


# ---- width of the lobe ---------------------------------------------------------------
def test_small_disk_blur_peak_and_hwhm():
    # a 1° disk (≪ the 2.8° texels of a 32² face) at s, n = 64 (HWHM 8.42°, ≈ 3 texels);
    # point samples of P_n at the 32² texel centres: the peak texel is within half a texel
    # diagonal of s (the nearest centre can be that far), and the half-maximum contour
    # lies within half a texel of the §3.2 HWHM.  Measured: peak 1.71° off s (bound
    # 2.53°), last texel ≥ half max at 8.39°, first below at 8.80° (HWHM 8.42°: 0.03° and
    # 0.38° off, bound 1.79°; centre texel 3.58°)
    s = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])
    cos_r = math.cos(math.radians(1.0))
    em = ps.render(lambda d: np.where((d @ s)[..., None] >= cos_r, 1000.0, 0.0), "cubemap",
                   32, samples_per_axis=8)  # fmt: skip
    n = 64.0
    p = prefilter_brute(em, n)
    v = p.pixels[..., 0].astype(np.float64)
    ang = angles_to(p, s)
    texel = 2.0 * math.atan(1.0 / 32)  # the largest (centre) texel of the face
    assert ang.reshape(-1)[np.argmax(v)] <= texel / math.sqrt(2)
    half = v.max() / 2.0
    hwhm = float(phong_hwhm(n))
    inside, outside = ang[v >= half], ang[v < half]
    assert abs(inside.max() - hwhm) <= texel / 2
    assert abs(outside.min() - hwhm) <= texel / 2


def test_huge_exponent_is_the_plain_lookup(render_cached):
    # n = 1e5 (HWHM 0.21°) on a 16² grid → the discrete kernel is the nearest texel: P
    # equals the source texels (same grid) to float32 rounding, not 0
    em = render_cached("smooth", "cubemap", 16, 4)
    p = prefilter_brute(em, 1e5)
    # measured 0 (a single weight, normalised to 1); bound 1 float32 ulp
    assert np.abs(p.pixels - em.pixels).max() <= 1.2e-7 * em.pixels.max()


# ---- lobes and §3.5 ------------------------------------------------------------------
def test_lobe_registry():
    assert {"phong", "phongbrdf", "blinn_phong", "blinnbrdf", "cosine", "ggx"} <= set(LOBES)
    assert get_lobe("phong").conv(100.0) == 100.0
    assert get_lobe("phongbrdf").conv(100.0) == 101.0
    assert get_lobe("blinn").conv(100.0) == 25.0
    assert get_lobe("blinnbrdf").conv(100.0) == 26.0
    with pytest.raises(UsageError, match="roughness"):  # ggx levels use roughness
        get_lobe("ggx").conv(10.0)
    with pytest.raises(UsageError):
        get_lobe("phongg")
    # §3.4 cut-offs, ε = 1e-3 (to the table's 0.01°)
    for n, deg in [(8, 65.06), (64, 26.14), (512, 9.39), (2048, 4.70)]:
        assert math.degrees(float(phong_cutoff(n, 1e-3))) == pytest.approx(deg, abs=0.006)
    assert get_lobe("blinn").hwhm(256.0) == pytest.approx(float(phong_hwhm(64.0)))


def test_gloss_mip_sanity_table():
    # §3.5 table (N_0 = 256, M = 9, s = 10, b = 1, phong); n to the table's digits,
    # HWHM to 0.01° (0.1° where the table gives 3 digits)
    table = {0: (2048, 1.49), 2: (362, 3.54), 4: (64, 8.42), 6: (11.3, 19.9), 8: (2, 45.0)}
    lob = get_lobe("phong")
    for m, (n_ref, hw) in table.items():
        n = lob.conv(level_material_exponent(m, 9, 10, 1))
        assert n == pytest.approx(n_ref, rel=2e-3)
        assert math.degrees(float(phong_hwhm(n))) == pytest.approx(
            hw, abs=0.006 if hw < 10 else 0.06
        )
        assert material_exponent_level(level_material_exponent(m, 9), 9) == pytest.approx(
            m, abs=1e-12
        )
    assert material_exponent_level(1e9, 9) == 0.0 and material_exponent_level(0.5, 9) == 8.0
    assert material_exponent_level(0.0, 9) == 8.0
    m = np.linspace(0, 8, 17)
    np.testing.assert_allclose(material_exponent_level(level_material_exponent(m, 9), 9), m,
                               atol=1e-12)  # fmt: skip
    # source rule: centre texel atan(2/N) ≤ HWHM/4 (N ≥ ceil(4/tan(0.745°)) = 308 for
    # n = 2048), N a power-of-two reduction of the input: 10240 >> 5 = 320
    assert source_size_for(2048, 10_240) == 320
    assert source_size_for(2048, 16) == 16
    assert source_size_for(2.0, 256) == 16  # HWHM 45°: ≥ 4/tan(22.5°) = 9.7 → 16


# ---- mip chain -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def chain():
    em = ps.render(
        lambda d: 1.0 + d[..., 1:2] + 0.5 * d[..., 0:1] ** 2, "cubemap", 16, samples_per_axis=4
    )
    return build_mipchain(em, size=16)


def test_build_mipchain(chain):
    assert chain.num_levels == 5 and [lv.size for lv in chain.levels] == [16, 8, 4, 2, 1]
    np.testing.assert_allclose(chain.material_exponents, [2048, 362.0387, 64, 11.3137, 2],
                               rtol=1e-5)  # fmt: skip
    assert chain.lobe_exponents == chain.material_exponents  # phong: n = h
    assert chain.level_to_exponent(2) == 64.0 and chain.exponent_to_level(64.0) == 2.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        chain.lobe = "blinn"  # type: ignore[misc]


def test_lookup_trilinear(chain, rng):
    d = rng.normal(size=(200, 3))
    for m in range(chain.num_levels):
        got = chain.lookup(d, chain.level_to_exponent(m))
        assert np.array_equal(got, envmap.sample(chain.levels[m], d))
    a, b = envmap.sample(chain.levels[1], d), envmap.sample(chain.levels[2], d)
    h = chain.level_to_exponent(1.25)
    mid = chain.lookup(d, h)
    # the blend's weight w makes band 1 exact: (1 − w) â_1(n_1) + w â_1(n_2) = â_1(h), with
    # â_1(n) = (n + 1)/(n + 2) (docs/conventions.md §4.5; phong: n = h)
    a1 = [(x + 1.0) / (x + 2.0) for x in (chain.lobe_exponents[1], chain.lobe_exponents[2], h)]
    w = (a1[0] - a1[2]) / (a1[0] - a1[1])
    assert 0.1 < w < 0.25  # less of the wider level than the old linear-in-m 0.25
    ref = (1.0 - w) * a.astype(np.float64) + w * b
    assert np.abs(mid - ref).max() <= TOL_F32 * np.abs(ref).max()
    # per-direction exponents
    h = np.where(np.arange(200) % 2 == 0, chain.level_to_exponent(0), chain.level_to_exponent(4))
    got = chain.lookup(d, h)
    assert np.array_equal(got[::2], envmap.sample(chain.levels[0], d[::2]))
    assert np.array_equal(got[1::2], envmap.sample(chain.levels[4], d[1::2]))


def test_save_load_round_trip(chain, tmp_path):
    files = save_mipchain(chain, tmp_path / "mips")
    assert len(files) == chain.num_levels + 1
    man = json.loads((tmp_path / "mips" / "manifest.json").read_text())
    assert {"lobe", "projection", "layout", "gloss_scale", "gloss_bias", "levels"} <= set(man)
    assert man["layout"] == "hstrip" and man["projection"] == "cubemap"
    assert [e["file"] for e in man["levels"]][:2] == ["level_00.exr", "level_01.exr"]
    assert [e["exponent"] for e in man["levels"]] == list(chain.lobe_exponents)
    back = load_mipchain(tmp_path / "mips")
    assert isinstance(back, MipChain)
    assert back.lobe == chain.lobe and back.lobe_exponents == chain.lobe_exponents
    assert back.material_exponents == chain.material_exponents
    assert (back.gloss_scale, back.gloss_bias) == (chain.gloss_scale, chain.gloss_bias)
    for a, b in zip(chain.levels, back.levels, strict=True):
        assert a.projection == b.projection and np.array_equal(a.pixels, b.pixels)
    with pytest.raises(OutputFileError):
        save_mipchain(chain, tmp_path / "mips")
    save_mipchain(chain, tmp_path / "mips", force=True)
