"""The working cube of a chain from a non-cube input (issue 18): its face size is what
the narrowest level needs, ``min(N_eq, max(N_0, ⌈k / tan(θ½/2)⌉))`` with k = 3 texels
per HWHM θ½ = acos(2^{−1/n}), not always the input's full resolution — and the
accuracy that costs, against the full-resolution integral over the input's own texels
(``tests/full_res_reference.py``, numpy only)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from full_res_reference import mean_radiance, phong_reference, rel_error

import envmap
from envmap.prefilter import build_mipchain
from envmap.prefilter.mipchain import working_cube_size
from envmap.projections import get as get_projection

PROBE = Path(__file__).resolve().parent / "data" / "probes" / "esplanade.exr"
CUBE = get_projection("cubemap")


def _need(n: float, k: float) -> int:
    """Written from the rule: θ½ = acos(2^{−1/n}) spans k face-centre texels."""
    half = math.acos(2.0 ** (-1.0 / n)) / 2.0
    return math.ceil(k / math.tan(half))


def test_size_rule_closed_form() -> None:
    big = envmap.EnvMap(np.zeros((1024, 2048, 1), np.float32), "latlong")
    small = envmap.EnvMap(np.zeros((256, 512, 1), np.float32), "latlong")
    n0 = 2048.0  # level 0 of the default chain (s = 10, b = 1)
    assert _need(n0, 3.0) == 231
    # the chain: 2048×1024 → 6×256² filters from 6×256² (N_0 wins), not 6×591²
    assert working_cube_size(big, n0, 256) == 256
    assert working_cube_size(big, n0, 128) == 231  # the lobe needs more than N_0
    assert working_cube_size(big, n0, 256, texels_per_hwhm=math.inf) == 591  # N_eq
    assert working_cube_size(big, None, 256) == 591
    assert working_cube_size(small, n0, 64) == 148  # never finer than the input
    assert working_cube_size(big, 32.0, 8) == _need(32.0, 3.0) == 29


@pytest.mark.skipif(not PROBE.exists(), reason="test probe missing")
def test_chain_from_latlong_within_the_stated_cost() -> None:
    # esplanade: a 512×256 lat-long with the sun; chain 6×8², 4 levels, s = 4, b = 1
    # (n = 32, 12.7, 5.04, 2): the narrowest lobe needs a 6×29² working cube where
    # N_eq = 148
    em = envmap.load(PROBE)
    chain = build_mipchain(em, "phong", levels=4, size=8, gloss_scale=4.0, method="auto")
    assert any("cubemap[6, 29, 29] → cubemap[6, 8, 8]" in p
               for p in chain.levels[0].meta["provenance"])  # fmt: skip
    floor = 1e-3 * float(mean_radiance(em).max())
    errs = []
    for m, lv in enumerate(chain.levels):
        d = CUBE.texel_dirs(lv.shape, np.float64)[0].reshape(-1, 3)
        ref = phong_reference(em, d, chain.lobe_exponents[m])
        errs.append(rel_error(lv.pixels.reshape(-1, 3).astype(np.float64), ref, floor))
    # measured per level (max / RMS over every texel): 9.7e-2 / 1.8e-2, 6.1e-2 / 1.6e-2,
    # 5.4e-2 / 1.8e-2, 3.8e-2 / 1.7e-2; from the 6×148² cube of as many texels as the
    # input (the rule before): 5.4e-2 / 7.9e-3, 4.6e-2 / 1.0e-2, 3.2e-2 / 1.2e-2,
    # 2.0e-2 / 9.7e-3 — the coarser working cube about doubles the error (the sun's
    # flux placed at coarser texel centres).  Bounds: measured × 1.25.
    assert max(e.max() for e in errs) <= 0.12
    assert max(float(np.sqrt(np.mean(e * e))) for e in errs) <= 0.023
