"""Real SH (docs/conventions.md §4.3–4.6): basis, projection, irradiance, windows, export."""

from __future__ import annotations

import math

import numpy as np
import pytest
from oracle_projections import render as oracle_render

import envmap
from envmap.errors import UsageError
from envmap.prefilter import (
    SH,
    SH_WINDOWS,
    sh_basis,
    sh_convolve_cos_power,
    sh_evaluate,
    sh_irradiance_map,
    sh_project,
    sh_to_diffuse,
    sh_to_irradiance,
    sh_to_json,
    sh_window,
)

PI = math.pi
#: float64 rounding of sums of O(100) terms of size O(1)
TOL_EXACT = 1e-13


def quadrature(n: int):
    """Gauss–Legendre (z) × uniform (φ) rule: exact for polynomials of degree < 2n in z
    and trig degree < 2n in φ."""
    z, wz = np.polynomial.legendre.leggauss(n)
    phi = (np.arange(2 * n) + 0.5) * (PI / n)
    s = np.sqrt(1 - z * z)[:, None]
    d = np.stack(np.broadcast_arrays(s * np.cos(phi), s * np.sin(phi), z[:, None]), -1)
    w = np.broadcast_to(wz[:, None] * (PI / n), d.shape[:2])
    return d.reshape(-1, 3), w.reshape(-1)


def project_fn(fn, order: int, n: int = 24) -> SH:
    """Exact (for polynomials) SH projection of an analytic function by quadrature."""
    d, w = quadrature(n)
    return SH(sh_basis(d, order).T @ (fn(d) * w[:, None]), order)


def rand_dirs(rng, n: int) -> np.ndarray:
    d = rng.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def delta_sh(s: np.ndarray, window: str = "none") -> SH:
    """Unit-weight delta at s: L_lm = Y_lm(s); ∫ δ max(N·ω, 0) dω = max(N·s, 0), i.e.
    unit irradiance at normal incidence (normalisation factor 1)."""
    return sh_window(SH(sh_basis(s, 2)[:, None], 2), window)


# ---- basis ---------------------------------------------------------------------------
@pytest.mark.parametrize("order", [0, 1, 2, 5, 8])
def test_orthonormal(order):
    # rule exact for degree ≤ 2·8 → Gram = I up to rounding; 1e-10 per the brief
    d, w = quadrature(12)
    y = sh_basis(d, order)
    gram = y.T @ (y * w[:, None])
    assert np.abs(gram - np.eye(gram.shape[0])).max() <= 1e-10


def test_table_l_le_2(rng):
    d = rand_dirs(rng, 200)
    x, y, z = d.T
    c0, c1 = 1 / (2 * math.sqrt(PI)), math.sqrt(3 / (4 * PI))
    c2, c3, c4 = 0.5 * math.sqrt(15 / PI), 0.25 * math.sqrt(5 / PI), 0.25 * math.sqrt(15 / PI)
    ref = np.stack(
        [np.full_like(x, c0), c1 * y, c1 * z, c1 * x, c2 * x * y, c2 * y * z,
         c3 * (3 * z * z - 1), c2 * x * z, c4 * (x * x - y * y)], -1
    )  # fmt: skip
    assert np.abs(sh_basis(d, 2) - ref).max() <= 1e-14
    # higher orders extend the same table
    assert np.abs(sh_basis(d, 6)[:, :9] - ref).max() <= 1e-14


def test_basis_normalises_and_nan():
    y = sh_basis([[0.0, 0.0, 2.0], [0.0, 0.0, 0.0]], 2)
    assert np.allclose(y[0], sh_basis([0, 0, 1.0], 2), atol=1e-15)
    assert np.isnan(y[1]).all()


# ---- irradiance closed forms ---------------------------------------------------------
def test_constant_gives_pi(rng):
    n = rand_dirs(rng, 100)
    sh = project_fn(lambda d: np.ones((len(d), 1)), 4)
    assert np.abs(sh_to_irradiance(sh, n) - PI).max() <= TOL_EXACT
    assert np.abs(sh_to_diffuse(sh, n) - 1).max() <= TOL_EXACT


def _quad_irr(n, b_mat, b_vec, c):
    """Closed form: ∫ (ωᵀBω + b·ω + c) max(N·ω,0) dω = tr(B (π/4)(I + NNᵀ)) + (2π/3) b·N + πc."""
    m = 0.25 * PI * (np.eye(3)[None] + n[:, :, None] * n[:, None, :])
    return np.einsum("ij,nij->n", b_mat, m) + (2 * PI / 3) * n @ b_vec + PI * c


@pytest.mark.parametrize(
    "name, fn, b_mat, b_vec, c",
    [
        ("1+y", lambda d: 1 + d[:, 1:2], np.zeros((3, 3)), np.array([0, 1.0, 0]), 1.0),
        ("x^2", lambda d: d[:, 0:1] ** 2, np.diag([1.0, 0, 0]), np.zeros(3), 0.0),
        ("xz+3y^2", lambda d: (d[:, 0] * d[:, 2] + 3 * d[:, 1] ** 2)[:, None],
         np.array([[0, 0, 0.5], [0, 3.0, 0], [0.5, 0, 0]]), np.zeros(3), 0.0),
    ],
)  # fmt: skip
def test_polynomial_exact(rng, name, fn, b_mat, b_vec, c):
    n = rand_dirs(rng, 100)
    ref = _quad_irr(n, b_mat, b_vec, c)
    for order in (2, 4):  # bands > 2 of a degree-2 polynomial are 0
        got = sh_to_irradiance(project_fn(fn, order), n)[:, 0]
        assert np.abs(got - ref).max() <= TOL_EXACT, name


def test_one_plus_y_latlong_quadrature(rng):
    # same anchor through a real 256×512 lat-long: texel-centre quadrature error only.
    # Measured max |ΔE| = 5.0e-5 over the 200 normals (midpoint rule in θ, O(1/H²)),
    # i.e. 1.6e-5 relative to π; bound 6.5e-5 (1.3×, deterministic quadrature).
    d = envmap.EnvMap(np.ones((256, 512, 1)), "latlong").directions()
    em = envmap.EnvMap(1 + d[..., 1:2], "latlong")
    n = rand_dirs(rng, 200)
    err = np.abs(sh_to_irradiance(sh_project(em, 2), n)[:, 0] - (PI + 2 * PI / 3 * n[:, 1]))
    assert err.max() <= 6.5e-5


# ---- directional light, windows ------------------------------------------------------
def _delta_curve(window: str, t: np.ndarray) -> np.ndarray:
    s = np.array([0.3, -0.5, 0.8])
    s /= np.linalg.norm(s)
    # normals at N·s = t in an arbitrary plane through s
    u = np.cross(s, [1.0, 0, 0])
    u /= np.linalg.norm(u)
    n = t[:, None] * s + np.sqrt(1 - t * t)[:, None] * u
    return sh_to_irradiance(delta_sh(s, window), n)[:, 0]


def test_delta_e9():
    t = np.linspace(-1, 1, 2001)
    e = _delta_curve("none", t)
    assert np.abs(e - (15 * t * t + 16 * t + 3) / 32).max() <= 1e-14
    tm = np.array([-8 / 15])
    assert _delta_curve("none", tm)[0] == pytest.approx(-19 / 480, abs=1e-15)  # −0.0396


def test_nonnegative_window():
    t = np.linspace(-1, 1, 2001)
    e = _delta_curve("nonnegative", t)
    assert np.abs(e - 3 / 16 * (1 + t) ** 2).max() <= 1e-14
    assert e.min() >= -1e-15
    # Hann / Lanczos do not remove negativity (§4.6: −0.047, −0.034; 2 printed digits)
    assert _delta_curve("hann", t).min() == pytest.approx(-0.047, abs=5e-4)
    assert _delta_curve("lanczos", t).min() == pytest.approx(-0.034, abs=5e-4)


@pytest.mark.parametrize("name", SH_WINDOWS.names())
def test_windows_keep_flux(rng, name):
    sh = SH(rng.normal(size=(9, 3)), 2)
    out = sh_window(sh, name)
    assert np.array_equal(out.coeffs[0], sh.coeffs[0])


def test_nonnegative_window_order_check():
    with pytest.raises(UsageError):
        sh_window(SH(np.zeros((16, 1)), 3), "nonnegative")
    with pytest.raises(UsageError):
        sh_window(SH(np.zeros((9, 1)), 2), "hanning_typo")


def test_convolve_n1_is_diffuse(rng):
    sh = SH(rng.normal(size=(25, 3)), 4)
    n = rand_dirs(rng, 50)
    p1 = sh_evaluate(sh_convolve_cos_power(sh, 1.0), n)
    assert np.abs(p1 - sh_to_diffuse(sh, n)).max() <= TOL_EXACT
    e = sh_evaluate(sh_convolve_cos_power(sh, 1.0, normalized=False), n)
    assert np.abs(e - sh_to_irradiance(sh, n)).max() <= TOL_EXACT


def test_convolve_matches_direct_integral():
    # â_l(n) = (n+1) I_l(n) against direct Gauss–Legendre integration of the lobe
    from numpy.polynomial import legendre

    n, order = 7.5, 10
    t, w = np.polynomial.legendre.leggauss(200)
    t, w = (t + 1) / 2, w / 2  # [0, 1]
    ref = [(n + 1) * np.sum(w * t**n * legendre.legval(t, [0] * l + [1])) for l in range(11)]
    sh = SH(np.ones((121, 1)), order)
    got = sh_convolve_cos_power(sh, n).coeffs[[l * l + l for l in range(11)], 0]
    assert np.abs(got - ref).max() <= 1e-12  # 200-point rule, smooth integrand


# ---- projection paths ----------------------------------------------------------------
def test_latlong_fast_path_equals_generic(rng):
    em = envmap.EnvMap(rng.random((64, 128, 3)), "latlong")
    for order in (2, 6):
        a = sh_project(em, order).coeffs
        b = sh_project(em, order, method="generic").coeffs
        # measured 4.3e-14 (float64 summation order); bound 1e-13
        assert np.abs(a - b).max() <= 1e-13 * np.abs(b).max()


def _smooth_env(d):
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    r = 1.0 + 0.5 * y + 0.3 * np.exp(3 * (0.6 * x + 0.8 * z - 1))
    return np.stack([r, r * (0.8 + 0.1 * x), r * (1.0 - 0.2 * z * y)], -1)


@pytest.mark.parametrize("proj", ["cubemap", "octahedral"])
def test_projections_agree(proj):
    # same analytic environment rendered (texel averages, 4² samples each) into each projection;
    # order-4 coefficients differ only by texel-averaging / quadrature error, measured
    # 1.51e-4 (cube 64) and 1.08e-4 (octahedral 128) relative to |L00|; bound 2e-4 /
    # 1.4e-4 (1.3×; deterministic renders, with the tests' geometry oracle,
    # independent of envmap.projections).
    ref = sh_project(oracle_render(_smooth_env, "latlong", 128, samples_per_axis=4), 4).coeffs
    got = sh_project(
        oracle_render(_smooth_env, proj, 64 if proj == "cubemap" else 128, samples_per_axis=4), 4
    )
    bound = 2e-4 if proj == "cubemap" else 1.4e-4
    assert np.abs(got.coeffs - ref).max() <= bound * np.abs(ref[0]).max()


def test_world_from_probe_rotation(rng):
    # rotated content: SH of the map with Q equals SH of fn(Q⁻¹ d) rendered directly
    q = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])  # R_y(90°)
    em = oracle_render(_smooth_env, "latlong", 64, samples_per_axis=2)
    a = sh_project(em.with_meta(world_from_probe=q), 2).coeffs
    b = sh_project(
        oracle_render(_smooth_env, "latlong", 64, samples_per_axis=2, rotation=q), 2
    ).coeffs
    # the oracle rotates exactly what the map's world_from_probe rotates: measured
    # 4.8e-16 (float64 rounding); bound 1e-14
    assert np.abs(a - b).max() <= 1e-14 * np.abs(b[0]).max()


def test_irradiance_map():
    # constant L = 2 → Ē = 2; the residual is the lat-long texel-centre quadrature of
    # L20 (O(1/H²)): measured 2.4e-4 at H = 32, 1.50e-5 at H = 128; bound 2e-5.
    em = envmap.EnvMap(np.full((128, 256, 3), 2.0), "latlong")
    out = sh_irradiance_map(em, "cubemap", 8, window="hann")
    assert out.projection.name == "cubemap" and out.shape == (6, 8, 8)
    assert np.abs(out.pixels - 2.0).max() <= 2e-5


# ---- value and export ----------------------------------------------------------------
def test_sh_value_immutable_and_validated():
    sh = SH(np.zeros((9, 3)), 2)
    with pytest.raises(ValueError):
        sh.coeffs[0, 0] = 1
    with pytest.raises(UsageError):
        SH(np.zeros((8, 3)), 2)


def test_json_export(rng):
    sh = SH(rng.normal(size=(16, 3)), 3)
    js = sh_to_json(sh)
    assert js["order"] == 3 and "Condon" in js["basis"]
    assert np.allclose(js["coefficients"], sh.coeffs, rtol=0, atol=0)
    assert np.allclose(np.reshape(js["threejs"], (9, 3)), sh.coeffs[:9], rtol=0, atol=0)
    # Filament pre-scaled form evaluates Ē with the shader polynomial
    n = rand_dirs(rng, 20)
    x, y, z = n.T
    p = np.stack([np.ones_like(x), y, z, x, y * x, y * z, 3 * z * z - 1, z * x, x * x - y * y])
    fil = p.T @ np.asarray(js["filament"])
    sh2 = SH(sh.coeffs[:9], 2)
    assert np.abs(fil - sh_to_diffuse(sh2, n)).max() <= TOL_EXACT
