"""Which preset reads Poly Haven / Blender lat-longs the right way up and facing the
right way: physical evidence in the real CC0 probes, and Blender's own formula.

Evidence (tests below; numbers in docs/io.md):

* The sky is brighter than the ground: read with envmap's default convention (or the
  ``blender`` preset, which only turns the map about +Y) the upper hemisphere (+Y) has
  several times the mean radiance of the lower one in the outdoor probes.
* The sun is where the scene says: just above the horizon in ``dawn``, near the zenith
  in ``esplanade``.
* Blender/Cycles maps a world direction ``d_B`` (z up) to the image by
  ``direction_to_equirectangular`` (``intern/cycles/kernel/camera/projection.h``:
  ``u = (atan2(y, x) − π)/(−2π)``, ``v = (acos(z) − π)/(−π)``, v measured upward).  With
  the usual axis change ``(x, y, z)_B → (x, z, −y)`` (Blender's glTF exporter) a file read
  with the ``blender`` preset shows, in every direction, exactly what Blender shows.
  The default (``envmap``) reading is OpenEXR's / OIIO's / Mitsuba's orientation, a
  90° turn about +Y from Blender's; neither is mirrored (both are views from inside).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import envmap
from envmap.metrics import luminance
from envmap.sampling import sample

PROBES = Path(__file__).parent / "data" / "probes"  # shipped with the tests (CC0)
NAMES = ["apartment", "dawn", "esplanade"]


def load(name: str, **kw) -> envmap.EnvMap:
    return envmap.load(PROBES / f"{name}.exr", **kw)


def hemisphere_means(em: envmap.EnvMap) -> tuple[float, float]:
    """Ω-weighted mean luminance of the upper (+Y) and lower hemispheres."""
    y = luminance(em.pixels)
    om = em.solid_angle
    up = em.directions()[..., 1] > 0
    return (
        float((y * om)[up].sum() / om[up].sum()),
        float((y * om)[~up].sum() / om[~up].sum()),
    )


def brightest_direction(em: envmap.EnvMap) -> np.ndarray:
    y = luminance(em.pixels)
    j, i = np.unravel_index(np.argmax(y), y.shape)
    return em.directions()[j, i]


@pytest.mark.parametrize("name", NAMES)
def test_probes_have_no_envmap_attribute_and_read_as_envmap_convention(name):
    em = load(name)
    assert em.projection.name == "latlong" and em.meta["convention"] == "envmap"
    assert em.shape == (256, 512)


@pytest.mark.parametrize("preset", ["envmap", "blender"])
@pytest.mark.parametrize(("name", "ratio"), [("dawn", 4.0), ("esplanade", 4.0), ("apartment", 1.0)])
def test_sky_is_up(name, ratio, preset):
    """Measured upper/lower ratios: dawn 7.6, esplanade 5.7 (outdoor, > 4 asserted),
    apartment 1.10 (indoor: ceiling and windows above the floor, > 1 asserted).  A map
    read upside down would give the inverse ratios."""
    up, down = hemisphere_means(load(name, convention=preset, negative="clamp"))
    assert up > ratio * down


def test_low_sun_at_dawn_and_high_sun_on_the_esplanade():
    """The brightest texel: dawn's sun 0°–15° above the horizon (measured 3.9°), the
    esplanade's within 15° of the zenith (measured 6.8°)."""
    elev = np.degrees(np.arcsin(brightest_direction(load("dawn"))[1]))
    assert 0.0 < elev < 15.0
    elev = np.degrees(np.arcsin(brightest_direction(load("esplanade"))[1]))
    assert elev > 75.0


def blender_direction(u: np.ndarray, v_up: np.ndarray) -> np.ndarray:
    """Cycles ``equirectangular_to_direction``: φ = −2πu + π, θ = −πv + π (v upward)."""
    phi = -2 * np.pi * u + np.pi
    theta = -np.pi * v_up + np.pi
    return np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1)


def blender_to_envmap(d_b: np.ndarray) -> np.ndarray:
    """Blender z-up world → envmap y-up world: (x, y, z)_B → (x, z, −y)."""
    return np.stack([d_b[..., 0], d_b[..., 2], -d_b[..., 1]], -1)


def test_blender_preset_shows_what_blender_shows():
    """Every texel of the file, at the direction Blender gives it, is what the map read
    with the ``blender`` preset holds in that (axis-changed) direction: exactly, since
    the preset is a whole-column shift (W = 512 is a multiple of 4)."""
    raw, _ = envmap.hdr.io.read_image(PROBES / "dawn.exr")
    h, w = raw.shape[:2]
    em = load("dawn", convention="blender")
    j, i = np.mgrid[0:h:3, 0:w:5]
    u = (i + 0.5) / w
    v_up = 1.0 - (j + 0.5) / h  # Blender measures v from the bottom row
    d_env = blender_to_envmap(blender_direction(u, v_up))
    got = sample(em, d_env.reshape(-1, 3), filter="nearest")
    assert np.array_equal(got, raw[j, i].reshape(-1, 3))


def test_default_reading_is_blender_turned_90_degrees_not_mirrored():
    """The default reading equals the ``blender`` reading turned by R_y(−90°): the same
    picture, not a mirror image (a mirror would reverse the column order)."""
    a = load("esplanade", negative="clamp").pixels
    b = load("esplanade", convention="blender", negative="clamp").pixels
    w = a.shape[1]
    assert np.array_equal(b, np.roll(a, -w // 4, axis=1))
    assert not np.array_equal(b, np.roll(a[:, ::-1], -w // 4, axis=1))


def test_blender_formula_is_not_mirrored():
    """Turning right in Blender (clockwise seen from +Z) increases u, as in envmap
    (turning right from +Z toward −X, docs/conventions.md §2.1): both are views from inside."""
    u = np.array([0.50, 0.51])
    d = blender_direction(u, np.array([0.5, 0.5]))
    turn = np.cross(d[0], d[1])  # rotation axis from the first to the second direction
    assert turn[2] < 0  # clockwise about +Z: a right turn for a z-up observer
