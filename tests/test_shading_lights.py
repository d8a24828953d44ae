"""Local lights against closed forms (docs/conventions.md §5.1-§5.2, scale of §5.3), area lights
converging to them, shadows.  Specular forms are stated per test."""

from __future__ import annotations

import numpy as np
import pytest
from sphere_view import orthographic_sphere

from envmap.errors import UsageError
from envmap.shading import (
    AmbientLight,
    Camera,
    DirectionalLight,
    Material,
    Plane,
    PointLight,
    RectLight,
    ShadingScene,
    Sphere,
    SphereLight,
    render,
)
from envmap.shading.lights import rect_irradiance

F32_RTOL = 2e-6  # float32 output of float64 shading


def _sphere(mat, lights, n=24):
    return orthographic_sphere(mat, n, lights=lights, inside=0.99)


@pytest.mark.parametrize("model", ["phong", "blinn_phong"])
@pytest.mark.parametrize("normalized", [False, True])
def test_directional_and_ambient_closed_form(model, normalized):
    """I = C_A C_D k_A + C_L C_D k_D cos α + C_L C_S k_S S cos^h β at every pixel
    (literal form S = 1, normalised S = (h+1)/2 Phong, Blinn factor otherwise)."""
    cd, cs, ca, cl = (np.array(v) for v in ([0.8, 0.4, 0.2], [1, 0.9, 0.8], [0.1, 0.2, 0.3],
                                             [2.0, 1.5, 1.0]))  # fmt: skip
    ldir = np.array([0.4, 0.6, -0.7])
    ldir /= np.linalg.norm(ldir)
    h = 20.0
    mat = Material(model, tuple(cd), tuple(cs), 0.5, 0.6, 0.4, h, normalized=normalized)
    r, hit, n = _sphere(mat, (AmbientLight(tuple(ca)), DirectionalLight(tuple(ldir), tuple(cl))))
    e = np.array([0, 0, -1.0])
    cos_a = n @ ldir
    if model == "phong":
        rv = 2 * cos_a[:, None] * n - ldir
        base = np.maximum(rv @ e, 0)
    else:
        hv = (ldir + e) / np.linalg.norm(ldir + e)
        base = np.maximum(n @ hv, 0)
    s = _closed_form_scale(model, h) if normalized else 1.0
    lit = (cos_a > 0)[:, None]
    want = ca * cd * 0.5 + lit * (cl * cd * 0.6 * np.maximum(cos_a, 0)[:, None]
                                  + cl * cs * 0.4 * s * (base**h)[:, None])  # fmt: skip
    np.testing.assert_allclose(r.image.reshape(-1, 3)[hit], want, rtol=F32_RTOL, atol=1e-7)


def _closed_form_scale(model, h):
    """Energy normalisation S written out (docs/conventions.md §5.3; not read from envmap): Phong
    ``(h+1)/2``; Blinn–Phong ``1 / ((1/π) ∫_{N·ω>0} (N·H)^h dω)`` at E = N, where
    ``N·H = cos(θ/2)``: ``(1/π) 2π ∫_0^{π/2} cos^h(θ/2) sin θ dθ
    = 8 ∫_0^{π/4} cos^{h+1} t sin t dt = 8 (1 − 2^{−(h+2)/2}) / (h+2)``."""
    if model == "phong":
        return (h + 1.0) / 2.0
    return (h + 2.0) / (8.0 * (1.0 - 2.0 ** (-(h + 2.0) / 2.0)))


@pytest.mark.parametrize("h", [1.0, 8.0, 50.0, 300.0, 2000.0])
def test_blinn_closed_form_is_the_hemisphere_integral(h):
    """The Blinn closed form above against an independent quadrature of
    ``(1/π) ∫_{N·ω>0} cos^h(θ/2) dω`` (scipy.integrate.quad in θ)."""
    from scipy.integrate import quad

    val, _ = quad(lambda t: 2.0 * np.cos(t / 2.0) ** h * np.sin(t), 0.0, np.pi / 2.0,
                  epsabs=0.0, epsrel=1e-13, limit=200)  # fmt: skip
    # measured |rel. diff| ≤ 3e-16 (both are double-precision evaluations of one integral)
    assert 1.0 / val == pytest.approx(_closed_form_scale("blinn_phong", h), rel=1e-12)


def _course_points(mat, light, n, e):
    """(diffuse, specular) ``(m, 3)`` of points with normals ``n`` and views ``e``
    ``(m, 3)`` under one light, through the renderer's light loop (no shadows)."""
    from envmap.shading.materials import gather
    from envmap.shading.raycast import Geometry
    from envmap.shading.render import _light_terms

    p = np.zeros_like(n)
    arr = gather([mat], np.zeros(len(n), int), np.broadcast_to(mat.C_D, n.shape).copy())
    return _light_terms(Geometry(()), (light,), p, n, n, e, arr, False)


@pytest.mark.parametrize("h", [1.0, 8.0, 50.0, 300.0, 2000.0])
@pytest.mark.parametrize("model", ["phong", "blinn_phong"])
def test_normalised_direct_specular_matches_reference_shading(model, h):
    """Normalised specular of a directional light vs probes_synth.reference_shading (the
    oracle, with its own lobe normalisation) of a tiny sun disk in the same direction with
    the same irradiance (``C_L = L_sun sin² r``, docs/conventions.md §5.3), black sky, k_D = 0.
    Views at 0°, 40° and 75° from a base normal; normals scattered about the half vector
    by ~2/√h so that the whole lobe, down to 1e-3 of its peak, is sampled."""
    from probes_synth import Sun, reference_shading

    rng = np.random.default_rng(7)
    ldir = np.array([0.3, 0.5, -0.8])
    ldir /= np.linalg.norm(ldir)
    rad, l_sun = np.radians(0.01), 1.0e6
    cs = np.array([1.0, 0.8, 0.6])
    mat = Material(model, (0.0, 0.0, 0.0), tuple(cs), 0.0, 0.0, 0.7, h, normalized=True)
    light = DirectionalLight(tuple(ldir), (l_sun * np.sin(rad) ** 2,) * 3)
    ns, es = [], []
    for ang in (0.0, 40.0, 75.0):  # angle between L and E is 2·ang: N·E = cos(ang) at N = H
        t = np.cross(ldir, [0.0, 0.0, 1.0])
        t /= np.linalg.norm(t)
        c, s_ = np.cos(np.radians(2 * ang)), np.sin(np.radians(2 * ang))
        e = c * ldir + s_ * np.cross(t, ldir)
        hv = (ldir + e) / np.linalg.norm(ldir + e)
        spread = min(2.0 / np.sqrt(h if model == "phong" else h / 4), 0.6)
        nn = hv + spread * rng.normal(size=(60, 3)) / np.sqrt(3)
        ns.append(nn / np.linalg.norm(nn, axis=1, keepdims=True))
        es.append(np.broadcast_to(e, (60, 3)))
    n, e = np.concatenate(ns), np.concatenate(es)
    got = _course_points(mat, light, n, e)[1]
    ref = reference_shading(lambda d: np.zeros(d.shape[:-1] + (3,)), n, e, mat,
                            sun=Sun(tuple(ldir), rad, (l_sun,) * 3),
                            samples=4, batches=2)  # fmt: skip
    big = ref.specular[:, 1] > 1e-3 * ref.specular[:, 1].max()
    assert big.sum() >= 60  # the lobe is sampled, not only its zeros
    err = np.abs(got - ref.specular) / ref.specular.max(axis=0)
    print(f"\n{model} h={h}: max |Δ|/peak {err.max():.2e}, {big.sum()} points in the lobe")
    # the reference averages the lobe over the 0.01° cap (a curvature term ∝ h r²), the
    # light is a point: measured max |Δ|/peak ≈ 1.1e-8·h (2.3e-8 at h = 1, 2.3e-5 at
    # h = 2000, both models).  Bound 3e-8·h + 1e-7, ~2.5× the measured value at every h:
    # a wrong S by 0.01 % shows.
    assert err.max() <= 3e-8 * h + 1e-7


def _plane_points(lights, mat, n=16, shapes=()):
    """Plane y = 0 seen from above (orthographic, looking down −Y): points and image."""
    cam = Camera((0, 5, 0), (0, 0, 0), (0, 0, 1), n, n, "orthographic", ortho_height=2.0)
    o, _ = cam.rays()
    p = o.reshape(-1, 3) * np.array([1, 0, 1])
    sc = ShadingScene(cam, (Plane((0, 0, 0), (0, 1, 0), 1.0, "m"), *shapes), {"m": mat}, lights)
    return p, render(sc, background=False)


def test_point_light_falloff_closed_form():
    """Diffuse C_L0/(k_c + k_l d + k_q d²) C_D k_D cos α on a plane (no specular)."""
    mat = Material("phong", (0.5, 0.6, 0.7), k_D=0.8, k_S=0.0)
    pos = np.array([0.3, 1.5, -0.2])
    light = PointLight(tuple(pos), (4.0, 4.0, 4.0), k_c=0.5, k_l=0.25, k_q=1.0)
    p, r = _plane_points((light,), mat)
    v = pos - p
    d = np.linalg.norm(v, axis=1)
    want = (
        (4.0 / (0.5 + 0.25 * d + d * d) * (v[:, 1] / d))[:, None] * 0.8 * np.array([0.5, 0.6, 0.7])
    )
    np.testing.assert_allclose(r.image.reshape(-1, 3), want, rtol=F32_RTOL)


def test_sphere_light_converges_to_closed_form():
    """A uniform sphere light fully above the horizon: E = π L_e sin²α cos θ, so (C_L =
    E/π) I_D = k_D C_D L_e sin²α cos θ; the sampled estimate converges to it."""
    mat = Material("phong", (1.0, 1.0, 1.0), k_D=1.0, k_S=0.0)
    c, rad = np.array([0.4, 1.2, 0.1]), 0.5
    errs = []
    for k in (4, 16, 64, 256):
        p, r = _plane_points((SphereLight(tuple(c), rad, (3.0, 3.0, 3.0), k),), mat)
        w = c - p
        dc = np.linalg.norm(w, axis=1)
        want = 3.0 * (rad / dc) ** 2 * (w[:, 1] / dc)
        errs.append(float(np.sqrt(np.mean((r.image.reshape(-1, 3)[:, 0] - want) ** 2))
                          / np.sqrt(np.mean(want**2))))  # fmt: skip
    # stratified cone sampling (deterministic): measured 3.3e-2, 1.1e-2, 2.8e-3, 7.3e-4
    # at k = 4 … 256 (~k^(-0.7)); bound 1e-3 at k = 256 (1.4×)
    assert errs[-1] < 1e-3
    assert all(b < a for a, b in zip(errs, errs[1:], strict=False))


def test_rect_light_converges_to_lambert_polygon_formula():
    """Diffuse from a one-sided rect light vs Lambert's polygon formula (exact)."""
    mat = Material("phong", (1.0, 1.0, 1.0), k_D=1.0, k_S=0.0)
    kw = dict(center=(0.2, 1.0, 0.0), u=(0.6, 0.0, 0.0), v=(0.0, 0.0, 0.4), radiance=(2, 2, 2))
    errs = []
    for k in (4, 16, 64, 256):
        light = RectLight(**kw, samples=k)
        p, r = _plane_points((light,), mat)
        want = rect_irradiance(light, p, np.array([0.0, 1.0, 0.0]))[:, 0] / np.pi
        errs.append(float(np.sqrt(np.mean((r.image.reshape(-1, 3)[:, 0] - want) ** 2))
                          / np.sqrt(np.mean(want**2))))  # fmt: skip
    # measured 0.11, 2.8e-2, 6.6e-3, 1.9e-3 at k = 4 … 256 (deterministic strata);
    # bound 2.5e-3 at k = 256 (1.3×)
    assert errs[-1] < 2.5e-3
    assert errs[-1] < errs[0] / 5


def _shade_point(lights, shapes, p, n):
    """Diffuse of one surface point (k_D C_D = 1) through the renderer's light loop
    (so occluders need not be hidden from a camera)."""
    from envmap.shading.materials import gather
    from envmap.shading.raycast import Geometry
    from envmap.shading.render import _light_terms

    p = np.atleast_2d(p).astype(float)
    n = np.broadcast_to(np.asarray(n, float), p.shape).copy()
    mat = gather([Material("phong", (1, 1, 1), k_D=1.0, k_S=0.0)], np.zeros(len(p), int),
                 np.ones((len(p), 3)))  # fmt: skip
    d, _ = _light_terms(Geometry(tuple(shapes)), lights, p, n, n, n, mat, True)
    return d[:, 0]


def test_soft_shadow_of_coaxial_occluder():
    """A sphere occluder on the axis between a point and a sphere light hides the inner
    cone: I_D = k_D C_D L_e (sin²α_l − sin²α_o) exactly (cone sampling)."""
    light = SphereLight((0.0, 3.0, 0.0), 0.6, (1.0, 1.0, 1.0), 1024)
    occ = Sphere((0.0, 1.0, 0.0), 0.1, "default")
    got = _shade_point((light,), (occ,), [0, 0, 0], [0, 1, 0])[0]
    # 1024 stratified cone samples, the occluder's rim cuts through strata: measured
    # −1.24e-3 relative; bound 2e-3 (1.6×)
    assert got == pytest.approx((0.6 / 3.0) ** 2 - (0.1 / 1.0) ** 2, rel=2e-3)
    free = _shade_point((light,), (), [0, 0, 0], [0, 1, 0])[0]
    # unoccluded: only the strata's quadrature error, measured −1.9e-6; bound 5e-6
    assert free == pytest.approx((0.6 / 3.0) ** 2, rel=5e-6)


def test_hard_shadow_is_exactly_the_umbra():
    """Point light: a plane point is dark iff its segment to the light passes the
    occluder sphere (points within 1e-3 of the umbra's edge are skipped)."""
    light = PointLight((0.0, 3.0, 0.0), (9.0, 9.0, 9.0))
    c, rad = np.array([0.1, 1.0, 0.0]), 0.3
    g = np.linspace(-1, 1, 21)
    p = np.stack(np.meshgrid(g, [0.0], g), -1).reshape(-1, 3)
    got = _shade_point((light,), (Sphere(tuple(c), rad, "default"),), p, [0, 1, 0])
    lp = np.array([0.0, 3.0, 0.0])
    d = (lp - p) / np.linalg.norm(lp - p, axis=1, keepdims=True)
    t = np.sum((c - p) * d, axis=1)
    miss = np.linalg.norm(p + t[:, None] * d - c, axis=1) - rad  # < 0: blocked
    clear = np.abs(miss) > 1e-3
    assert np.all((got[clear] == 0) == (miss[clear] < 0))
    assert np.any(miss < 0) and np.any(miss > 0)


def test_terms_switch_off():
    mat = Material("phong", (1.0, 1.0, 1.0), k_A=0.5, k_D=1.0, k_S=0.5)
    lights = (AmbientLight((0.2, 0.2, 0.2)), PointLight((0.0, 3.0, 0.0), (9.0, 9.0, 9.0)))
    cam = Camera((0, 5, 0), (0, 0, 0), (0, 0, 1), 8, 8, "orthographic", ortho_height=2.0)
    sc = ShadingScene(cam, (Plane((0, 0, 0), (0, 1, 0), 1.0, "m"),), {"m": mat}, lights)
    only = render(sc, terms=["ambient"], background=False)
    np.testing.assert_allclose(only.image, 0.1)  # C_A k_A C_D
    assert np.all(only.layers["diffuse"] == 0) and np.all(only.layers["specular"] == 0)
    both = render(sc, background=False)
    total = sum(both.layers[k] for k in ("ambient", "diffuse", "specular"))
    np.testing.assert_allclose(both.image, total, rtol=1e-6)
    with pytest.raises(UsageError, match="unknown shading term"):
        render(sc, terms=["difuse"])


def test_light_validation():
    with pytest.raises(UsageError):
        PointLight(k_c=0, k_l=0, k_q=0)
    with pytest.raises(UsageError):
        RectLight(u=(1, 0, 0), v=(2, 0, 0))
    with pytest.raises(UsageError):
        SphereLight(radius=0)
