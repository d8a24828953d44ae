"""Tone mappers (envmap.hdr.tonemap): closed forms, monotonicity, sRGB encoding vs
colour-science."""

from __future__ import annotations

import numpy as np
import pytest

from envmap import EnvMap
from envmap.errors import UnknownNameError, UsageError
from envmap.hdr.colour import convert_colour_space
from envmap.hdr.tonemap import HILL_INPUT, HILL_OUTPUT, TONEMAPS, to_srgb8, tonemap

#: float32 output of float64 curves: half an ulp of values ≤ 1
F32 = 6e-8


def _grey(values) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64)
    return np.repeat(v[:, None], 3, axis=1)


def test_registry():
    assert TONEMAPS.canonical("filmic") == "aces_narkowicz"
    assert TONEMAPS.canonical("aces") == "aces_narkowicz"
    assert TONEMAPS.canonical("aces_fitted") == "aces_hill"
    assert {"clamp", "reinhard", "reinhard_luminance", "aces_narkowicz", "aces_hill"} <= set(
        TONEMAPS.names()
    )
    with pytest.raises(UnknownNameError, match="did you mean 'reinhard'"):
        tonemap(np.ones((1, 3)), "reinhart")


def test_clamp():
    x = _grey([-1.0, 0.0, 0.25, 1.0, 3.0])
    np.testing.assert_array_equal(tonemap(x, "clamp")[:, 0], [0.0, 0.0, 0.25, 1.0, 1.0])
    np.testing.assert_allclose(tonemap(x, "clamp", white=4.0)[:, 0], [0, 0, 0.0625, 0.25, 0.75])


@pytest.mark.parametrize("white", [1.5, 4.0, 100.0])
def test_reinhard_with_white_point(white):
    x = np.array([0.0, 0.1, 0.5, 1.0, 1.3])
    got = tonemap(_grey(np.append(x, white)), "reinhard", white=white)[:, 0]
    # Reinhard et al. 2002, eq. 4: L (1 + L / Lw²) / (1 + L), and Lw → 1
    np.testing.assert_allclose(got[:-1], x * (1 + x / white**2) / (1 + x), rtol=F32, atol=F32)
    assert got[-1] == pytest.approx(1.0, abs=F32)
    # beyond the white point: clipped to 1
    assert tonemap(_grey([2 * white]), "reinhard", white=white)[0, 0] == 1.0


def test_reinhard_without_white_and_on_luminance():
    x = np.array([0.0, 0.5, 1.0, 9.0])
    np.testing.assert_allclose(tonemap(_grey(x), "reinhard")[:, 0], x / (1 + x), rtol=F32)
    # luminance version: Y → Y/(1+Y), chromaticity (RGB ratios) kept while ≤ 1
    rgb = np.array([[0.2, 0.4, 0.1]])
    y = float(rgb[0] @ [0.2126, 0.7152, 0.0722])
    out = tonemap(rgb, "reinhard_luminance")[0]
    np.testing.assert_allclose(out, rgb[0] / (1 + y), rtol=1e-6)


def test_aces_narkowicz_formula():
    # Narkowicz 2016: x (2.51 x + 0.03) / (x (2.43 x + 0.59) + 0.14), saturated
    # (it reaches 1 at x = (0.56 + √0.3584) / 0.16 ≈ 7.24 and is clipped above)
    x = np.array([0.0, 0.18, 1.0, 4.0, 10.0])
    expect = [0.0, 0.18 * 0.4818 / (0.18 * 1.0274 + 0.14), 2.54 / 3.16, 40.28 / 41.38, 1.0]
    np.testing.assert_allclose(tonemap(_grey(x), "filmic")[:, 0], expect, rtol=1e-6)
    # "1 on input maps to ~0.8 on output" (the post)
    assert tonemap(_grey([1.0]), "aces_narkowicz")[0, 0] == pytest.approx(0.8, abs=0.005)


def test_aces_hill_formula():
    # grey: both matrices have unit row sums (to 1e-5), so f(x) is the RRT+ODT fit
    assert np.allclose(HILL_INPUT.sum(axis=1), 1.0, atol=1e-5)
    assert np.allclose(HILL_OUTPUT.sum(axis=1), 1.0, atol=2e-5)
    fit = (1.0245786 - 0.000090537) / (0.983729 + 0.4329510 + 0.238081)
    assert tonemap(_grey([1.0]), "aces_hill")[0, 0] == pytest.approx(fit, rel=2e-5)
    # a saturated colour: output = clip(B · fit(A · x))
    x = np.array([4.0, 0.2, 0.05])
    v = HILL_INPUT @ x
    fv = (v * (v + 0.0245786) - 0.000090537) / (v * (0.983729 * v + 0.4329510) + 0.238081)
    np.testing.assert_allclose(
        tonemap(x[None], "aces_hill")[0], np.clip(HILL_OUTPUT @ fv, 0, 1), rtol=1e-6, atol=F32
    )


@pytest.mark.parametrize("name", TONEMAPS.names())
def test_monotonic_bounded_and_robust(name):
    ramp = np.concatenate([[0.0], np.geomspace(1e-6, 1e6, 2000)])
    out = tonemap(_grey(ramp), name)[:, 0]
    assert np.all(np.diff(out) >= 0)  # non-decreasing
    assert out.min() >= 0.0 and out.max() <= 1.0 and out.dtype == np.float32
    assert out[-1] == pytest.approx(1.0, abs=0.02)  # saturates (Hill's limit: 1.016→1)
    odd = tonemap(_grey([np.nan, -5.0, np.inf]), name)[:, 0]
    assert odd[0] == 0.0 and odd[1] == 0.0 and odd[2] == pytest.approx(1.0)


@pytest.mark.parametrize("name", ["clamp", "reinhard", "aces_narkowicz", "aces_hill"])
def test_exposure_is_a_power_of_two_scale(name):
    x = np.random.default_rng(1).uniform(0, 3, size=(50, 3))
    np.testing.assert_allclose(tonemap(x, name, exposure=1.5), tonemap(x * 2**1.5, name), atol=F32)


def test_white_only_where_it_applies():
    with pytest.raises(UsageError, match="no white point"):
        tonemap(np.ones((1, 3)), "filmic", white=2.0)
    with pytest.raises(UsageError, match="positive"):
        tonemap(np.ones((1, 3)), "reinhard", white=-1.0)
    with pytest.raises(UsageError, match="finite"):
        tonemap(np.ones((1, 3)), "clamp", exposure=float("inf"))


def test_channels_and_envmap_colour_space():
    grey = tonemap(np.full((2, 2, 1), 0.5), "reinhard")
    assert grey.shape == (2, 2, 1) and grey[0, 0, 0] == pytest.approx(1 / 3)
    rgba = tonemap(np.full((2, 2, 4), 0.5), "clamp")
    assert rgba.shape == (2, 2, 3)  # alpha dropped
    pytest.importorskip("colour")
    px = np.random.default_rng(2).uniform(0, 2, size=(8, 16, 3))
    aces = EnvMap(px, "latlong", {"colorspace": "acescg"})
    # an EnvMap is shown in Rec. 709 (the display's primaries)
    expect = tonemap(convert_colour_space(aces, "srgb").pixels, "filmic")
    np.testing.assert_array_equal(tonemap(aces, "filmic"), expect)


def test_to_srgb8_vs_colour_science():
    colour = pytest.importorskip("colour")
    x = np.linspace(0.0, 1.0, 100001)
    codes = to_srgb8(x)
    assert codes.dtype == np.uint8
    peer = np.round(255 * colour.models.eotf_inverse_sRGB(x)).astype(np.uint8)
    np.testing.assert_array_equal(codes, peer)
    np.testing.assert_array_equal(to_srgb8([-1.0, 2.0, np.nan]), [0, 255, 0])
