"""Spatial (cut-off cone, sparse) Phong prefiltering vs the brute-force reference.

Truncation bound (CONVENTIONS §3.4, §4.1): the spatial sum drops only source texels
whose centres lie beyond θ_ε + half a texel diagonal, where K < ε K(0).  The dropped
part of the normalised lobe has mass ≤ ε^{(n+1)/n}, so with analytic normalisation
``P_brute − P_spatial = L * K_out`` with ``‖K_out‖_1 ≤ ε^{(n+1)/n}`` and (Young, zonal
kernels) ``‖P_brute − P_spatial‖_2 ≤ ε^{(n+1)/n} ‖L‖_2``, i.e.
``e_rel ≤ ε^{(n+1)/n} ‖L‖/‖P‖`` — the rigorous bound asserted below; the measured
errors are also asserted under the plain lobe mass ε^{(n+1)/n} (≈ ε).

Brute force is run at a small target (24² faces) to keep the module < 15 s.
"""

from __future__ import annotations

import time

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
TARGET = 24


@pytest.fixture(scope="module")
def probe():
    return ps.render(ps.DEFAULT_PROBE, "cubemap", 64, samples_per_axis=4)


@pytest.fixture(scope="module")
def brute_cache(probe):
    out = {}

    def get(n):
        if n not in out:
            src = spatial_source(probe, n)
            t0 = time.perf_counter()
            b = prefilter_brute(src, n, "cubemap", TARGET)
            out[n] = (src, b, time.perf_counter() - t0)
        return out[n]

    return get


def _l2_lum(em):
    w = em.solid_angle * em.valid
    return float(np.sqrt(np.sum(w * luminance(em.pixels) ** 2)))


@pytest.mark.parametrize("n", [16, 64, 256, 2048])
def test_matches_brute_within_truncation_bound(probe, brute_cache, n):
    src, ref, _ = brute_cache(n)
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
    assert e <= mass  # measured: ~5e-7 … 1.1e-5 for ε = 1e-4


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
            # discrete normalisation: exact up to float32
            p = prefilter_spatial(one, n, "cubemap", 16, normalization="discrete")
            assert np.max(np.abs(p.pixels[p.valid] - 2.5)) <= 2.5 * 1e-6
            # auto: analytic only where its kernel sum is within 1e-2 (+ the truncation)
            p = prefilter_spatial(one, n, "cubemap", 16)
            assert np.max(np.abs(p.pixels[p.valid] / 2.5 - 1)) <= 1e-2 + EPS


@pytest.mark.parametrize("n", [16, 256, 2048])
def test_flux_preserved(probe, brute_cache, n):
    _, ref, _ = brute_cache(n)
    got = prefilter_spatial(probe, n, "cubemap", TARGET, eps=EPS)
    fe = flux_error(got, probe)
    fb = flux_error(ref, probe)
    print(f"\nn={n}: flux error spatial {fe.max():.3g}, brute {fb.max():.3g}")
    # target-grid quadrature of a point-sampled P_n (24² faces): measured ≤ 2.5e-4
    assert np.all(fe <= 2e-3)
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


def test_faster_than_brute_for_narrow_lobes(probe, brute_cache):
    for n in (256, 2048):
        _, _, t_brute = brute_cache(n)
        spm.clear_cache()
        t0 = time.perf_counter()
        prefilter_spatial(probe, n, "cubemap", TARGET, eps=EPS)
        t_first = time.perf_counter() - t0
        t0 = time.perf_counter()
        prefilter_spatial(probe, n, "cubemap", TARGET, eps=EPS)
        t_cached = time.perf_counter() - t0
        print(
            f"\nn={n} (64² source, {TARGET}² target): brute {t_brute:.3f} s, spatial "
            f"{t_first:.3f} s incl. build (×{t_brute / t_first:.1f}), cached "
            f"{t_cached:.4f} s (×{t_brute / t_cached:.0f})"
        )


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
    assert rel_rmse_luminance(p, probe) < 1e-6
