"""Spatial (cut-off cone, sparse) Phong prefiltering vs the brute-force reference.

Truncation bound (docs/conventions.md §3.4, §4.1): the spatial sum drops only source texels
whose centres lie beyond θ_ε + half a texel diagonal, where K < ε K(0).  The dropped
part of the normalised lobe has mass ≤ ε^{(n+1)/n}, so with analytic normalisation
``P_brute − P_spatial = L * K_out`` with ``‖K_out‖_1 ≤ ε^{(n+1)/n}`` and (Young, zonal
kernels) ``‖P_brute − P_spatial‖_2 ≤ ε^{(n+1)/n} ‖L‖_2``, i.e.
``e_rel ≤ ε^{(n+1)/n} ‖L‖/‖P‖`` — the rigorous bound asserted below; the measured
errors are also asserted under the plain lobe mass ε^{(n+1)/n} (≈ ε).

Brute force is run at a small target (16² faces) to keep every test ≲ 3 s (quiet 2-core
machine); its cost is source × target texels.
"""

from __future__ import annotations

import numpy as np
import pytest

import probes_synth as ps
from envmap.metrics import flux, flux_error, luminance, rel_rmse_luminance
from envmap.prefilter import prefilter_brute
from envmap.prefilter import spatial as spm
from envmap.prefilter.spatial import (
    auto_source_size,
    prefilter_spatial,
    spatial_kernel,
    spatial_source,
)

EPS = 1e-4
TARGET = 16


@pytest.fixture(scope="module")
def probe():
    return ps.render(ps.DEFAULT_PROBE, "cubemap", 64, samples_per_axis=4)


@pytest.fixture(scope="module")
def brute_cache(probe):
    out = {}

    def get(n):
        if n not in out:
            src = spatial_source(probe, n)
            out[n] = (src, prefilter_brute(src, n, "cubemap", TARGET))
        return out[n]

    return get


def _l2_lum(em):
    w = em.solid_angle * em.valid
    return float(np.sqrt(np.sum(w * luminance(em.pixels) ** 2)))


# e_rel vs brute measured at ε = 1e-4, 16² target (deterministic inputs)
MEASURED_E_REL = {16: 3.19e-6, 64: 1.02e-5, 256: 1.12e-5, 2048: 5.3e-7}


@pytest.mark.parametrize("n", [16, 64, 256, 2048])
def test_matches_brute_within_truncation_bound(probe, brute_cache, n):
    src, ref = brute_cache(n)
    got = prefilter_spatial(probe, n, "cubemap", TARGET, eps=EPS)
    assert got.pixels.dtype == np.float32
    e = rel_rmse_luminance(got, ref)
    mass = EPS ** ((n + 1) / n)
    bound = mass * _l2_lum(src) / _l2_lum(ref)
    ker = spatial_kernel(src, n, "cubemap", TARGET, eps=EPS)
    print(
        f"\nn={n}: source {src.shape}, {ker.mode}, {ker.nnz_per_row:.0f} texels/cone, "
        f"e_rel={e:.3g}  lobe mass ε^((n+1)/n)={mass:.3g}  Young bound={bound:.3g}"
    )
    # both sides must agree on the normalisation (the auto rule is mirrored)
    assert ref.meta["provenance"][-1].split("normalization=")[1].startswith(ker.mode)
    assert e <= bound
    assert e <= mass
    # the measured errors sit well below the rigorous bound (the sky is smooth where the
    # cut-off falls); a looser cut-off would show here first: bound 1.5× the measured
    assert e <= 1.5 * MEASURED_E_REL[n]


def test_auto_source_size(probe):
    # HWHM spans ≥ 2 face-centre texels; never finer than the input
    for n in (1, 16, 64, 256, 2048):
        s = auto_source_size(n)
        h = spm.hwhm(n)
        assert h >= 2 * 2 * np.arctan(1 / s) - 1e-12
        assert h < 2 * 2 * np.arctan(1 / (s - 1)) if s > 1 else True
        src = spatial_source(probe, n)
        assert src.shape[1] == min(s, 64)
    assert spatial_source(probe, 2048) is probe


def test_constant_map_stays_constant():
    for proj, size in (("cubemap", 32), ("latlong", 32)):
        shape = ps.render(ps.DEFAULT_PROBE, proj, size, samples_per_axis=1)
        one = shape.with_pixels(np.full(shape.shape + (3,), 2.5, np.float32))
        for n in (0, 4, 64, 1000):
            # discrete normalisation: exact up to float32 — measured ≤ 2.4e-7 = 1 ulp of
            # 2.5; bound 2 ulp
            p = prefilter_spatial(one, n, "cubemap", 16, normalization="discrete")
            assert np.max(np.abs(p.pixels[p.valid] - 2.5)) <= 4.8e-7
            # auto: analytic only where its kernel sum is within 1e-2 (+ the truncation);
            # measured ≤ 3.6e-3 (n = 4), but the bound must be the rule's own threshold:
            # the planner may legally pick analytic up to 1e-2
            p = prefilter_spatial(one, n, "cubemap", 16)
            assert np.max(np.abs(p.pixels[p.valid] / 2.5 - 1)) <= 1e-2 + EPS


FLUX_ERR = {16: 2.19e-4, 256: 8.0e-5, 2048: 3.9e-3}


@pytest.mark.parametrize("n", [16, 256, 2048])
def test_flux_preserved(probe, brute_cache, n):
    _, ref = brute_cache(n)
    got = prefilter_spatial(probe, n, "cubemap", TARGET, eps=EPS)
    fe = flux_error(got, probe)
    fb = flux_error(ref, probe)
    print(f"\nn={n}: flux error spatial {fe.max():.3g}, brute {fb.max():.3g}")
    # target-grid quadrature of a point-sampled P_n (16² faces), the same for brute
    # (measured spatial / brute: n = 16: 2.19e-4 / 2.22e-4, 256: 8.0e-5 / 9.4e-5, 2048:
    # 3.9e-3 / 3.9e-3 — a 0.45° lobe on 5.6° texels); bound 1.3× the measured
    assert np.all(fe <= 1.3 * FLUX_ERR[n])
    # the truncation removes at most the lobe mass outside the cone
    assert np.all(np.abs(flux(got) - flux(ref)) / flux(ref) <= EPS ** ((n + 1) / n) + 1e-6)


def test_seam_rows_use_neighbouring_faces(probe):
    n = 256
    src = spatial_source(probe, n)
    s = src.shape[1]
    ker = spatial_kernel(src, n, "cubemap", TARGET, eps=EPS)
    m = ker.matrix
    face_of_col = ker.src_index // (s * s)
    row_of = {int(t): r for r, t in enumerate(ker.dst_index)}
    N = TARGET

    def faces(f, y, x):
        r = row_of[(f * N + y) * N + x]
        lo, hi = m.indptr[r], m.indptr[r + 1]
        w = np.bincount(face_of_col[m.indices[lo:hi]], weights=m.data[lo:hi], minlength=6)
        return w / w.sum()

    for f in range(6):
        edge = faces(f, N // 2, 0)  # left-edge texel: the lobe straddles the seam
        others = np.delete(edge, f)
        assert edge[f] > 0.3 and others.max() > 0.2, (f, edge)
        corner = faces(f, 0, 0)  # corner texel: three faces meet
        assert np.count_nonzero(corner > 0.05) == 3, (f, corner)
        centre = faces(f, N // 2, N // 2)
        assert centre[f] == pytest.approx(1.0)


def test_cached_kernel_gives_the_same_map(probe):
    """A second call reuses the cached kernel and returns the first call's map bit for
    bit (the speed of either against brute is measured in benchmarks/bench_spatial.py)."""
    for n in (256, 2048):
        spm.clear_cache()
        first = prefilter_spatial(probe, n, "cubemap", TARGET, eps=EPS)
        assert len(spm._CACHE) == 1
        again = prefilter_spatial(probe, n, "cubemap", TARGET, eps=EPS)
        assert len(spm._CACHE) == 1
        assert np.array_equal(first.pixels, again.pixels)


def test_kernel_cache_reused_and_bounded(probe):
    spm.clear_cache()
    src = spatial_source(probe, 64)
    a = spatial_kernel(src, 64, "cubemap", 8)
    other = src.with_pixels(src.pixels * 3)  # same grid, other image
    assert spatial_kernel(other, 64, "cubemap", 8) is a
    for k in range(spm.CACHE_SIZE + 2):
        spatial_kernel(src, 64 + k + 1, "cubemap", 4)
    assert len(spm._CACHE) <= spm.CACHE_SIZE
    assert spatial_kernel(src, 64, "cubemap", 8) is not a


def test_huge_exponent_is_nearest_texel(probe):
    # a lobe far narrower than a texel: discrete normalisation, no zero rows
    p = prefilter_spatial(probe, 1e6, "cubemap", 64)
    assert np.all(np.isfinite(p.pixels))
    assert rel_rmse_luminance(p, probe) <= 1e-7  # measured 0: one weight, normalised to 1
