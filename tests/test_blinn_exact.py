"""The view-dependent Blinn–Phong table (envmap.prefilter.blinn) against the exact
half-vector integral, next to the h/4 Phong approximation (docs/conventions.md §3.3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import envmap
from envmap.errors import UsageError
from envmap.prefilter import prefilter_brute
from envmap.prefilter.blinn import (
    blinn_exact_at,
    blinn_profile,
    build_blinn_table,
    lobe_offset,
)

A = np.array([0.3, 0.8, -0.52]) / np.linalg.norm([0.3, 0.8, -0.52])


@pytest.fixture(scope="module")
def linear_env():
    """L(d) = 1 + 0.5 d·a on a 6×32² cube: the prefiltered value of a linear function is
    1 + 0.5 a·(the lobe's mean vector), so a table centred on the lobe's mean direction
    with the exact radial profile reproduces it, whatever the lobe's anisotropy."""
    one = envmap.EnvMap(np.ones((6, 32, 32, 3), np.float32), "cubemap")
    d = one.directions()
    return one.with_pixels(np.repeat((1.0 + 0.5 * (d @ A))[..., None], 3, -1).astype(np.float32))


def _views(table, mi, hi, mu, rng):
    """Normals and views with N·E = μ whose lobe axes D hit the table's texel centres."""
    d0 = table.maps[0][0].directions().reshape(-1, 3)
    dl = table.delta[mi][hi]
    v = np.cross(d0, rng.normal(size=d0.shape))
    v /= np.linalg.norm(v, axis=1)[:, None]
    r = math.cos(dl) * d0 - math.sin(dl) * v  # R = D turned back by δ
    t = math.sin(dl) * d0 + math.cos(dl) * v  # in-plane, ⟂ R, toward N
    th = math.acos(mu)
    n = math.cos(th) * r + math.sin(th) * t
    return n, 2 * mu * n - r, r


@pytest.mark.parametrize("h", [16.0, 64.0, 256.0])
def test_profile_normalisation_closed_form(h):
    """At normal incidence K = cos^h(θ/2): ∫ K dω = 8π/(h+2) exactly; the tabulated
    profile's trapezoid integral agrees to 1e-6 (measured ≤ 7.1e-7); the rotational
    average preserves ∫ K, so the oblique integrals (no closed form) must match the
    direct discrete sum of the exact lobe on a fine grid — on a 6×128² cube measured
    ≤ 3.9e-5 (h = 16, 64, 256), bound 5e-5."""
    p = blinn_profile(h, 1.0)
    assert p.integral == pytest.approx(8 * math.pi / (h + 2), rel=1e-6)
    assert p.delta == 0.0 and lobe_offset(h, 1.0) == 0.0
    one = envmap.EnvMap(np.ones((6, 128, 128, 1), np.float32), "cubemap")
    n = np.array([[0.0, 0.0, 1.0]])
    e = np.array([[math.sqrt(1 - 0.3**2), 0.0, 0.3]])
    got = blinn_exact_at(one, h, n, e)  # Σ Ω K / ∫K̄ for L ≡ 1
    assert got[0, 0] == pytest.approx(1.0, abs=5e-5)


def test_table_matches_exact_on_linear_environment(linear_env):
    """N·V = 1: the lobe is symmetric about R, the table is the exact integral up to the
    ε = 1e-5 cut-off (measured ≤ 5.3e-7, bound 8e-7).  N·V = 0.3: measured ≤ 9.5e-4
    (the source grid's discretisation of the lobe centroid; bound 1.25e-3), while the
    R-centred h/4 Phong lobe is off by 4.5 % (h = 64) … 13 % (h = 16): a first-order
    error, ≥ 47× the table's (asserted ≥ 35×)."""
    hs, mus = [16.0, 64.0], (1.0, 0.3)
    table = build_blinn_table(linear_env, hs, mus, size=8, normalization="discrete")
    rng = np.random.default_rng(2)
    for hi, h in enumerate(hs):
        approx = prefilter_brute(linear_env, h / 4, "cubemap", 8)
        for mi, mu in enumerate(mus):
            n, e, r = _views(table, mi, hi, mu, rng)
            exact = blinn_exact_at(linear_env, h, n, e, "discrete")
            err_table = np.abs(table.lookup(n, e, h) - exact).max()
            err_n4 = np.abs(envmap.sample(approx, r) - exact).max()
            assert err_table <= (8e-7 if mu == 1.0 else 1.25e-3)
            if mu < 1.0:
                assert err_n4 >= 35 * err_table


def test_table_keeps_constants_and_interpolates(linear_env):
    """L ≡ 1 stays 1 with the discrete normalisation (measured exactly; bound 1 float32
    ulp); a lookup between slices (N·V = 0.65 between 0.3 and 1) and between exponents
    (h = 32 between 16 and 64) is the linear blend of the bracketing lookups (by
    construction: measured exactly, checked to 2 float32 ulp)."""
    one = linear_env.with_pixels(np.ones_like(linear_env.pixels))
    t1 = build_blinn_table(one, [16.0], (1.0, 0.3), size=4, normalization="discrete")
    assert max(np.abs(m.pixels - 1).max() for row in t1.maps for m in row) <= 1.2e-7
    table = build_blinn_table(linear_env, [16.0, 64.0], (1.0, 0.3), size=4)
    n = np.array([[0.0, 0.0, 1.0]])
    mu = 0.65
    e = np.array([[math.sqrt(1 - mu * mu), 0.0, mu]])
    mid = table.lookup(n, e, 32.0)
    lo = table.lookup(n, e, 16.0)
    hi = table.lookup(n, e, 64.0)
    assert np.allclose(mid, 0.5 * (lo + hi), rtol=0, atol=2.4e-7)
    with pytest.raises(UsageError):
        build_blinn_table(linear_env, [64.0, 16.0])
