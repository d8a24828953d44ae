"""Wide levels of a ``levels="auto"`` chain from a reduced source (issue 13, build time).

:mod:`envmap.prefilter.reduced`: the hot texels' excess summed exactly, the capped rest
box-averaged 2 × 2 at a time; and the float32 kernel blocks of the ``cube`` method.
References, independent of the code under test: each map's own texel solid angles
(the projection's, summed here texel by texel) and the full-resolution integral
``((n+1)/2π) Σ Ω L max(R·d, 0)^n`` over the input's texels (``full_res_reference``).
Relative error: ``|got − ref| / max(ref, 1e-3 × mean radiance)``, largest channel.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from full_res_reference import mean_radiance, phong_reference, rel_error

import envmap
from envmap.prefilter import reduced
from envmap.prefilter.cubesym import prefilter_cube
from envmap.prefilter.design import C_SRC, FILTER_SHARE, P_SRC
from envmap.prefilter.lobes import phong_hwhm
from envmap.prefilter.mipchain import LEVEL_FILTERS, SUN_MODES

PROBES = "tests/data/probes"


@pytest.fixture(scope="module")
def residual():
    """esplanade as a 6 × 64² cube, its suns split out (the residual an auto chain
    filters; it still holds texels at ~500 × its mean)."""
    em = envmap.load(f"{PROBES}/esplanade.exr").to("cubemap", size=64, filter="area")
    em = em.with_pixels(np.maximum(em.pixels, 0.0))
    return SUN_MODES.get("auto")(em)[1]


def test_reduce_cube_keeps_every_coarse_texels_flux():
    rng = np.random.default_rng(3)
    em = envmap.EnvMap(rng.uniform(0.0, 5.0, (6, 8, 8, 3)).astype(np.float32), "cubemap")
    small = reduced.reduce_cube(em)
    assert small.shape[:3] == (6, 4, 4)
    om, om2 = em.solid_angle.astype(np.float64), small.solid_angle.astype(np.float64)
    px = em.pixels.astype(np.float64)
    for f in range(6):
        for j in range(4):
            for i in range(4):
                blk = (f, slice(2 * j, 2 * j + 2), slice(2 * i, 2 * i + 2))
                # the coarse texel is exactly the four fine ones (float32 solid angles)
                assert om2[f, j, i] == pytest.approx(om[blk].sum(), rel=1e-6)
                flux = (px[blk] * om[blk][..., None]).sum(axis=(0, 1))
                # float32 result: 6e-8 relative; bound 1e-6
                np.testing.assert_allclose(small.pixels[f, j, i] * om2[f, j, i], flux, rtol=1e-6)
    with pytest.raises(envmap.errors.UsageError, match="even"):
        reduced.reduce_cube(small.to("cubemap", size=3, filter="area"))


def test_split_hot_is_exact_and_bounded(residual, monkeypatch):
    rest, d, flux = reduced.split_hot(residual)
    om = residual.solid_angle.astype(np.float64)[..., None]
    px, rp = residual.pixels.astype(np.float64), rest.pixels.astype(np.float64)
    cap = reduced.HOT_RATIO * mean_radiance(residual)
    assert len(d) > 0 and np.all(rp <= cap * (1 + 1e-6))
    # the excess at the hot directions plus the rest is the map's flux, texel by texel
    idx = np.array([np.argmin(np.linalg.norm(residual.directions().reshape(-1, 3) - x, axis=1))
                    for x in d])  # fmt: skip
    back = (rp * om).reshape(-1, 3)
    back[idx] += flux
    np.testing.assert_allclose(back, (px * om).reshape(-1, 3), rtol=1e-6, atol=0)
    monkeypatch.setattr(reduced, "HOT_MAX", 5)
    _, d5, f5 = reduced.split_hot(residual)
    assert len(d5) == 5  # the cap is raised to keep only the brightest five
    assert set(map(tuple, d5.round(9))) <= set(map(tuple, d.round(9)))


@pytest.mark.parametrize("n, src", [(16.0, 32), (4.0, 32), (1.5, 16)])
def test_reduced_level_is_within_the_planners_bound(residual, n, src):
    """A level from the reduced source (+ exact hot term) against the full-resolution
    integral over the 6 × 64² residual: within the planner's ``C_SRC / k_s^P_SRC`` plus
    the filtering share at T = 1e-2; the box average alone, without the hot split, is
    not (the hot texels are what a box average gets wrong)."""
    plan = SimpleNamespace(eps=5e-6, block_dtype="float32")
    filt = LEVEL_FILTERS.get("cube")
    size = 16
    ks = float(phong_hwhm(n)) / (2.0 / src)
    lv = reduced.ReducedSources(residual).level(filt, n, size, src, plan)
    d = lv.directions().reshape(-1, 3).astype(np.float64)
    ref = phong_reference(residual, d, n)
    floor = 1e-3 * mean_radiance(residual)
    err = rel_error(lv.pixels.reshape(-1, 3).astype(np.float64), ref, floor).max()
    plain = residual
    while plain.size > src:
        plain = reduced.reduce_cube(plain)
    err_plain = rel_error(filt(plain, n, size, plan).pixels.reshape(-1, 3).astype(np.float64),
                          ref, floor).max()  # fmt: skip
    bound = C_SRC / ks**P_SRC + FILTER_SHARE * 1e-2
    print(f"\nn={n:g} from {src}² (k_s = {ks:.1f}): max {err:.2e} (box alone {err_plain:.2e}), "
          f"bound {bound:.2e}")  # fmt: skip
    assert err <= bound
    assert err_plain > 2 * err


def test_float32_blocks_match_the_full_resolution_integral(residual):
    """``block_dtype=float32``: off the float64 sum by ≲ n·1.2e-7 (cube_filter's
    note); at n = 300 with a 1e-8 cut-off the whole error is that."""
    n = 300.0
    lv = prefilter_cube(residual, n, 16, eps=1e-8, normalization="analytic",
                        block_dtype=np.float32)  # fmt: skip
    d = lv.directions().reshape(-1, 3).astype(np.float64)
    ref = phong_reference(residual, d, n)
    err = rel_error(lv.pixels.reshape(-1, 3).astype(np.float64), ref,
                    1e-3 * mean_radiance(residual)).max()  # fmt: skip
    print(f"\nfloat32 blocks n={n:g}: max {err:.2e}")
    assert err <= n * 1.2e-7
    assert math.isfinite(err)
