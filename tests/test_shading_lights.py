"""Local lights against closed forms (CONVENTIONS §5.1-§5.2, scale of §5.3), area lights
converging to them, shadows.  Specular forms are stated per test."""

from __future__ import annotations

import numpy as np
import pytest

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
    cam = Camera((0, 0, -5), (0, 0, 0), (0, 1, 0), n, n, "orthographic", ortho_height=2.0)
    o, _ = cam.rays()
    o = o.reshape(-1, 3)
    x, y = o[:, 0], o[:, 1]
    hit = x * x + y * y < 0.99
    nrm = np.stack([x, y, -np.sqrt(np.maximum(1 - x * x - y * y, 0))], axis=1)[hit]
    r = render(ShadingScene(cam, (Sphere((0, 0, 0), 1, "m"),), {"m": mat}, lights),
               background=False)  # fmt: skip
    return r, hit, nrm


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
    s = mat.specular_scale()
    lit = (cos_a > 0)[:, None]
    want = ca * cd * 0.5 + lit * (cl * cd * 0.6 * np.maximum(cos_a, 0)[:, None]
                                  + cl * cs * 0.4 * s * (base**h)[:, None])  # fmt: skip
    np.testing.assert_allclose(r.image.reshape(-1, 3)[hit], want, rtol=F32_RTOL, atol=1e-7)
    if normalized and model == "phong":
        assert s == pytest.approx((h + 1) / 2)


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
    # stratified cone sampling: error ~ k^(-3/4); measured 1.4e-2 … 1.5e-4
    assert errs[-1] < 3e-3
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
    assert errs[-1] < 5e-3  # measured ≈ 1e-3 at 256 samples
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
    # 1024 stratified cone samples, the occluder's rim cuts through strata: ≤ 1 %
    assert got == pytest.approx((0.6 / 3.0) ** 2 - (0.1 / 1.0) ** 2, rel=0.01)
    free = _shade_point((light,), (), [0, 0, 0], [0, 1, 0])[0]
    assert free == pytest.approx((0.6 / 3.0) ** 2, rel=1e-3)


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
