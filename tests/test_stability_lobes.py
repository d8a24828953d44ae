"""Lobe extremes: Phong exponents from 0 to 1e5 through every prefilter method (no
overflow, no NaN; a lobe narrower than a texel converges to the plain lookup, not to
black), mip-chain lookups at extreme exponents, and Blinn–Phong at grazing views.

Ground truth: the normalised Phong lobe applied in closed form to a smooth radiance
(its first and second moments, :func:`envmap.bench.stability.phong_closed_form`), and
``probes_synth.reference_shading`` for Blinn–Phong.
"""

from __future__ import annotations

import numpy as np
import pytest

from envmap.bench.singular import render_smooth, smooth_radiance
from envmap.bench.stability import LOBE_EXPONENTS, blinn_grazing, lobe_profile, phong_closed_form
from envmap.prefilter import PREFILTER_METHODS, build_mipchain, plan_level, prefilter_brute


@pytest.fixture(scope="module")
def profile():
    return lobe_profile(8)


def _row(rows, meth, n):
    return next(r for r in rows if r["method"] == meth and r["n"] == n)


def test_closed_form_limits():
    r = np.random.default_rng(0).normal(size=(50, 3))
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    # n → ∞: the lobe becomes a delta, P_n[L](R) → L(R)
    np.testing.assert_allclose(phong_closed_form(r, 1e12), smooth_radiance(r), rtol=1e-10)


def test_closed_form_matches_brute_on_a_fine_grid():
    """The closed form itself against the direct integral (n = 10, cube 6×48²)."""
    em = render_smooth("cubemap", 48)
    out = prefilter_brute(em, 10.0, "cubemap", 8)
    truth = phong_closed_form(out.directions(), 10.0)
    # texel-average quadrature of a smooth field at 48²: measured 2.6e-4; bound 3.5e-4
    np.testing.assert_allclose(out.pixels, truth, rtol=3.5e-4)


@pytest.mark.parametrize("n", LOBE_EXPONENTS)
def test_every_method_is_finite_and_never_black(profile, n):
    for meth in PREFILTER_METHODS.names():
        r = _row(profile, meth, n)  # lobe_profile raises on overflow / 0-division
        assert r["finite"], (meth, n)
        assert r["black_fraction"] == 0.0, (meth, n)


@pytest.mark.parametrize("n", [0.0, 1.0, 10.0])
def test_wide_lobes_match_the_closed_form(profile, n):
    for meth in PREFILTER_METHODS.names():
        # 8² faces: the texel-average quadrature error, measured ≤ 4.05e-3 (n = 10,
        # every deterministic method; spatial 2.5e-3 at n = 0); fis adds its 64-sample
        # noise (fixed seed; measured ≤ 1.45e-2).  Bounds 1.3× those
        tol = 1.9e-2 if meth == "fis" else 5.3e-3
        assert _row(profile, meth, n)["error_closed_form"] < tol, meth


@pytest.mark.parametrize("meth", ["brute", "spatial"])
def test_narrow_lobe_converges_to_the_plain_lookup(profile, meth):
    # n = 1e5 has HWHM 0.15°, far below the 11° texels: the discrete normalisation
    # returns each texel's own value (measured exactly 0 for n = 1e4 and 1e5; bound 1
    # float32 ulp)
    assert _row(profile, meth, 1e5)["error_vs_plain_lookup"] <= 1.2e-7
    assert _row(profile, meth, 1e4)["error_vs_plain_lookup"] <= 1.2e-7


def test_fis_converges_towards_the_plain_lookup(profile):
    e = [_row(profile, "fis", n)["error_vs_plain_lookup"] for n in (1e3, 1e4, 1e5)]
    assert e[0] > e[1] > e[2] and e[2] < 1.25e-4  # measured 9.7e-4, 3.0e-4, 9.6e-5


def test_sh_does_not_resolve_narrow_lobes_and_the_planner_knows(profile):
    # SH is capped at order 24: a 1e5 lobe comes out as the order-24 blur (documented
    # failure, measured 0.73 relative RMSE against the plain lookup) …
    assert _row(profile, "sh", 1e5)["error_vs_plain_lookup"] > 0.5
    # … so the planner never picks SH there, and 'auto' converges like spatial
    assert plan_level(1e5, 6 * 64 * 64, 6 * 64 * 64, 1e-3).method != "sh"
    assert _row(profile, "auto", 1e5)["error_vs_plain_lookup"] <= 1.2e-7  # measured 0


def test_chain_lookup_at_extreme_exponents():
    em = render_smooth("cubemap", 16)
    chain = build_mipchain(em, "phong", levels=5, size=16, method="brute")
    d = np.random.default_rng(1).normal(size=(200, 3))
    top = chain.lookup(d, chain.material_exponents[0])
    bottom = chain.lookup(d, chain.material_exponents[-1])
    for h, want in ((1e5, top), (1e9, top), (np.inf, top), (0.0, bottom), (1e-3, bottom)):
        got = chain.lookup(d, h)
        assert np.isfinite(got).all()
        np.testing.assert_array_equal(got, want)  # clamped to the end levels exactly


@pytest.fixture(scope="module")
def blinn():
    return blinn_grazing(h=128.0, size=32, points=64, samples=256)


def test_blinn_normal_incidence(blinn):
    r = blinn[0]
    assert r["view_angle_deg"] == 0.0
    # n = h/4 reproduces the Blinn lobe at V = N up to its shape difference and the
    # 32² chain (measured 2.41 %, fixed seeds); bound 3 %
    assert r["error"] < 0.03


def test_blinn_grazing_overestimates_by_one_over_ndotv(blinn):
    """The documented failure: the Phong-lobe lookup ignores the 4 (ω·H) Jacobian of
    the half-vector lobe, so at view angle θ it reads ≈ 1/cos θ too bright; scaling the
    lookup by N·V recovers the reference up to 85° (measured: mean within 4.1 %, rel.
    RMSE ≤ 19 %, at 75° and 85°)."""
    for r in blinn[1:]:
        c = np.cos(np.radians(r["view_angle_deg"]))
        if r["view_angle_deg"] <= 85.0:
            assert abs(r["mean_ratio"] * c - 1.0) < 0.055
            assert r["error_times_ndotv"] < 0.24
        assert r["error"] > r["error_times_ndotv"]
