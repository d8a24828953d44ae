"""The ``auto`` planner: per level the cheaper of sh / spatial predicted to meet the
tolerance; the planned chain is checked against brute on the same sources."""

from __future__ import annotations

import numpy as np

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
    on the full-resolution source: every level within the 1e-3 tolerance (measured
    ≤ 8.6e-4: the chain's own source downsampling included); 20 % headroom for
    OpenCV's fixed-point interpolation weights on other platforms."""
    src = ps.render(ps.DEFAULT_PROBE, "cubemap", 32, spp=4)
    chain = envmap.prefilter(src, levels=5, size=16, method="auto")
    errs = []
    for lv, n in zip(chain.levels, chain.exponents, strict=True):
        ref = prefilter_brute(src, n, "cubemap", lv.size)
        errs.append(metrics.rel_rmse_luminance(lv, ref))
    print(
        "\nauto vs brute per level:",
        [f"{e:.1e}" for e in errs],
        [lv.meta["provenance"][-2].split(" (")[0] for lv in chain.levels],
    )
    assert max(errs) <= 1.2e-3
    assert all(np.isfinite(lv.pixels).all() for lv in chain.levels)
