"""The default conversion keeps the flux of a sunny HDR probe (issue 16): ``convert`` and
``envmap convert`` default to the ``area`` filter; ``bilinear`` is one option away.

Ground truth: the flux Φ = Σ Ω L of the source, with each map's exact texel solid angles
(the lat-long source's written out here in closed form).  The probe is the real
esplanade (CC0, tests/data/probes): 67 % of its flux sits in the brightest 0.1 % of
texels, the case where point filters gain or lose energy.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import envmap
from envmap.cli import main
from envmap.hdr.policy import check_values

PROBE = Path(__file__).parent / "data" / "probes" / "esplanade.exr"
NAMES = envmap.projections.names()


def flux(em: envmap.EnvMap) -> float:
    """Σ Ω L of the channel mean, float64."""
    om = em.solid_angle.astype(np.float64)
    return float(np.tensordot(om, em.pixels[..., :3].astype(np.float64).mean(-1), om.ndim))


def latlong_flux(px: np.ndarray) -> float:
    """Closed form: texel row j of an H-row lat-long spans θ ∈ [πj/H, π(j+1)/H], so
    Ω_j = (2π/W)(cos θ_j − cos θ_{j+1})."""
    h, w = px.shape[:2]
    th = np.pi * np.arange(h + 1) / h
    om = (2 * np.pi / w) * (np.cos(th[:-1]) - np.cos(th[1:]))
    return float(np.einsum("h,hw->", om, px[..., :3].astype(np.float64).mean(-1)))


@pytest.fixture(scope="module")
def sources():
    em = check_values(envmap.load(PROBE), negative="clamp")  # DWAB ringing: not flux
    ll = envmap.convert(em, "latlong", size=96)
    # each projection as a source, at 64, from the default (area) conversion
    return {n: envmap.convert(ll, n, size=64) for n in NAMES}


def test_default_filter_is_area():
    import inspect

    assert inspect.signature(envmap.convert).parameters["filter"].default == "area"


def test_every_projection_pair_keeps_a_sun_probes_flux(sources):
    # the lat-long source's flux against the closed form: the measure itself is right
    ll = sources["latlong"]
    assert flux(ll) == pytest.approx(latlong_flux(ll.pixels), rel=1e-6)
    worst_default = worst_bilinear = 0.0
    for a in NAMES:
        for b in NAMES:
            if a == b:
                continue
            ref = flux(sources[a])
            got = flux(envmap.convert(sources[a], b, size=32)) / ref
            # measured worst 7.9 % (lat-long 64 → angular 32: a 3-texel sun over a 4×4
            # supersample cap); 9 % gives ~1 point of margin
            assert abs(got - 1) < 0.09, (a, b, got)
            worst_default = max(worst_default, abs(got - 1))
            bil = flux(envmap.convert(sources[a], b, size=32, filter="bilinear")) / ref
            worst_bilinear = max(worst_bilinear, abs(bil - 1))
    # the old default on the same pairs: measured worst × 8.75 (lat-long → angular) — the
    # test has power to tell the two defaults apart
    assert worst_bilinear > 1.0 > 10 * worst_default


def test_cli_convert_keeps_flux_by_default_bilinear_one_flag_away(tmp_path):
    ref = latlong_flux(check_values(envmap.load(PROBE), negative="clamp").pixels)
    out, fast = tmp_path / "ball.exr", tmp_path / "ball_bilinear.exr"
    base = ["convert", str(PROBE), "--to", "mirror_ball", "--size", "128", "--negative", "clamp"]
    assert main([*base[:2], str(out), *base[2:]]) == 0
    assert main([*base[:2], str(fast), *base[2:], "--filter", "bilinear"]) == 0
    got = flux(envmap.load(out)) / ref
    # measured 1.0015 (area, esplanade → mirror ball 128); 0.6 % margin covers the
    # half-float write of the output
    assert abs(got - 1) < 0.006
    # bilinear on the same conversion: measured 0.797 (the sun falls between samples)
    assert abs(flux(envmap.load(fast)) / ref - 1) > 0.1
