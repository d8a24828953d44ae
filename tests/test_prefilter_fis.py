"""Filtered importance sampling prefilter (docs/conventions.md §3.5, §4.1) against brute force."""

from __future__ import annotations

import time

import numpy as np
import pytest

import envmap
from envmap.errors import UsageError
from envmap.prefilter import prefilter_brute
from envmap.prefilter.fis import phong_sample_set, prefilter_fis

#: constant map → constant: trilinear reads of a constant pyramid, float32 storage
#: (measured exactly 3 in every case; bound 1 float32 ulp relative)
TOL_CONST = 1.2e-7
#: max |FIS − brute| / max |brute| on the smooth sky, cube 32 → 16, 64 samples.
#: Measured (seed 0): n=4: 0.0333, n=16: 0.0261, n=64: 0.0262; bounds ≈ 1.25× measured.
#: The error is mostly the bias of the mip box footprint standing in for the lobe.
BOUND_SMOOTH = {4: 0.042, 16: 0.033, 64: 0.033}
#: flux of FIS vs brute on the sun + patches probe, 64 samples (seed 0): measured
#: −1.03 % at n = 4, −0.15 % at n = 64; bounds 1.3× those
TOL_FLUX = {4: 0.0135, 64: 0.002}


def _rel_err(a: envmap.EnvMap, b: envmap.EnvMap) -> float:
    pa = a.pixels.astype(np.float64)
    pb = b.pixels.astype(np.float64)
    return float(np.abs(pa - pb).max() / np.abs(pb).max())


def _rms_rel(a: envmap.EnvMap, b: envmap.EnvMap) -> float:
    pa = a.pixels.astype(np.float64)
    pb = b.pixels.astype(np.float64)
    return float(np.sqrt(np.mean((pa - pb) ** 2) / np.mean(pb**2)))


@pytest.mark.parametrize(
    ("proj", "size", "dst", "dsize"),
    [("cubemap", 32, "cubemap", 16), ("latlong", 32, "cubemap", 8), ("cubemap", 16, "latlong", 16)],
)
@pytest.mark.parametrize("n", [0.0, 16.0, 1e4])
def test_constant_map_stays_constant(proj, size, dst, dsize, n):
    p = envmap.projections.get(proj)
    shape = p.shape(size)
    em = envmap.EnvMap(np.full(shape + (2,), 3.0, np.float32), proj)
    out = prefilter_fis(em, n, dst, dsize, samples=32)
    v = out.valid
    assert out.projection.name == dst
    assert np.max(np.abs(out.pixels[v] - 3.0)) <= TOL_CONST * 3.0
    assert np.all(out.pixels[~v] == 0.0)


@pytest.mark.parametrize("n", [4, 16, 64])
def test_matches_brute_on_smooth_sky(render_cached, n):
    src = render_cached("smooth", "cubemap", 32)
    t0 = time.perf_counter()
    ref = prefilter_brute(src, n, size=16)
    t_brute = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = prefilter_fis(src, n, size=16, samples=64)
    t_fis = time.perf_counter() - t0
    err, rms = _rel_err(out, ref), _rms_rel(out, ref)
    print(
        f"\nFIS n={n}: max rel {err:.4f} rms rel {rms:.4f} "
        f"(bound {BOUND_SMOOTH[n]}); time fis {t_fis:.3f}s brute {t_brute:.3f}s"
    )
    assert out.shape == ref.shape
    assert err <= BOUND_SMOOTH[n]


@pytest.mark.parametrize("n", [4, 64])
def test_error_decreases_with_samples(render_cached, n):
    src = render_cached("smooth", "cubemap", 32)
    ref = prefilter_brute(src, n, size=16)
    errs = {s: _rms_rel(prefilter_fis(src, n, size=16, samples=s), ref) for s in (16, 64, 256)}
    print(f"\nFIS n={n} rms rel vs samples: " + ", ".join(f"{s}: {e:.4f}" for s, e in errs.items()))
    # measured 0.081 / 0.027 / 0.0075 (n=4), 0.046 / 0.017 / 0.0046 (n=64): each 4×
    # the samples cuts the error by ≥ 2.6× (asserted ≥ 2×), 16× by ≥ 10× (asserted 8×)
    assert errs[64] < errs[16] / 2
    assert errs[256] < errs[64] / 2
    assert errs[256] < errs[16] / 8


@pytest.mark.parametrize("n", [4, 64])
def test_sun_probe_finite_nonnegative_flux(render_cached, n):
    src = render_cached("probe", "cubemap", 32)
    ref = prefilter_brute(src, n, size=16)
    out = prefilter_fis(src, n, size=16, samples=64)
    assert np.all(np.isfinite(out.pixels))
    assert np.all(out.pixels >= 0.0)
    rel = out.flux() / ref.flux() - 1.0
    print(f"\nFIS n={n} sun probe flux rel. error {np.round(rel, 5)}")
    assert np.all(np.abs(rel) <= TOL_FLUX[n])


def test_deterministic_for_a_seed(render_cached):
    src = render_cached("probe", "cubemap", 32)
    a = prefilter_fis(src, 16, size=8, samples=32, seed=7)
    b = prefilter_fis(src, 16, size=8, samples=32, seed=7)
    c = prefilter_fis(src, 16, size=8, samples=32, seed=8)
    assert np.array_equal(a.pixels, b.pixels)
    assert not np.array_equal(a.pixels, c.pixels)
    assert "prefilter fis" in a.meta["provenance"][-1]


def test_chunking_does_not_change_result(render_cached):
    src = render_cached("smooth", "cubemap", 32)
    a = prefilter_fis(src, 16, size=8, samples=32)
    b = prefilter_fis(src, 16, size=8, samples=32, chunk=100)
    np.testing.assert_allclose(a.pixels, b.pixels, rtol=0, atol=0)  # measured identical


def test_sample_set_follows_the_lobe():
    n = 8.0
    local, pdf = phong_sample_set(n, 4096, seed=None)
    np.testing.assert_allclose(np.linalg.norm(local, axis=1), 1.0, atol=1e-12)
    # E[cos θ] under (n+1) c^n dc is (n+1)/(n+2)
    # unshifted Hammersley points (deterministic): measured 2.9e-6 off; bound 4e-6
    assert abs(local[:, 2].mean() - (n + 1) / (n + 2)) < 4e-6
    np.testing.assert_allclose(pdf, (n + 1) / (2 * np.pi) * local[:, 2] ** n, rtol=1e-10)


def test_rejects_bad_arguments(render_cached):
    src = render_cached("smooth", "cubemap", 32)
    with pytest.raises(UsageError):
        prefilter_fis(src, -1.0)
    with pytest.raises(UsageError):
        prefilter_fis(src, 4.0, samples=0)
    with pytest.raises(UsageError):
        prefilter_fis(src.pixels, 4.0)
