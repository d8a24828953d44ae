"""probes_synth.reference_shading against closed forms (docs/conventions.md §4.2, §5).

Statistical checks use |estimate − exact| ≤ 5 σ̂ + 1e-6, σ̂ the returned error
estimate: 8 batches give σ̂ to within a factor ~2, so 5 σ̂ is ≥ 2.5 true σ (a false
failure rate < 1 %, deterministic seeds make it reproducible)."""

from __future__ import annotations

import numpy as np
import pytest

from envmap.shading import MATERIALS, Material
from probes_synth.reference import reference_shading
from probes_synth.scene import Sun


def const(d):
    return np.ones(d.shape[:-1] + (3,))


def lin_y(d):
    return (1.0 + d[..., 1:2]) * np.ones(3)


def x_squared(d):
    return d[..., 0:1] ** 2 * np.ones(3)


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


ONE = (1.0, 1.0, 1.0)
LAMBERT = MATERIALS.get("lambert")(C_D=ONE)  # k_D = 1, k_S = 0: albedo 1


def spec_only(model, h, normalized=True):
    """k_D = 0, k_S = 1, white: the specular term alone."""
    return Material(model, ONE, ONE, k_D=0.0, k_S=1.0, exponent=h, normalized=normalized)


PHONG20 = Material("phong", ONE, ONE, k_D=1.0, k_S=1.0, exponent=20, normalized=True)
NORMALS = unit([[0, 1, 0], [1, 0, 0], [0, 0.6, 0.8], [0.3, -0.9, 0.2], [0, -1, 0]])


def close(s, exact):
    return np.all(np.abs(s.value - exact) <= 5 * s.error + 1e-6)


def test_constant_environment_lambert_is_the_albedo_exactly():
    s = reference_shading(const, NORMALS, NORMALS, MATERIALS.get("lambert")(C_D=(0.2, 0.5, 0.9)))
    assert np.allclose(s.value, [0.2, 0.5, 0.9], atol=1e-12)  # every sample weighs L = 1


def test_linear_environment_irradiance():
    """L = 1 + y → Ē(N) = 1 + (2/3) N_y exactly (R&H; docs/conventions.md §4.4 anchors)."""
    s = reference_shading(lin_y, NORMALS, NORMALS, LAMBERT)
    assert close(s, (1 + 2 / 3 * NORMALS[:, 1])[:, None])
    assert np.all(s.error < 1e-3)


def test_quadratic_environment_irradiance():
    """L = x², N = +Y: Ē = (1/π) ∫ sin²θ cos²φ cosθ dω = 1/4."""
    s = reference_shading(x_squared, [[0, 1, 0]], [[0, 1, 0]], LAMBERT)
    assert close(s, 0.25)


@pytest.mark.parametrize("h", [1, 10, 50, 200, 1000])
def test_normalised_lobes_reflect_a_constant_environment_exactly(h):
    """Seen at normal incidence, normalised Phong gives k_S C_S exactly (the lobe never
    crosses the horizon there); normalised Blinn–Phong likewise by construction of its
    factor (h+2)/(8(1 − 2^−(h+2)/2)); the literal course forms give 2/(h+1) and
    8(1 − 2^−(h+2)/2)/(h+2)."""
    n = [[0.0, 1.0, 0.0]]
    p = reference_shading(const, n, n, spec_only("phong", h))
    assert np.allclose(p.value, 1.0, atol=1e-12)
    lit = reference_shading(const, n, n, spec_only("phong", h, False))
    assert np.allclose(lit.value, 2 / (h + 1), atol=1e-12)
    b = reference_shading(const, n, n, spec_only("blinn_phong", h), samples=4096)
    assert close(b, 1.0)
    bl = reference_shading(const, n, n, spec_only("blinn_phong", h, False), samples=4096)
    assert close(bl, 8 * (1 - 2 ** (-(h + 2) / 2)) / (h + 2))


def test_sun_disk_irradiance_is_exact():
    """A uniform disk of angular radius r wholly above the horizon gives
    E = π L sin²r (N·s), i.e. Ē = L sin²r (N·s) — the cap quadrature must match."""
    s_dir = unit([0.3, 0.8, 0.5])
    sun = Sun(tuple(s_dir), np.radians(0.5), (1e5, 9e4, 8e4))
    zero = lambda d: np.zeros(d.shape[:-1] + (3,))  # noqa: E731
    n = NORMALS[:3]
    s = reference_shading(zero, n, n, LAMBERT, sun=sun)
    exact = np.sin(np.radians(0.5)) ** 2 * (n @ s_dir)[:, None] * np.array(sun.radiance)
    assert np.allclose(s.value, exact, rtol=1e-5)


def test_sun_in_the_mirror_direction_phong_h1():
    """Phong h = 1 with R_E on the sun: the normalised lobe (h+1)/2 (1/π) ∫ L ω·R_E dω is
    the same cap integral, L sin²r (cap above the horizon)."""
    s_dir = unit([0.0, 0.8, 0.6])
    nrm = np.array([[0.0, 1.0, 0.0]])
    view = s_dir * np.array([-1, 1, -1])  # so that reflect(view, N) = s
    sun = Sun(tuple(s_dir), np.radians(1.0), (1.0, 1.0, 1.0))
    zero = lambda d: np.zeros(d.shape[:-1] + (3,))  # noqa: E731
    s = reference_shading(zero, nrm, view[None], spec_only("phong", 1), sun=sun)
    assert np.allclose(s.specular, np.sin(np.radians(1.0)) ** 2, rtol=1e-5)


def test_error_estimate_shrinks_and_shapes_broadcast():
    n = np.broadcast_to(unit([0.2, 0.9, 0.1]), (4, 5, 3))
    a = reference_shading(lin_y, n, [0, 1, 0], PHONG20, samples=256)
    b = reference_shading(lin_y, n, [0, 1, 0], PHONG20, samples=4096)
    assert a.value.shape == (4, 5, 3) and a.error.shape == (4, 5, 3)
    assert b.error.mean() < 0.5 * a.error.mean()  # ∝ 1/√samples or faster (stratified)
    assert np.allclose(a.value, a.diffuse + a.specular)


def test_same_seed_same_result_and_bad_material():
    m = Material("blinn_phong", ONE, ONE, k_D=1.0, k_S=1.0, exponent=30, normalized=True)
    a = reference_shading(lin_y, NORMALS, NORMALS, m, seed=3)
    b = reference_shading(lin_y, NORMALS, NORMALS, m, seed=3)
    assert np.array_equal(a.value, b.value)
    with pytest.raises(ValueError, match="unknown specular model"):
        Material("ggx")
    with pytest.raises(ValueError, match="must be an envmap.shading.Material"):
        reference_shading(lin_y, NORMALS, NORMALS, "lambert")


def test_scene_input_uses_the_sky_and_the_exact_sun():
    """A Scene: its analytic sky by lobe sampling plus its sun over the cap; against a
    reference built by hand from the same parts, and the sun's share against the
    closed form L sin²r (N·s)."""
    from probes_synth import get_scene

    scene = get_scene("sky_sun")
    n = unit([[0.0, 1.0, 0.0], [0.5, 0.7, 0.3]])
    a = reference_shading(scene, n, n, LAMBERT, seed=1)
    sun = Sun(scene.sun.direction, scene.sun.radius, scene.sun.radiance)
    b = reference_shading(scene.sky, n, n, LAMBERT, sun=sun, seed=1)
    assert np.array_equal(a.value, b.value)
    sky_only = reference_shading(scene.sky, n, n, LAMBERT, seed=1)
    sun_part = a.value - sky_only.value
    s = np.asarray(scene.sun.direction)
    exact = np.sin(scene.sun.radius) ** 2 * np.clip(n @ s, 0, None)[:, None]
    assert np.allclose(sun_part, exact * np.asarray(scene.sun.radiance), rtol=1e-5)
