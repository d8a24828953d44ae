"""Colour spaces, chromatic adaptation, white balance and exposure (envmap.hdr.colour).

Peers: colour-science's own RGB_COLOURSPACES matrices, RGB_to_RGB and
chromatic_adaptation; closed forms (white → white, permuted primaries → permuted
channels, region mean → neutral)."""

from __future__ import annotations

import numpy as np
import pytest

from envmap import EnvMap
from envmap.errors import UnknownNameError, UsageError
from envmap.hdr.adjust import expose, region_mask, white_balance
from envmap.hdr.colour import (
    COLOUR_SPACES,
    chromatic_adaptation_matrix,
    colour_space_of,
    conversion_matrix,
    convert_colour_space,
    get_colour_space,
)

colour = pytest.importorskip("colour")

#: our name → colour-science's name
PEERS = {
    "lin_rec709": "ITU-R BT.709",
    "acescg": "ACEScg",
    "aces2065_1": "ACES2065-1",
    "rec2020": "ITU-R BT.2020",
    "display_p3": "Display P3",
}
#: float32 storage of converted pixels: relative error ≤ 2^-24 per value, a 3-term
#: matrix product of values ≤ 1 stays well below 1e-6
F32 = 1e-6


def _map(rgb, shape=(8, 16), meta=None) -> EnvMap:
    px = np.broadcast_to(np.asarray(rgb, dtype=np.float64), shape + (len(rgb),))
    return EnvMap(px, "latlong", meta)


@pytest.fixture(scope="module")
def random_rgb():
    return np.random.default_rng(7).uniform(0.0, 4.0, size=(16, 32, 3))


def test_registry_names_and_aliases():
    for name, canonical in [
        ("srgb", "lin_rec709"),
        ("rec709", "lin_rec709"),
        ("linear_srgb", "lin_rec709"),
        ("ACEScg", "acescg"),
        ("aces2065-1", "aces2065_1"),
        ("aces", "aces2065_1"),
        ("rec2020", "rec2020"),
        ("Display P3", "display_p3"),
        ("lin_p3d65", "display_p3"),
    ]:
        assert COLOUR_SPACES.get(name).name == canonical
    with pytest.raises(UnknownNameError, match="did you mean 'acescg'"):
        COLOUR_SPACES.get("acecg")


@pytest.mark.parametrize("name", list(PEERS))
def test_primaries_and_matrices_match_colour_science(name):
    cs = COLOUR_SPACES.get(name)
    peer = colour.RGB_COLOURSPACES[PEERS[name]]
    # published primaries/whites: colour-science stores the same 4-5 digit values
    np.testing.assert_allclose(np.array(cs.primaries), peer.primaries, atol=1e-12)
    np.testing.assert_allclose(cs.whitepoint, peer.whitepoint, atol=1e-12)
    # normalised primary matrix (derived here; colour-science's stored ones agree to
    # the digits they are published with)
    np.testing.assert_allclose(cs.matrix_rgb_to_xyz(), peer.matrix_RGB_to_XYZ, atol=1e-8)


def test_normalised_primary_matrix_closed_form():
    """M (1,1,1) = XYZ of the white at Y = 1; M e_i has the chromaticity of primary i."""
    for name, cs in COLOUR_SPACES.items():
        m = cs.matrix_rgb_to_xyz()
        wx, wy = cs.whitepoint
        np.testing.assert_allclose(m.sum(axis=1), [wx / wy, 1.0, (1 - wx - wy) / wy], atol=1e-12)
        for i, (px, py) in enumerate(cs.primaries):
            col = m[:, i]
            np.testing.assert_allclose(col[:2] / col.sum(), [px, py], atol=1e-12, err_msg=name)


def test_srgb_iec_matrix_to_published_digits():
    # IEC 61966-2-1 publishes the sRGB matrix rounded to 4 digits (colour-science's
    # "sRGB" keeps those): derived and published agree to half a unit of the 4th digit
    m = COLOUR_SPACES.get("srgb").matrix_rgb_to_xyz()
    np.testing.assert_allclose(m, colour.RGB_COLOURSPACES["sRGB"].matrix_RGB_to_XYZ, atol=5e-5)


def test_srgb_to_acescg_known_matrix():
    # lin_srgb → ACEScg with Bradford D65 → ACES white, primaries-derived, as in the
    # OCIO ACES 1.x configs ("Utility - Linear - sRGB"), 6 published digits
    known = np.array(
        [
            [0.613097, 0.339523, 0.047379],
            [0.070194, 0.916354, 0.013452],
            [0.020616, 0.109570, 0.869815],
        ]
    )
    np.testing.assert_allclose(conversion_matrix("srgb", "acescg"), known, atol=1e-6)


@pytest.mark.parametrize("dst", ["acescg", "aces2065_1", "rec2020", "display_p3"])
@pytest.mark.parametrize("cat", ["Bradford", "CAT02"])
def test_convert_matches_colour_rgb_to_rgb(random_rgb, dst, cat):
    em = EnvMap(random_rgb, "latlong")
    out = convert_colour_space(em, dst, adaptation=cat)
    peer = colour.RGB_to_RGB(
        random_rgb,
        colour.RGB_COLOURSPACES["ITU-R BT.709"],
        colour.RGB_COLOURSPACES[PEERS[dst]],
        chromatic_adaptation_transform=cat,
    )
    np.testing.assert_allclose(out.pixels, peer, rtol=F32, atol=4 * F32)
    assert out.meta["colorspace"] == dst
    assert out.meta["chromaticities"] == COLOUR_SPACES.get(dst).chromaticities
    assert "convert_colour_space" in out.meta["provenance"][-1]


@pytest.mark.parametrize("a", list(PEERS))
@pytest.mark.parametrize("b", list(PEERS))
def test_round_trip(random_rgb, a, b):
    em = EnvMap(random_rgb, "latlong", {"colorspace": a})
    back = convert_colour_space(convert_colour_space(em, b), a)
    # two float32 roundings of values ≤ 4·(matrix gain ≤ 2.6)
    np.testing.assert_allclose(back.pixels, random_rgb, rtol=4 * F32, atol=20 * F32)
    assert back.meta["colorspace"] == a


def test_white_stays_white():
    white = _map([1.0, 1.0, 1.0])
    for dst in ("rec2020", "display_p3"):  # same D65 white: no adaptation at all
        np.testing.assert_allclose(convert_colour_space(white, dst).pixels, 1.0, atol=F32)
    # D65 → ACES white: Bradford maps white to white; without adaptation it is tinted
    np.testing.assert_allclose(convert_colour_space(white, "acescg").pixels, 1.0, atol=F32)
    tinted = convert_colour_space(white, "acescg", adaptation=None).pixels[0, 0]
    assert np.ptp(tinted) > 0.02


def test_bradford_d65_to_d60_vs_colour_science(random_rgb):
    m = chromatic_adaptation_matrix("D65", "D60", transform="Bradford")
    xyz = colour.RGB_to_XYZ(random_rgb, "ITU-R BT.709")
    ill = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]
    adapted = colour.chromatic_adaptation(
        xyz,
        colour.xy_to_XYZ(ill["D65"]),
        colour.xy_to_XYZ(ill["D60"]),
        method="Von Kries",
        transform="Bradford",
    )
    peer = colour.XYZ_to_RGB(adapted, "ITU-R BT.709")
    np.testing.assert_allclose(random_rgb @ m.T, peer, rtol=1e-10, atol=1e-12)
    with pytest.raises(UsageError, match="did you mean 'Bradford'"):
        chromatic_adaptation_matrix("D65", "D60", transform="Bradfrod")


def test_source_from_meta_chromaticities():
    rgb = [0.2, 0.5, 0.9]
    aces_cg = COLOUR_SPACES.get("acescg").chromaticities
    # the header's chromaticities win over the default colorspace name
    em = _map(rgb, meta={"colorspace": "lin_rec709", "chromaticities": aces_cg})
    assert colour_space_of(em).name == "acescg"
    same = convert_colour_space(em, "acescg")
    assert same.pixels is em.pixels  # nothing to do: pixels shared
    # a custom space: Rec. 709 with the red and green primaries swapped → the
    # conversion to Rec. 709 swaps R and G (closed form)
    c = list(COLOUR_SPACES.get("rec709").chromaticities)
    c[0:2], c[2:4] = c[2:4], c[0:2]
    custom = _map(rgb, meta={"chromaticities": tuple(c)})
    assert colour_space_of(custom).name == "custom"
    out = convert_colour_space(custom, "srgb")
    np.testing.assert_allclose(out.pixels[0, 0], [0.5, 0.2, 0.9], atol=F32)
    # explicit source overrides meta
    out2 = convert_colour_space(_map(rgb), "srgb", source=tuple(c))
    np.testing.assert_allclose(out2.pixels, out.pixels)


def test_alpha_passes_and_errors():
    em = _map([0.3, 0.6, 0.1, 0.25])
    out = convert_colour_space(em, "acescg")
    np.testing.assert_array_equal(out.pixels[..., 3], 0.25)
    with pytest.raises(UsageError, match="≥ 3 channels"):
        convert_colour_space(_map([0.5]), "acescg")
    with pytest.raises(UsageError, match="meta colorspace.*pass source="):
        convert_colour_space(_map([1, 1, 1], meta={"colorspace": "weird"}), "acescg")
    with pytest.raises(UsageError, match="8 finite numbers"):
        get_colour_space([0.1, 0.2])


def _tinted_map():
    """A grey sky with a warm cone (25°) about +Z and a cool cone about −X."""
    em = EnvMap(np.zeros((32, 64, 3)), "latlong")
    d = em.directions()
    px = np.full(d.shape, 0.5)
    px[d @ [0.0, 0.0, 1.0] > np.cos(np.radians(25))] = [2.0, 1.4, 0.7]
    px[d @ [-1.0, 0.0, 0.0] > np.cos(np.radians(25))] = [0.3, 0.5, 0.9]
    return EnvMap(px, "latlong")


def test_white_balance_region_neutralises_its_mean():
    em = _tinted_map()
    out = white_balance(em, region=([0.0, 0.0, 1.0], 20.0))
    mask = region_mask(em, [0.0, 0.0, 1.0], 20.0)
    w = em.solid_angle * mask
    mean = np.tensordot(w, out.pixels.astype(np.float64), axes=2) / w.sum()
    wy = COLOUR_SPACES.get("srgb").luminance_weights()  # Y row of the derived NPM
    y_in = np.tensordot(w, em.pixels @ wy, axes=2) / w.sum()
    # neutral, with the region's luminance kept
    np.testing.assert_allclose(mean, [y_in] * 3, rtol=1e-5)
    # the same map through colour-science: von Kries Bradford from the region white to D65
    xyz_w = colour.RGB_to_XYZ([2.0, 1.4, 0.7], "ITU-R BT.709")
    xyz_r = colour.xy_to_XYZ([0.3127, 0.3290]) * xyz_w[1]
    xyz = colour.RGB_to_XYZ(em.pixels.astype(np.float64), "ITU-R BT.709")
    peer = colour.XYZ_to_RGB(
        colour.chromatic_adaptation(xyz, xyz_w, xyz_r, method="Von Kries", transform="Bradford"),
        "ITU-R BT.709",
    )
    np.testing.assert_allclose(out.pixels, peer, rtol=F32, atol=4 * F32)
    # a boolean mask selects the same texels, the same result
    np.testing.assert_array_equal(white_balance(em, region=mask).pixels, out.pixels)


def test_white_balance_region_is_in_the_world_frame():
    em = _tinted_map()
    q = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # map +Z → world +X
    rotated = em.with_meta(world_from_probe=q)
    np.testing.assert_array_equal(
        region_mask(rotated, [1.0, 0.0, 0.0], 20.0), region_mask(em, [0.0, 0.0, 1.0], 20.0)
    )


@pytest.mark.parametrize("temperature", [2700.0, 3200.0, 5000.0, 10000.0])
def test_white_balance_temperature(temperature):
    # 1. closed form: a map lit by the Kang 2002 locus colour itself becomes neutral
    xy = colour.temperature.CCT_to_xy_Kang2002(temperature)
    rgb = colour.XYZ_to_RGB(colour.xy_to_XYZ(xy), "ITU-R BT.709")
    out = white_balance(_map(rgb), temperature=temperature).pixels[0, 0]
    np.testing.assert_allclose(out / out[1], 1.0, atol=1e-6)
    # 2. a true blackbody (Planck's law through the CIE 1931 CMFs) becomes neutral to
    # the accuracy of Kang's locus fit (≈ 6e-4 in xy → ≤ 0.7 % in R/G at 2700 K)
    sd = colour.sd_blackbody(temperature, colour.SpectralShape(360, 830, 1))
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    xyz = colour.sd_to_XYZ(sd, cmfs=cmfs, method="Integration")
    rgb_bb = colour.XYZ_to_RGB(xyz / xyz[1], "ITU-R BT.709")
    out = white_balance(_map(rgb_bb), temperature=temperature).pixels[0, 0]
    np.testing.assert_allclose(out / out[1], 1.0, atol=0.01)


def test_white_balance_grey_world_and_errors():
    em = _tinted_map()
    out = white_balance(em)  # whole sphere
    w = em.solid_angle
    mean = np.tensordot(w, out.pixels.astype(np.float64), axes=2) / w.sum()
    np.testing.assert_allclose(mean / mean[1], 1.0, atol=1e-5)
    with pytest.raises(UsageError, match="not both"):
        white_balance(em, region=([0, 0, 1], 10), temperature=5000)
    with pytest.raises(UsageError, match="1667"):
        white_balance(em, temperature=500)
    with pytest.raises(UsageError, match="channel ≤ 0"):
        white_balance(_map([1.0, 0.0, 0.5]))
    with pytest.raises(UsageError, match="shape"):
        white_balance(em, region=np.ones((3, 3), dtype=bool))


def test_expose():
    em = _map([0.1, 0.2, 0.3, 0.5])
    out = expose(em, 2.5)
    np.testing.assert_allclose(out.pixels[0, 0, :3], np.array([0.1, 0.2, 0.3]) * 2**2.5, rtol=F32)
    assert out.pixels[0, 0, 3] == np.float32(0.5)  # alpha untouched
    # power-of-two steps are exact in floating point
    np.testing.assert_array_equal(expose(expose(em, 3), -3).pixels, em.pixels)
    assert em.pixels[0, 0, 0] == np.float32(0.1)  # input not modified
    with pytest.raises(UsageError):
        expose(em, float("nan"))


def test_chromaticities_from_an_exr_header(tmp_path):
    """An EXR with only OpenEXR's standard ``chromaticities`` attribute (written by OIIO,
    no envmap metadata) is read as that colour space."""
    oiio = pytest.importorskip("OpenImageIO")
    import envmap

    px = np.random.default_rng(5).uniform(0.0, 2.0, size=(8, 16, 3)).astype(np.float32)
    path = str(tmp_path / "ap1.exr")
    spec = oiio.ImageSpec(16, 8, 3, "float")
    spec.attribute(
        "chromaticities", oiio.TypeDesc("float[8]"), COLOUR_SPACES.get("acescg").chromaticities
    )
    out = oiio.ImageOutput.create(path)
    assert out.open(path, spec) and out.write_image(px)
    out.close()
    em = envmap.load(path)
    assert colour_space_of(em).name == "acescg"  # float32 header values, within 5e-4
    rec709 = convert_colour_space(em, "srgb")
    peer = colour.RGB_to_RGB(
        px, "ACEScg", "ITU-R BT.709", chromatic_adaptation_transform="Bradford"
    )
    np.testing.assert_allclose(rec709.pixels, peer, rtol=F32, atol=4 * F32)
