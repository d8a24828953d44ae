"""Sun extraction (envmap.prefilter.sun): direction, flux, and SH ringing with/without."""

from __future__ import annotations

import os

import numpy as np
import pytest

import envmap
import probes_synth
from envmap.metrics import flux, luminance
from envmap.prefilter import sh_project, sh_to_diffuse
from envmap.prefilter.sun import DirectionalLight, extract_sun, irradiance_with_sun

ESPLANADE = os.path.join(os.path.dirname(__file__), "data", "probes", "esplanade.exr")


def _fibonacci(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z * z)
    ph = np.pi * (1.0 + 5.0**0.5) * i
    return np.stack([r * np.cos(ph), z, r * np.sin(ph)], axis=-1)


def _exact_diffuse(em: envmap.EnvMap, normals: np.ndarray) -> np.ndarray:
    """Ē(N) = (1/π) Σ Ω L max(N·d, 0) by direct summation over the texels."""
    d = em.directions().reshape(-1, 3) @ em.world_from_probe.T
    w = (em.solid_angle * em.valid).reshape(-1)
    p = em.pixels.reshape(-1, em.channels).astype(np.float64) * w[:, None]
    out = [np.maximum(normals[i : i + 100] @ d.T, 0.0) @ p for i in range(0, len(normals), 100)]
    return np.concatenate(out) / np.pi


def _rel_rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.sum((a - b) ** 2) / np.sum(b**2)))


@pytest.fixture(scope="module")
def sky_sun():
    scene = probes_synth.get_scene("sky_sun")
    em = probes_synth.render_probe(scene, "latlong", 128, samples_per_axis=2)
    light, residual = extract_sun(em)
    return scene, em, light, residual


def test_direction_within_half_texel(sky_sun):
    scene, em, light, _ = sky_sun
    assert isinstance(light, DirectionalLight)
    cos = float(np.clip(light.direction @ np.asarray(scene.sun.direction), -1.0, 1.0))
    ang = np.degrees(np.arccos(cos))
    half_texel = 0.5 * 180.0 / em.shape[0]
    print(f"\nsky_sun: direction error {ang:.3f}° (half texel {half_texel:.3f}°)")
    assert ang < half_texel
    assert ang < 0.4  # measured 0.297° (deterministic render)


def test_irradiance_matches_sun(sky_sun):
    scene, _, light, _ = sky_sun
    truth = np.asarray(scene.sun.radiance) * scene.sun.solid_angle  # L_sun Ω_sun
    rel = np.abs(light.irradiance() / truth - 1.0)
    print(f"\nsky_sun: light E⊥ rel error {rel.max():.2e}, Ω_region {light.solid_angle:.3e} sr")
    assert np.all(rel < 5e-5)  # measured 3.2e-5
    np.testing.assert_allclose(light.irradiance(), light.radiance * light.solid_angle)


def test_flux_conserved(sky_sun):
    _, em, light, residual = sky_sun
    phi0 = flux(em)
    err = np.abs(light.irradiance() + flux(residual) - phi0) / phi0
    print(f"\nsky_sun: flux conservation rel error {err.max():.2e}")
    # the residual is exact in float64 (measured 6.6e-12); bound 1e-10
    assert np.all(err < 1e-10)


def test_ringing_sky_sun(sky_sun):
    scene, em, light, residual = sky_sun
    normals = _fibonacci(600)
    ref = probes_synth.reference_shading(
        scene, normals, normals, probes_synth.Material("phong", (1.0, 1.0, 1.0), k_D=1.0, k_S=0.0)
    ).diffuse  # exact Ē (albedo 1), sun integrated over its cap
    full = sh_to_diffuse(sh_project(em, 2), normals)
    split = irradiance_with_sun(sh_project(residual, 2), light, normals)
    away = normals @ np.asarray(scene.sun.direction) < 0.0
    e_full, e_split = _rel_rmse(full, ref), _rel_rmse(split, ref)
    u_full = float((full - ref)[away].min())
    u_split = float((split - ref)[away].min())
    print(
        f"\nsky_sun order-2 Ē vs exact: rel RMSE full {e_full:.4f}, split {e_split:.4f} "
        f"({e_full / e_split:.1f}×); most negative error away from sun: full {u_full:.4f}, "
        f"split {u_split:.4f} (min Ē: full {full[away].min():.4f}, split "
        f"{split[away].min():.4f}, exact {ref[away].min():.4f})"
    )
    # measured: full 0.0492 vs split 0.0034 (14.5×), far side −0.0361 vs −0.0026 (14×)
    assert e_full > 0.04  # the sun makes order-2 SH ring
    assert e_split * 11.6 <= e_full
    assert u_full < -0.03
    assert abs(u_split) * 11.0 <= abs(u_full)


def test_esplanade():
    em = envmap.load(ESPLANADE)
    light, residual = extract_sun(em)
    assert light is not None
    total = float(luminance(flux(em)))
    share = float(luminance(light.irradiance())) / total
    elev = np.degrees(np.arcsin(light.direction[1]))
    # The brightest 0.1 % of texels hold several disconnected blobs: the sun (~34 %)
    # and a second one 18° away (~21 %); a second pass on the residual extracts it.
    light2, residual2 = extract_sun(residual)
    assert light2 is not None
    share2 = share + float(luminance(light2.irradiance())) / total
    normals = _fibonacci(600)
    y = luminance
    exact_full, exact_res = _exact_diffuse(em, normals), _exact_diffuse(residual, normals)
    full = sh_to_diffuse(sh_project(em, 2), normals)
    res = sh_to_diffuse(sh_project(residual, 2), normals)
    split = irradiance_with_sun(sh_project(residual, 2), light, normals)
    split2 = split - res + irradiance_with_sun(sh_project(residual2, 2), light2, normals)
    ring_full = float((y(full) - y(exact_full)).min())
    ring_res = float((y(res) - y(exact_res)).min())
    ring_split = float((y(split) - y(exact_full)).min())
    ring_split2 = float((y(split2) - y(exact_full)).min())
    print(
        f"\nesplanade: sun elev {elev:.1f}°, Ω {light.solid_angle:.2e} sr, flux share "
        f"{share:.3f} (two passes {share2:.3f}); order-2 SH most negative Ē error "
        f"(luminance): full {ring_full:.4f}, residual {ring_res:.4f}, residual+sun "
        f"{ring_split:.4f}, two lights {ring_split2:.4f}; rel RMSE vs exact: full "
        f"{_rel_rmse(y(full), y(exact_full)):.4f}, residual+sun "
        f"{_rel_rmse(y(split), y(exact_full)):.4f}, two lights "
        f"{_rel_rmse(y(split2), y(exact_full)):.4f}; min Ē full {y(full).min():.4f}, "
        f"residual+sun {y(split).min():.4f}, exact {y(exact_full).min():.4f}"
    )
    assert elev > 80.0  # near the zenith
    assert light.solid_angle < 2e-3
    assert share > 0.3
    assert share2 > 0.5
    assert ring_res > 0.6 * ring_full  # much less negative (both < 0)
    assert ring_split > 0.6 * ring_full


def test_sunless_returns_none():
    em = envmap.EnvMap(np.ones((32, 64, 3), np.float32), "latlong")
    light, residual = extract_sun(em)
    assert light is None
    assert residual is em


def test_irradiance_with_sun_none_is_sh(sky_sun):
    _, _, _, residual = sky_sun
    n = _fibonacci(16)
    sh = sh_project(residual, 2)
    np.testing.assert_array_equal(irradiance_with_sun(sh, None, n), sh_to_diffuse(sh, n))


@pytest.mark.parametrize(
    ("projection", "size", "direction"),
    [("latlong", 128, (0.0, 0.2, -1.0)), ("cubemap", 64, (1.0, 1.0, 1.0))],
    ids=["latlong-u-seam", "cube-corner"],
)
def test_seams(projection, size, direction):
    """A sun on the lat-long u-seam / a cube corner is extracted whole (angle rule)."""
    sky = probes_synth.get_scene("sky_sun").sky
    scene = probes_synth.Scene(sky=sky, sun=probes_synth.scene.Sun.from_degrees(direction, 0.27))
    em = probes_synth.render_probe(scene, projection, size, samples_per_axis=2)
    light, residual = extract_sun(em)
    assert light is not None
    truth = np.asarray(scene.sun.radiance) * scene.sun.solid_angle
    cos = float(np.clip(light.direction @ np.asarray(scene.sun.direction), -1.0, 1.0))
    texel_deg = (180.0 if projection == "latlong" else 90.0) / size
    # measured 0.138° (u-seam) and 1.7e-5° (corner) off, under half a texel (0.70°)
    assert np.degrees(np.arccos(cos)) < 0.25 * texel_deg
    # measured 2.6e-6 / 2.2e-7 relative; bound 5e-6
    assert np.all(np.abs(light.irradiance() / truth - 1.0) < 5e-6)
    phi0 = flux(em)
    # measured ≤ 5.1e-12 (float64); bound 1e-10
    assert np.all(np.abs(light.irradiance() + flux(residual) - phi0) / phi0 < 1e-10)


@pytest.mark.parametrize(
    ("order", "gain", "gain_far"),
    [(2, 11.6, 11.0), (4, 6.7, 17.0), (8, 3.0, 8.0)],
)
def test_ringing_by_order(sky_sun, order, gain, gain_far):
    """Ringing of SH irradiance with and without the extracted sun, orders 2 / 4 / 8
    (sky_sun, 256×128, 600 normals vs the exact Ē).  Measured rel RMSE full → split:
    0.049 → 0.0034, 0.024 → 0.0029, 0.011 → 0.0029; most negative error on the far
    side: −0.036 → −0.0026, −0.026 → −0.0012, −0.011 → −0.0011 (ratios 14.5, 8.4, 3.8
    and 14, 22, 10).  Bound: the split is better by ``gain`` / ``gain_far`` (0.8× the
    measured ratio; reference_shading with a fixed seed)."""
    scene, em, light, residual = sky_sun
    normals = _fibonacci(600)
    ref = probes_synth.reference_shading(
        scene, normals, normals, probes_synth.Material("phong", (1.0, 1.0, 1.0), k_D=1.0, k_S=0.0)
    ).diffuse
    full = sh_to_diffuse(sh_project(em, order), normals)
    split = irradiance_with_sun(sh_project(residual, order), light, normals)
    away = normals @ np.asarray(scene.sun.direction) < 0.0
    e_full, e_split = _rel_rmse(full, ref), _rel_rmse(split, ref)
    u_full, u_split = float((full - ref)[away].min()), float((split - ref)[away].min())
    print(f"\norder {order}: rel RMSE {e_full:.4f} → {e_split:.4f}, far side ", end="")
    print(f"{u_full:.4f} → {u_split:.4f}")
    assert e_split * gain <= e_full
    assert abs(u_split) * gain_far <= abs(u_full)
