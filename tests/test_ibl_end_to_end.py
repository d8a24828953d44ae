"""IBL specular end to end (issue 13): a sphere lit through the auto chain against
:func:`probes_synth.reference_shading`, and the horizon-gated lobe quadratures of
:mod:`envmap.shading.lobe_quadrature` that ``specular_integral="exact"`` adds.

Independent references: the Blinn lobe's closed-form integral at normal incidence
(docs/conventions.md §5.1, ``8 (1 − 2^{−(h+2)/2})/(h+2)``); brute-force midpoint sums
over a dense grid with the horizon as a mask (written here); probes_synth's reference
(importance-sampled sky, the sun over a 4096-point Fibonacci cap, its own lobes).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from full_res_reference import mean_radiance
from sphere_view import orthographic_sphere

import probes_synth as ps
from envmap.shading import Material, prepare_environment
from envmap.shading.lobe_quadrature import blinn_gated, blinn_sun, phong_below_horizon
from probes_synth.scene import DaylightSky, Scene, Sun

SKY_SUN = np.array([0.35, 0.6, 0.55]) / np.linalg.norm([0.35, 0.6, 0.55])


def _smooth_sky(d):
    """A smooth test radiance ``(k, 3)``: positive, varying in every direction."""
    d = np.asarray(d, dtype=np.float64)
    g = 1.0 + 0.6 * d[:, 0] + 0.3 * d[:, 2] ** 2 + 0.2 * d[:, 0] * d[:, 1]
    return np.stack([g, 1.5 - 0.4 * d[:, 1], np.exp(d[:, 2])], axis=1)


def _geometry(k=5, seed=3):
    """``k`` normals and views with N·E from near grazing to normal incidence."""
    rng = np.random.default_rng(seed)
    n = rng.normal(size=(k, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    a = np.cross(n, rng.normal(size=(k, 3)))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    mu = np.linspace(0.08, 0.97, k)
    e = mu[:, None] * n + np.sqrt(1 - mu**2)[:, None] * a
    return n, e


def _lobe_grid(axis, n_t, n_p, theta_max=math.pi / 2):
    """Midpoint directions ``(n_t·n_p, 3)`` and solid angles about ``axis`` up to
    ``theta_max``."""
    t = (np.arange(n_t) + 0.5) * theta_max / n_t
    p = (np.arange(n_p) + 0.5) * 2 * math.pi / n_p
    tt, pp = np.meshgrid(t, p, indexing="ij")
    a = np.cross(axis, [0.3, 0.5, 0.8])
    a /= np.linalg.norm(a)
    b = np.cross(axis, a)
    d = (np.cos(tt)[..., None] * axis + np.sin(tt)[..., None]
         * (np.cos(pp)[..., None] * a + np.sin(pp)[..., None] * b)).reshape(-1, 3)  # fmt: skip
    w = (np.sin(tt) * (theta_max / n_t) * (2 * math.pi / n_p)).reshape(-1)
    return d, w


# ---- the quadratures -------------------------------------------------------------------------
@pytest.mark.parametrize("h", [1.0, 10.0, 1000.0])
def test_blinn_gated_constant_at_normal_incidence_is_the_closed_form(h):
    """L = 1, E = N: (1/π) ∫_{N·ω>0} (N·H)^h dω = 8 (1 − 2^{−(h+2)/2})/(h+2)."""
    n = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]])
    got = blinn_gated(lambda d: np.ones((len(d), 1)), n, n, h)[:, 0]
    closed = 8 * (1 - 2 ** (-(h + 2) / 2)) / (h + 2)
    # measured ≤ 1e-7 relative at h = 1, 10 and 9.7e-7 at h = 1000 (whole rings only at
    # E = N; 16 Gauss–Legendre nodes in θ on cos^h); bound 3e-6, far below any shading
    # tolerance
    np.testing.assert_allclose(got, closed, rtol=3e-6)


@pytest.mark.parametrize("h", [1.0, 10.0, 50.0])
def test_blinn_gated_matches_a_dense_sum_at_oblique_views(h):
    """Oblique views (N·E 0.08 … 0.97): against a 200 × 400 midpoint sum over the
    upper hemisphere of N, horizon exact by construction, the literal Blinn kernel."""
    n, e = _geometry()
    got = blinn_gated(_smooth_sky, n, e, h)
    for i in range(len(n)):
        d, w = _lobe_grid(n[i], 200, 400)
        hv = d + e[i]
        hv /= np.linalg.norm(hv, axis=1, keepdims=True)
        k = np.maximum(hv @ n[i], 0) ** h * w / math.pi
        ref = k @ _smooth_sky(d)
        # measured ≤ 2.3e-5 relative (h = 50, N·E = 0.08), the dense sum's own error
        # (1.0e-5 on a 300 × 600 grid); bound 1e-4
        np.testing.assert_allclose(got[i], ref, rtol=1e-4)


@pytest.mark.parametrize("h", [1.0, 10.0, 1000.0])
def test_phong_below_horizon_matches_a_dense_masked_sum(h):
    """((h+1)/2π) ∫_{N·ω<0} L (R·ω)^h dω against a midpoint sum about R (300 × 600
    nodes to the lobe's 1e-9 cut-off) with the horizon as a mask."""
    n, e = _geometry()
    r = 2 * np.sum(n * e, axis=1, keepdims=True) * n - e
    got = phong_below_horizon(_smooth_sky, r, n, h)
    full = 0.0
    for i in range(len(n)):
        tmax = min(math.pi / 2, math.acos(1e-9 ** (1 / h)))
        d, w = _lobe_grid(r[i], 300, 600, tmax)
        k = (h + 1) / (2 * math.pi) * np.maximum(d @ r[i], 0) ** h * w * (d @ n[i] < 0)
        ref = k @ _smooth_sky(d)
        full = max(full, float(np.max(ref)))
        # the masked sum's error is first order in the node spacing at the horizon:
        # measured ≤ 1.9e-4 absolute (h = 10; 1.0e-4 at h = 1), the masked sum's own
        # error (≤ 6.2e-5 on a 400 × 800 grid); the whole lobe is 1.2 … 1.8 here, the
        # part below the horizon up to 0.71; bound 6e-4 absolute
        np.testing.assert_allclose(got[i], ref, rtol=0, atol=6e-4)
    # the lobes do cross the horizon (h = 1000: one view, 9.8e-3 below): a real correction
    assert full > 5e-3


def test_blinn_sun_matches_the_reference_cap_integral():
    """The sun's gated Blinn integral over its cap (12 × 24 midpoint rule) against
    reference_shading's 4096-point Fibonacci cap under a black sky."""
    sun = Sun.from_degrees(tuple(SKY_SUN), 2.0, (1.0, 1.0, 1.0))
    s = np.asarray(sun.direction)
    # normals 5° … 88° from the sun, views that reflect the sun into R or 2° beside it
    perp = np.cross(s, [0.0, 0.0, 1.0])
    perp /= np.linalg.norm(perp)
    ang = np.radians([5.0, 30.0, 60.0, 80.0, 88.0])
    n = np.cos(ang)[:, None] * s + np.sin(ang)[:, None] * perp
    e = 2 * np.sum(n * s, axis=1, keepdims=True) * n - s
    side = np.cross(n, e)
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    e2 = e + math.radians(2.0) * side
    n = np.concatenate([n, n])
    e = np.concatenate([e, e2 / np.linalg.norm(e2, axis=1, keepdims=True)])
    for h in (10.0, 200.0):
        mat = Material("blinn_phong", (0, 0, 0), (1, 1, 1), 0.0, 0.0, 1.0, h)
        ref = ps.reference_shading(lambda d: np.zeros(d.shape[:-1] + (3,)), n, e, mat,
                                   sun=sun, samples=4, batches=2).specular[:, 0]  # fmt: skip
        got = blinn_sun(n, e, h, s, sun.solid_angle)
        # measured ≤ 2.9e-4 relative between the two cap rules, 1.8e-3 where the sun
        # sits on a grazing horizon (h = 200, N 88° from the sun); bound 5e-3
        np.testing.assert_allclose(got, ref, rtol=5e-3)


# ---- a shaded sphere -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def sun_scene_env():
    """A 2°-radius sun at 1000 × the sky's mean, towards the viewer, over a daylight sky,
    rendered as a 6 × 64² cube probe and lit through the auto chain (T = 1e-2) with the
    exact integrals.  The cube's face-centre texels (1.4°) are finer than the h = 2048
    Phong lobe's 1.5° half width: a 128 × 64 lat-long (2.8° texels) cannot hold what the
    analytic sky shows at that scale (3.1 % at h = 2048 through the same chain); the
    chain's level sizes follow each level's lobe, not the probe (6 × 232² at h = 2048)."""
    sun_dir = np.array([0.2, 0.3, -0.93]) / np.linalg.norm([0.2, 0.3, -0.93])
    sky = DaylightSky(tuple(SKY_SUN))
    mean = mean_radiance(ps.render_probe(Scene(sky=sky), "latlong", 16, samples_per_axis=2))
    scene = Scene(sky=sky, sun=Sun.from_degrees(tuple(sun_dir), 2.0, tuple(1000.0 * mean)))
    em = ps.render_probe(scene, "cubemap", 64, samples_per_axis=2)
    env = prepare_environment(em, chain_levels="auto", chain_tolerance=1e-2,
                              specular_integral="exact")  # fmt: skip
    assert env.chain.design is not None and len(env.chain.suns) == 1
    return scene, env


# Mean relative error measured (24² orthographic sphere, normalised, k_S = 1; reference
# 512 (h ≤ 10) or 256 × 4 samples per pixel, its own 1-σ error 1e-4 … 4e-3, largest at
# h = 1, so the wide-lobe numbers are mostly the reference's noise).  Through the chain alone
# (specular_integral="chain") Phong was 28 % at h = 1 and 5.8 % at h = 10 (light from
# below the horizon), Blinn–Phong 20 … 88 % (read as Phong at h/4).
MEASURED = {
    ("phong", 1.0): 3.8e-3, ("phong", 10.0): 2.0e-3, ("phong", 50.0): 1.6e-3,
    ("phong", 200.0): 9.5e-4, ("phong", 1000.0): 7.2e-4, ("phong", 2048.0): 1.5e-3,
    ("blinn_phong", 1.0): 4.8e-3, ("blinn_phong", 10.0): 4.0e-3,
    ("blinn_phong", 50.0): 3.4e-3, ("blinn_phong", 200.0): 1.4e-3,
    ("blinn_phong", 1000.0): 9.0e-4, ("blinn_phong", 2048.0): 8.4e-4,
}  # fmt: skip


@pytest.mark.parametrize("model", ["phong", "blinn_phong"])
@pytest.mark.parametrize("h", [1.0, 10.0, 50.0, 200.0, 1000.0, 2048.0])
def test_ibl_sphere_vs_reference_shading(sun_scene_env, model, h):
    """IBL specular of a sphere vs probes_synth.reference_shading (sky by lobe sampling,
    the sun disk over its cap, both stopped at the horizon): mean relative error ≤ 1 %
    (the issue's bound; measured values in MEASURED) over the pixels whose reference is
    ≥ 1 % of the brightest."""
    scene, env = sun_scene_env
    mat = Material(model, (0.6, 0.6, 0.6), (1, 1, 1), 0.0, 0.0, 1.0, h, normalized=True)
    r, hit, nrm = orthographic_sphere(mat, 24, env=env)
    got = r.image.reshape(-1, 3)[hit].astype(float)
    # the reference's noise matters for the wide lobes only: 512 samples there, else 256
    ref = ps.reference_shading(scene, nrm, np.array([0.0, 0.0, -1.0]), mat,
                               samples=512 if h <= 10 else 256, batches=4).value  # fmt: skip
    lum = ref.sum(axis=1)
    sel = lum >= 0.01 * lum.max()
    rel = np.abs(got[sel] - ref[sel]).sum(axis=1) / lum[sel]
    print(f"\n{model} h={h:g}: mean rel {rel.mean():.3e} (measured {MEASURED[model, h]:.1e})")
    assert rel.mean() <= 1e-2


def test_a_given_chain_with_its_sun_is_not_counted_twice(sun_scene_env):
    """A prebuilt chain that carries the sun, given with split_sun=False: the exact
    integrals read the map less the sun (not the whole map, which would add the sun a
    second time to the chain's analytic one)."""
    from envmap.errors import UsageError

    scene, env = sun_scene_env
    again = prepare_environment(env.radiance, chain=env.chain, split_sun=False,
                                specular_integral="exact")  # fmt: skip
    mat = Material("blinn_phong", (0.6, 0.6, 0.6), (1, 1, 1), 0.0, 0.0, 1.0, 50.0,
                   normalized=True)  # fmt: skip
    a = orthographic_sphere(mat, 12, env=env)[0].layers["ibl_specular"]
    b = orthographic_sphere(mat, 12, env=again)[0].layers["ibl_specular"]
    # both residuals are the probe less its sun (one split made here, one in the
    # fixture): measured identical (0.0); bound 1e-6 of the peak, where a second sun
    # would add about as much again as the whole highlight
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-6 * float(a.max()))
    with pytest.raises(UsageError, match="specular integral"):
        prepare_environment(env.radiance, chain=env.chain, specular_integral="exakt")
