"""HDR extremes: a sun of 1e2…1e6 times the sky (SH ringing, narrow-lobe aliasing),
and NaN / Inf / negative input under each value policy of ``envmap.load`` /
``envmap.hdr.policy.check_values``.

Ground truth: ``prefilter_brute`` (the direct discrete integral, docs/conventions.md §4.1) of
the same map; the analytic smooth radiance for repaired texels; exact sums for the
flux a clamp removes.
"""

from __future__ import annotations

import numpy as np
import pytest

import envmap
from envmap.bench.singular import render_smooth
from envmap.bench.stability import hdr_profile
from envmap.errors import InputFileError
from envmap.hdr.policy import check_values
from envmap.prefilter import PREFILTER_METHODS

RATIOS = (1e2, 1e4, 1e6)


@pytest.fixture(scope="module")
def hdr():
    return hdr_profile(size=32, ratios=RATIOS)


def _irr(rows, ratio, order, window, sun):
    return next(
        r
        for r in rows
        if r["kind"] == "irradiance"
        and r["ratio"] == ratio
        and r["order"] == order
        and r["window"] == window
        and r["sun_extracted"] == sun
    )


def _lobe(rows, ratio, n, meth):
    return next(
        r
        for r in rows
        if r["kind"] == "lobe" and r["ratio"] == ratio and r["n"] == n and r["method"] == meth
    )


def test_everything_finite(hdr):
    assert all(np.isfinite(r["error"]) for r in hdr)
    assert all(r.get("finite", True) for r in hdr)


@pytest.mark.parametrize("ratio", RATIOS)
def test_spatial_meets_its_cutoff_bound_at_any_sun(hdr, ratio):
    # ε = 1e-4: the dropped lobe mass bounds the relative L2 error (§3.4), whatever
    # the dynamic range; measured ≤ 9.6e-6 at n = 100, ≤ 1.5e-7 at n = 1000 over all
    # suns (deterministic): bounds 1.3× those, under the rigorous 1e-4
    for n, measured in ((100.0, 9.6e-6), (1000.0, 1.53e-7)):
        assert _lobe(hdr, ratio, n, "spatial")["error"] < 1e-4
        assert _lobe(hdr, ratio, n, "spatial")["error"] < 1.3 * measured


def test_fis_aliasing_is_bounded(hdr):
    # 64 importance samples (fixed seed) of a lobe that sees a 1e6 sun: noisy but
    # bounded (measured 7.0 / 11.6 % at n = 100, 8.0 / 9.1 % at n = 1000 for the 1e2 /
    # 1e6 sun), and it does not grow with the sun beyond 2× (measured ≤ 1.66×)
    for n in (100.0, 1000.0):
        lo, hi = _lobe(hdr, 1e2, n, "fis")["error"], _lobe(hdr, 1e6, n, "fis")["error"]
        assert hi < 0.145 and hi < 2.0 * lo


@pytest.mark.parametrize("ratio", [1e4, 1e6])
def test_sun_extraction_removes_sh_ringing(hdr, ratio):
    plain = _irr(hdr, ratio, 2, "none", False)
    ext = _irr(hdr, ratio, 2, "none", True)
    # order-2 SH of a sun-dominated map: ~8.5 % error and negative irradiance opposite
    # the sun (measured −7 % / −15 % of the mean at 1e4 / 1e6); with the sun as a
    # directional light the residual is smooth: measured 0.51 % / 0.54 % (bound 0.7 %),
    # never negative; 16× below the plain error (bound 10×)
    assert plain["neg"] < -0.05  # measured −0.072 / −0.146
    assert ext["error"] < 0.007 and ext["neg"] == 0.0
    assert ext["error"] < 0.1 * plain["error"]


def test_higher_order_reduces_but_does_not_remove_ringing(hdr):
    e2 = _irr(hdr, 1e6, 2, "none", False)["error"]
    e8 = _irr(hdr, 1e6, 8, "none", False)["error"]
    assert e8 < 0.26 * e2  # measured 1.75 % vs 8.68 % (×0.20)
    assert e8 > _irr(hdr, 1e6, 8, "none", True)["error"]


# ---- NaN / Inf / negative input under each policy ------------------------------------
@pytest.fixture
def bad_file(tmp_path):
    """A smooth lat-long 32×16 with one NaN, one +Inf, one −Inf texel and a negative
    one, written as float EXR with OpenImageIO; returns (path, clean map)."""
    import OpenImageIO as oiio

    clean = render_smooth("latlong", 16)
    px = clean.pixels.copy()
    px[5, 7, 1] = np.nan
    px[8, 20, 0] = np.inf
    px[10, 3, 2] = -np.inf
    px[3, 12, :] = -0.5
    path = tmp_path / "bad.exr"
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(32, 16, 3, oiio.FLOAT))
    out.write_image(px)
    out.close()
    return path, clean


def test_nonfinite_error_names_the_file(bad_file):
    path, _ = bad_file
    with pytest.raises(InputFileError) as e:
        envmap.load(path)
    msg = str(e.value)
    assert "bad.exr" in msg and "3 non-finite" in msg and "\n" not in msg


def test_nonfinite_repair_fills_from_neighbours(bad_file):
    path, clean = bad_file
    em = envmap.load(path, nonfinite="repair")
    assert np.isfinite(em.pixels).all()
    for y, x, c in ((5, 7, 1), (8, 20, 0), (10, 3, 2)):
        # a weighted mean of the 8 finite neighbours lies within their range (these
        # texels are away from the seam and the poles, so the neighbours are the clean
        # map's own); the smooth field varies by ~10 % over one 11° texel
        nb = clean.pixels[y - 1 : y + 2, x - 1 : x + 2, c].ravel()
        nb = np.delete(nb, 4)
        assert nb.min() <= em.pixels[y, x, c] <= nb.max()
    # every prefilter method is finite on the repaired map
    for meth in PREFILTER_METHODS.names():
        out = PREFILTER_METHODS.get(meth)(
            em.to("cubemap", size=8), 10.0, envmap.projections.get("cubemap"), 8
        )
        assert np.isfinite(out.pixels).all(), meth


def test_negative_keep_and_clamp(bad_file):
    path, _ = bad_file
    kept = envmap.load(path, nonfinite="repair", negative="keep")
    np.testing.assert_array_equal(kept.pixels[3, 12], [-0.5, -0.5, -0.5])
    clamped = envmap.load(path, nonfinite="repair", negative="clamp")
    assert clamped.pixels.min() >= 0.0
    # the clamp removes exactly the negative flux Σ Ω L⁻
    lost = kept.flux() - clamped.flux()
    neg = np.tensordot(kept.solid_angle, np.minimum(kept.pixels, 0.0), axes=2)
    np.testing.assert_allclose(lost, neg, rtol=1e-6)


def test_check_values_policies_in_memory():
    em = render_smooth("cubemap", 8)
    px = em.pixels.copy()
    px[1, 2, 3, 0] = np.nan
    bad = em.with_pixels(px)
    with pytest.raises(InputFileError):
        check_values(bad, nonfinite="error", where="mem")
    fixed = check_values(bad, nonfinite="repair")
    assert np.isfinite(fixed.pixels).all()
    nb = np.delete(em.pixels[1, 1:4, 2:5, 0].ravel(), 4)  # same face, interior texel
    assert nb.min() <= fixed.pixels[1, 2, 3, 0] <= nb.max()


def test_methods_without_repair():
    """Documented behaviour on raw non-finite input: brute, spatial and fis ignore
    non-finite texels (their contract); SH-based paths need the repair first."""
    from envmap.bench.stability import nonfinite_profile

    rows = {r["method"]: r["nonfinite_fraction"] for r in nonfinite_profile(8)}
    for meth in ("brute", "spatial", "fis"):
        assert rows[meth] == 0.0
