"""Solid-angle weighted statistics (envmap.hdr.stats): closed forms, probes_synth suns,
and the real probes against brute-force measurements."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import envmap
import probes_synth as ps
from envmap import EnvMap
from envmap.errors import UsageError
from envmap.hdr.stats import (
    dynamic_range,
    luminance_map,
    statistics,
    weighted_percentiles,
)
from envmap.metrics import REC709_Y, flux
from probes_synth.scene import DaylightSky, Scene, Sun

PROBES = Path(__file__).parent / "data" / "probes"  # shipped with the tests (CC0)


def _const(rgb, projection="latlong", size=16, meta=None) -> EnvMap:
    proj = envmap.projections.get(projection)
    shape = proj.shape(size)
    px = np.broadcast_to(np.asarray(rgb, dtype=np.float64), shape + (len(rgb),))
    valid = proj.valid_mask(shape)
    return EnvMap(np.where(valid[..., None], px, 0.0), proj, meta)


@pytest.mark.parametrize("projection", ["latlong", "cubemap", "octahedral", "mirror_ball"])
def test_constant_map(projection):
    rgb = [0.5, 2.0, 4.0]
    em = _const(rgb, projection)
    st = statistics(em)
    y = float(np.dot(rgb, REC709_Y))
    lum = st["luminance"]
    # float32 storage of the constant: relative 6e-8; sums over texels in float64
    assert lum["mean"] == pytest.approx(y, rel=1e-7)
    assert lum["min"] == pytest.approx(y, rel=1e-7) and lum["max"] == pytest.approx(y, rel=1e-7)
    for v in lum["percentiles"].values():
        assert v == pytest.approx(y, rel=1e-7)
    np.testing.assert_allclose(st["mean"], rgb, rtol=1e-7)
    # flux = L Σ Ω; Σ Ω = 4π exactly for full-sphere grids (disks lose rim texels)
    np.testing.assert_allclose(st["flux"], np.array(rgb) * st["solid_angle_sr"], rtol=1e-7)
    assert st["flux_luminance"] == pytest.approx(y * st["solid_angle_sr"], rel=1e-7)
    if projection != "mirror_ball":
        assert st["solid_angle_sr"] == pytest.approx(4 * math.pi, rel=1e-9)
    assert st["dynamic_range"]["stops"] == 0.0 and st["dynamic_range"]["stops_raw"] == 0.0
    assert st["sun"] is None  # nothing compact
    assert st["nonfinite_count"] == 0 and st["negative_count"] == 0
    json.dumps(st)  # JSON-ready


def test_luminance_in_other_colour_spaces():
    colour = pytest.importorskip("colour")
    rgb = [0.5, 2.0, 4.0]
    em = _const(rgb, meta={"colorspace": "acescg"})
    y = float(colour.RGB_COLOURSPACES["ACEScg"].matrix_RGB_to_XYZ[1] @ rgb)
    assert statistics(em)["luminance"]["mean"] == pytest.approx(y, rel=1e-7)
    np.testing.assert_allclose(luminance_map(em), y, rtol=1e-7)


def test_two_levels_dynamic_range():
    # upper hemisphere 2^6, lower 2^-3: 9 stops, robust and raw; each level holds half
    # the solid angle, far more than the 0.1 % tails of the robust range
    em = EnvMap(np.zeros((64, 128, 3)), "latlong")
    up = em.directions()[..., 1] > 0
    em = EnvMap(np.where(up[..., None], 2.0**6, 2.0**-3) * np.ones(3), "latlong")
    dr = statistics(em)["dynamic_range"]
    assert dr["stops"] == pytest.approx(9.0, abs=1e-12)
    assert dr["stops_raw"] == pytest.approx(9.0, abs=1e-12)
    assert dr["low"] == pytest.approx(2.0**-3) and dr["high"] == pytest.approx(2.0**6)
    assert dr["positive_share"] == 1.0
    # a single hot texel at the pole moves the raw range but not the robust one
    px = em.pixels.copy()
    px[0, 0] = 2.0**20
    dr2 = statistics(EnvMap(px, "latlong"), sun=False)["dynamic_range"]
    assert dr2["stops_raw"] == pytest.approx(23.0) and dr2["stops"] == pytest.approx(9.0)


def test_percentiles_by_solid_angle_latlong():
    """Y = 2^(4 d_y).  Solid angle is uniform in d_y (Archimedes), so the p-th
    percentile is 2^(4 (2p − 1)); counting texels equally (poles as big as the
    equator) would give 2^(4 sin(π (p − ½)))."""
    h = 256
    em0 = EnvMap(np.zeros((h, 2 * h, 1)), "latlong")
    dy = em0.directions()[..., 1]
    em = EnvMap(2.0 ** (4 * dy)[..., None], "latlong")
    pct = statistics(em, sun=False)["luminance"]["percentiles"]
    # each row is one value at its centre: d_y of a row centre is off its band's
    # quantile by ≤ half the band's d_y height, ≤ π/(2h)
    tol = math.pi / (2 * h)
    for key, p in [("p1", 0.01), ("p50", 0.5), ("p99", 0.99), ("p99.9", 0.999)]:
        got = math.log2(pct[key]) / 4
        assert got == pytest.approx(2 * p - 1, abs=tol), key
    # the texel-counting answer is far outside that tolerance at the tails
    counted = math.log2(np.percentile(em.pixels[..., 0], 99.0)) / 4
    assert abs(counted - 0.98) > 3 * tol
    dr = dynamic_range(luminance_map(em), em.solid_angle)
    assert dr["stops"] == pytest.approx(4 * (0.998 - -0.998), abs=8 * tol)


def test_weighted_percentiles_definition():
    rng = np.random.default_rng(3)
    v = rng.normal(size=501)
    # equal weights: the Hazen plotting position (numpy's method="hazen")
    np.testing.assert_allclose(
        weighted_percentiles(v, np.ones_like(v), [1, 25, 50, 99.9]),
        np.percentile(v, [1, 25, 50, 99.9], method="hazen"),
        rtol=1e-12,
    )
    # zero weights are ignored; a weight of k is k copies up to the interpolation
    # between copies (here exact: the values are each repeated)
    w = rng.integers(0, 4, size=v.size).astype(float)
    rep = np.repeat(v, w.astype(int))
    for q in (10.0, 50.0, 90.0):
        got = weighted_percentiles(v, w, [q])[0]
        lo, hi = np.percentile(rep, [q - 0.5, q + 0.5], method="inverted_cdf")
        assert lo <= got <= hi
    with pytest.raises(UsageError):
        weighted_percentiles(v, np.zeros_like(v), [50])


def test_nonfinite_and_negative_are_counted_and_excluded():
    px = np.ones((16, 32, 3))
    px[8, 3] = [np.nan, 1.0, 1.0]
    px[8, 4] = [np.inf, -np.inf, 1.0]
    px[9, 9] = [-2.0, 1.0, 1.0]
    em = EnvMap(px, "latlong")
    st = statistics(em)
    assert st["nonfinite_count"] == 3 and st["negative_count"] == 1
    assert st["usable_texels"] == 16 * 32 - 2
    # the usable texels: all 1 but one with R = −2, Ω-weighted
    om = em.solid_angle
    mean_r = (np.sum(om) - om[8, 3] - om[8, 4] - 3 * om[9, 9]) / (np.sum(om) - om[8, 3] - om[8, 4])
    assert st["mean"][0] == pytest.approx(mean_r, rel=1e-12)
    assert st["min"] == [-2.0, 1.0, 1.0]
    np.testing.assert_allclose(st["flux"], flux(em))  # non-finite values count 0
    json.dumps(st)


@pytest.fixture(scope="module")
def sky_sun():
    scene = ps.get_scene("sky_sun")
    return scene, ps.render_probe(scene, "latlong", 128, samples_per_axis=2)


def _analytic_share(scene: Scene) -> float:
    """Y flux of the sun disk (L Ω, exact) over sun + sky (dense quadrature)."""
    sun = float(np.asarray(scene.sun.radiance) @ REC709_Y) * scene.sun.solid_angle
    sky = float(ps.integrate_sphere(scene.sky, 1024) @ REC709_Y)
    return sun / (sun + sky)


def test_sun_of_sky_sun(sky_sun):
    scene, em = sky_sun
    s = statistics(em)["sun"]
    ang = math.degrees(math.acos(min(1.0, float(np.dot(s["direction"], scene.sun.direction)))))
    # measured 0.30° off (a quarter texel: the sun is unresolved); bound 0.4°, under
    # half a texel (0.70°)
    assert ang < 0.4
    assert s["elevation_deg"] == pytest.approx(
        math.degrees(math.asin(scene.sun.direction[1])), abs=0.35
    )  # measured 0.27°
    # the light keeps the flux above the ring fill: the sky under the region
    # (≤ 3e-5 of the sun's radiance over ≈ 13 Ω_sun) is all that is lost: measured
    # 3.9e-5 relative; bound 1e-4 (deterministic render)
    assert s["flux_share"] == pytest.approx(_analytic_share(scene), rel=1e-4)
    # a 0.27° disk in 1.4° texels is unresolved: the equivalent-disk radius is bounded
    # by the true radius below (texel averages never exceed L_sun) and by the region
    assert 0.27 <= s["angular_radius_deg"] <= s["region_radius_deg"]


def test_sun_radius_of_a_resolved_disk():
    # a 2° sun covers whole 1.4° texels: Ω_eq = Φ / L_sun is exact up to the fill
    scene = Scene(sky=DaylightSky(ps.scenes.SUN_DIR), sun=Sun.from_degrees(ps.scenes.SUN_DIR, 2.0))
    em = ps.render_probe(scene, "latlong", 128, samples_per_axis=2)
    s = statistics(em)["sun"]
    assert s["angular_radius_deg"] == pytest.approx(2.0, rel=1e-3)  # measured −0.074 %
    # edge texels below 1 % of the peak stay out of the region: measured −0.104 % of
    # the flux; bound 0.14 %
    assert s["flux_share"] == pytest.approx(_analytic_share(scene), rel=1.4e-3)
    assert s["region_radius_deg"] > 2.0


def _aperture_share(em: EnvMap, direction, radius_deg: float) -> float:
    """Brute-force aperture photometry: Σ Ω max(Y, 0) in a cone minus the annulus
    (r … 2r) mean times the cone's Ω, over the map's Σ Ω Y."""
    y = luminance_map(em)
    om = em.solid_angle * em.valid
    ang = np.degrees(np.arccos(np.clip(em.directions() @ np.asarray(direction), -1, 1)))
    cone, ann = ang < radius_deg, (ang >= radius_deg) & (ang < 2 * radius_deg)
    bg = np.sum(om * y * ann) / np.sum(om * ann)
    return float((np.sum(om * np.maximum(y, 0) * cone) - bg * np.sum(om * cone)) / np.sum(om * y))


def test_sun_of_the_esplanade_probe():
    em = envmap.load(PROBES / "esplanade.exr")
    s = statistics(em)["sun"]
    assert s is not None and s["direction"][1] > 0.5  # upper hemisphere (near zenith)
    # aperture photometry on the positive part (the DWAB compression rings the light
    # with negative texels, −4.6 % of the map's flux, which the region leaves out):
    # 0.347 … 0.351 for apertures of 2 … 8°; the detector measures 0.348
    bf = _aperture_share(em, s["direction"], 5.0)
    assert s["flux_share"] == pytest.approx(bf, abs=0.01)
    assert 0.3 < s["flux_share"] < 0.4


@pytest.mark.parametrize("name", ["dawn", "apartment"])
def test_no_sun_where_no_compact_region_dominates(name):
    em = envmap.load(PROBES / f"{name}.exr")
    y = luminance_map(em)
    k = np.unravel_index(int(np.argmax(y)), y.shape)
    peak = em.directions()[k]
    # brute force: the 0.02 sr cone (extract_sun's max_solid_angle) around the peak
    # holds < 10 % (its min_flux_share) of the flux, so there is no sun to report
    r = math.degrees(math.acos(1 - 0.02 / (2 * math.pi)))
    ang = np.degrees(np.arccos(np.clip(em.directions() @ peak, -1, 1)))
    om = em.solid_angle
    assert np.sum(om * y * (ang < r)) / np.sum(om * y) < 0.1
    assert statistics(em)["sun"] is None


def test_percentiles_of_a_real_probe_by_definition():
    em = envmap.load(PROBES / "esplanade.exr")
    y = luminance_map(em).ravel()
    om = em.solid_angle.ravel()
    pct = statistics(em, sun=False)["luminance"]["percentiles"]
    for key, p in [("p1", 0.01), ("p50", 0.5), ("p99", 0.99), ("p99.9", 0.999)]:
        v = pct[key]
        below = np.sum(om[y < v]) / np.sum(om)
        at_or_below = np.sum(om[y <= v]) / np.sum(om)
        # the Ω share below the percentile is p, up to one texel's share
        slack = om.max() / np.sum(om)
        assert below - slack <= p <= at_or_below + slack, key
