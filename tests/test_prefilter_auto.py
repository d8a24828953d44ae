"""The ``auto`` planner: per level the cheaper of sh / spatial predicted to meet the
tolerance; the planned chain is checked against brute on the same sources."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import envmap
import probes_synth as ps
from envmap import metrics
from envmap.prefilter import plan_level, prefilter_brute


def test_plans_wide_lobes_to_sh_and_narrow_ones_to_spatial():
    wide = plan_level(2.0, 6 * 32 * 32, 6 * 8 * 8, 1e-3)
    narrow = plan_level(2048.0, 6 * 64 * 64, 6 * 64 * 64, 1e-3)
    assert wide.method == "sh" and narrow.method == "spatial"
    assert narrow.predicted_error <= 1e-3


def test_auto_chain_meets_the_tolerance_against_brute():
    """Sky + sun + patches (3° sun at 60× the sky), 6×32² source, 5 levels, against brute
    on the full-resolution source: every level within the 1e-3 tolerance (the planner's
    contract; 20 % headroom for OpenCV's fixed-point interpolation weights on other
    platforms) — and, tighter, within 1.35× of what it achieves now: measured ≤ 3.7e-6
    (level 3; the chain's own source downsampling included)."""
    src = ps.render(ps.DEFAULT_PROBE, "cubemap", 32, samples_per_axis=4)
    chain = envmap.prefilter(src, levels=5, size=16, method="auto")
    errs = []
    for lv, n in zip(chain.levels, chain.lobe_exponents, strict=True):
        ref = prefilter_brute(src, n, "cubemap", lv.size)
        errs.append(metrics.rel_rmse_luminance(lv, ref))
    print(
        "\nauto vs brute per level:",
        [f"{e:.1e}" for e in errs],
        [lv.meta["provenance"][-2].split(" (")[0] for lv in chain.levels],
    )
    assert max(errs) <= 1.2e-3
    assert max(errs) <= 5e-6
    assert all(np.isfinite(lv.pixels).all() for lv in chain.levels)


PROBES = Path(__file__).parent / "data" / "probes"  # shipped with the tests (CC0)
REAL = ("apartment", "dawn", "esplanade")


def _levels_vs_brute(src, chain, proj):
    return [
        metrics.rel_rmse_luminance(lv, prefilter_brute(src, n, proj, lv.size))
        for lv, n in zip(chain.levels, chain.lobe_exponents, strict=True)
    ]


@pytest.mark.parametrize("name", REAL)
def test_auto_cube_chain_on_real_probes(name):
    """The CC0 probes of tests/data/probes (512×256, area-reduced to a 6×16² cube), 5 levels: every
    level within the 1e-3 tolerance of brute on the same source (measured ≤ 5.3e-6 on
    the cube levels at 6×32² — the symmetric filter's ε = 1e-5 cut-off — and 0 on the
    1×1 level, which the planner gives to brute)."""
    path = PROBES / f"{name}.exr"
    src = envmap.load(path, "latlong").to("cubemap", size=16, filter="area")
    chain = envmap.prefilter(src, levels=5, size=16, method="auto")
    assert max(_levels_vs_brute(src, chain, "cubemap")) <= 1e-3
    plans = [next(p for p in lv.meta["provenance"] if p.startswith("auto:")) for lv in chain.levels]
    assert all(p.startswith("auto: cube") for p in plans[:4]) and plans[4].startswith("auto: brute")


@pytest.mark.parametrize("name", ["apartment", "esplanade"])
def test_auto_latlong_chain_on_real_probes(name):
    """A lat-long chain from a 128×64 lat-long (no cube resampling: the planner filters
    the input itself), s = 4 so that every lobe spans ≥ 4 texels: within 1e-3 of brute
    (measured ≤ 6.7e-4, the sh method's band criterion, on the esplanade's sun)."""
    path = PROBES / f"{name}.exr"
    # negative DWAB ringing clamped on read: envmap.prefilter clamps it by default
    # (issue 16), so the brute reference must see the same non-negative map (with the
    # ringing kept on one side only the esplanade's levels differed by 3.1e-2)
    src = envmap.load(path, "latlong", negative="clamp").to("latlong", size=64, filter="area")
    chain = envmap.prefilter(src, levels=4, size=16, to="latlong", method="auto", gloss_scale=4.0)
    assert max(_levels_vs_brute(src, chain, "latlong")) <= 1e-3


def test_auto_chain_sky_sun_scene():
    """The synthetic sky_sun scene (a bright sun disk) on a 6×16² cube, 5 levels: within
    the 1e-3 tolerance of brute, and within 1.35× of the measured ≤ 6.0e-6 (level 2)."""
    src = ps.render_probe(ps.get_scene("sky_sun"), "cubemap", 16, samples_per_axis=2)
    chain = envmap.prefilter(src, levels=5, size=16, method="auto")
    assert max(_levels_vs_brute(src, chain, "cubemap")) <= 8e-6


def test_cube_method_matches_brute_and_symmetry():
    """prefilter_cube vs prefilter_brute on sky + sun + patches, 6×32² → 6×16² and
    6×16² → 6×2², n = 0.5 … 2048: the ε = 1e-5 cut-off bounds the difference (measured
    ≤ 6.8e-7 at 16², bound 1e-6; 7.5e-6 at 2², bound 1e-5; n = 0 is left out: its hard
    90° edge meets texel pairs at exactly c = 0 that round either way in the two
    methods, 1e-3 at 16²); the rotation map is a permutation of the texels."""
    from envmap.prefilter.cubesym import prefilter_cube, rotated_index

    for nt in (2, 4, 16):
        half = nt // 2
        jj, ii = np.mgrid[:half, :half]
        img = rotated_index((4 * nt + jj.ravel()) * nt + ii.ravel(), nt).ravel()
        assert np.array_equal(np.sort(img), np.arange(6 * nt * nt))
    src = ps.render(ps.DEFAULT_PROBE, "cubemap", 16, samples_per_axis=4)
    for n, size, tol in ((0.5, 16, 1e-6), (1.0, 16, 1e-6), (16.0, 16, 1e-6), (200.0, 16, 1e-6),
                         (2048.0, 16, 1e-6), (64.0, 2, 1e-5)):  # fmt: skip
        a = prefilter_cube(src, n, size)
        b = prefilter_brute(src, n, "cubemap", size)
        assert metrics.rel_rmse(a, b).max() <= tol, (n, size)
