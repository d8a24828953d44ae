"""Wide levels of a ``levels="auto"`` chain from a reduced source (issue 13, build time).

:mod:`envmap.prefilter.reduced`: the hot texels' excess summed exactly, the capped rest
box-averaged 2 × 2 at a time; and the float32 kernel blocks of the ``cube`` method.
References, independent of the code under test: each map's own texel solid angles
(the projection's, summed here texel by texel) and the full-resolution integral
``((n+1)/2π) Σ Ω L max(R·d, 0)^n`` over the input's texels (``full_res_reference``).
Relative error: ``|got − ref| / max(ref, 1e-3 × mean radiance)``, largest channel.
"""

from __future__ import annotations

import itertools
import math
from types import SimpleNamespace

import numpy as np
import pytest
from full_res_reference import mean_radiance, phong_reference, rel_error

import envmap
from envmap.prefilter import reduced
from envmap.prefilter.cubesym import prefilter_cube, rotations
from envmap.prefilter.design import C_MOM, C_SRC, FILTER_SHARE, P_MOM, P_SRC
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


# ---- moment sources -----------------------------------------------------------------------
def _rotations():
    """The 24 proper rotations of the cube: signed permutation matrices, det +1."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            m[np.arange(3), perm] = signs
            if np.linalg.det(m) > 0:
                out.append(m)
    return out


@pytest.mark.parametrize("factor", [2, 4])
def test_moment_source_holds_each_images_flux_moments(factor):
    """Every row ``J`` and rotation ``g``: ``Σ Ω L (1, u, v, u², uv, v²)`` over the fine
    texels of the coarse texel nearest ``R_g c_J``, ``(u, v)`` the gnomonic offsets about
    its centre along ``R_g e₁(J), R_g e₂(J)`` — summed here texel by texel; the frames
    orthonormal, tangent and carried by the rotations."""
    rng = np.random.default_rng(7)
    px = rng.uniform(0.0, 2.0, (6, 8, 8, 3))
    px[2, 3, 5] = 400.0  # a hot texel
    fine = envmap.EnvMap(px.astype(np.float32), "cubemap")
    coarse, mom = reduced.moment_source(fine, factor)
    m, ch = 8 // factor, 3
    assert coarse.shape[:3] == (6, m, m) and mom.rows.shape == (6 * m * m, 6 * 24 * ch + 1)
    dc = coarse.directions().reshape(-1, 3).astype(np.float64)
    e1, e2 = mom.e1.astype(np.float64), mom.e2.astype(np.float64)
    np.testing.assert_allclose(np.stack([(e1 * e1).sum(1), (e2 * e2).sum(1)]), 1.0, atol=1e-6)
    np.testing.assert_allclose(np.stack([(e1 * e2).sum(1), (e1 * dc).sum(1), (e2 * dc).sum(1)]),
                               0.0, atol=1e-6)  # fmt: skip
    df = fine.directions().reshape(-1, 3).astype(np.float64)
    om = fine.solid_angle.reshape(-1).astype(np.float64)
    lf = fine.pixels.reshape(-1, ch).astype(np.float64)
    f, j, i = np.unravel_index(np.arange(6 * 64), (6, 8, 8))
    owner = (f * m + j // factor) * m + i // factor  # the coarse texel of each fine one
    rows = mom.rows[:, :-1].reshape(-1, 6, 24, ch).astype(np.float64)
    np.testing.assert_allclose(mom.rows[:, -1], coarse.solid_angle.reshape(-1), rtol=1e-6)
    rots = rotations()  # the layout's order; the same 24 matrices as written here
    assert sorted(map(bytes, rots)) == sorted(map(bytes, np.array(_rotations())))
    for g, rot in enumerate(rots):
        img_d = dc @ rot.T
        img = np.argmax(img_d @ dc.T, axis=1)  # the texel at R c_J
        assert np.allclose(dc[img], img_d, atol=1e-6)  # rotations map texels to texels
        a1, a2 = e1 @ rot.T, e2 @ rot.T
        np.testing.assert_allclose(e1[img], a1, atol=1e-6)  # frames carried by rotation
        for jj in range(6 * m * m):
            k = img[jj]
            sel = owner == k
            p = df[sel] / (df[sel] @ dc[k])[:, None] - dc[k]
            u, v = p @ a1[jj], p @ a2[jj]
            w = om[sel][:, None] * lf[sel]
            want = np.stack([w.sum(0), (w * u[:, None]).sum(0), (w * v[:, None]).sum(0),
                             (w * (u * u)[:, None]).sum(0), (w * (u * v)[:, None]).sum(0),
                             (w * (v * v)[:, None]).sum(0)])  # fmt: skip
            scale = np.abs(want).max(axis=1, keepdims=True) + 1e-30
            # float32 storage: ≲ 1e-7 of each moment's scale measured; bound 1e-5
            np.testing.assert_allclose(rows[jj, :, g] / scale, want / scale, atol=1e-5)


@pytest.fixture(scope="module")
def sun_cube():
    """esplanade as a 6 × 128² cube with its suns in the map (a sun at ~2.5e4 × … the
    hardest case for a reduction: 67 % of the flux in 0.1 % of the texels)."""
    em = envmap.load(f"{PROBES}/esplanade.exr").to("cubemap", size=128, filter="area")
    return em.with_pixels(np.maximum(em.pixels, 0.0))


@pytest.mark.parametrize("n, size, src", [(32.0, 16, 32), (8.0, 16, 16), (52.0, 32, 16)])
def test_moment_level_is_within_the_planners_bound(sun_cube, n, size, src):
    """A level from the moment source of the hot-capped rest (+ the hot texels within
    the cut-off) against the full-resolution integral over the 6 × 128² sun probe at
    400 of its texel centres: within the planner's ``C_MOM / k_m^P_MOM``; the box source
    (+ hot texels) at the same size is ≥ 10× further off."""
    plan = SimpleNamespace(eps=5e-6, block_dtype="float32")
    filt = LEVEL_FILTERS.get("cube")
    srcs = reduced.ReducedSources(sun_cube)
    lv = srcs.level(filt, n, size, src, plan, "moments")
    box = srcs.level(filt, n, size, src, plan, "box")
    d = lv.directions().reshape(-1, 3).astype(np.float64)
    pick = np.random.default_rng(2).choice(len(d), 400, replace=False)
    ref = phong_reference(sun_cube, d[pick], n)
    floor = 1e-3 * mean_radiance(sun_cube)
    got = lv.pixels.reshape(-1, 3)[pick].astype(np.float64)
    err = rel_error(got, ref, floor).max()
    err_box = rel_error(box.pixels.reshape(-1, 3)[pick].astype(np.float64), ref, floor).max()
    km = float(phong_hwhm(n)) * src / 2.0
    # the law alone (measured 1.4e-4 and 1.6e-4 at k_m = 3.3, 1.6–1.8× under it; 7.2e-3
    # at 1.3, the smallest k_m the planner uses, 1.45× under it); the planner adds the
    # filtering share on top
    bound = C_MOM / km**P_MOM
    print(f"\nn={n:g} from {src}² moments (k_m = {km:.1f}): max {err:.2e} (box + hot "
          f"{err_box:.2e}), bound {bound:.2e}")  # fmt: skip
    assert err <= bound
    assert err_box > 10 * err


@pytest.mark.parametrize("n, eps", [(3.0, None), (40.0, 5e-6), (300.0, 5e-6), (300.0, None)])
def test_hot_term_is_the_direct_sum(n, eps):
    """:func:`reduced.hot_term` (grouped dense blocks, pairs under 1e-16 of the peak left
    out) against ``((n+1)/2π) Σ_h F_h max(R·d_h, 0)^n`` written out over every (target,
    hot texel) pair; with ``eps`` the targets farther than ``θ_ε`` from every hot texel
    are zero.  Hot texels: a tight cluster (a sun's rim) plus scattered ones."""
    rng = np.random.default_rng(11)
    cl = np.array([0.3, -0.5, 0.8]) + 0.02 * rng.normal(size=(40, 3))
    d = np.concatenate([cl, rng.normal(size=(4, 3))])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    flux = rng.uniform(0.0, 1.0, (len(d), 3)) * rng.uniform(0.01, 100.0, (len(d), 1))
    size = 24
    got = reduced.hot_term(size, n, d, flux, eps).reshape(-1, 3)
    dt = envmap.EnvMap(np.zeros((6, size, size, 3), np.float32), "cubemap")
    dt = dt.directions().reshape(-1, 3).astype(np.float64)
    c = dt @ d.T
    want = (n + 1) / (2 * math.pi) * (np.maximum(c, 0.0) ** n) @ flux
    if eps is not None:
        want[c.max(axis=1) < math.cos(math.acos(eps ** (1 / n)))] = 0.0
        assert 0 < np.count_nonzero(want[:, 0]) < len(want)  # the cut-off acts here
    scale = np.abs(want).max()
    # float64 sums in another order (1e-16 relative) and the pairs left out (< 1e-16 of
    # the peak each, 44 hot texels): measured ≤ 1.7e-15 of the largest value; bound 1e-13
    print(f"\nn={n:g} eps={eps}: max diff {np.abs(got - want).max() / scale:.1e} of the largest")
    np.testing.assert_allclose(got / scale, want / scale, rtol=0, atol=1e-13)


@pytest.mark.parametrize("n", [50.0, 406.0, 2048.0])
def test_float32_kernel_series_branch(n):
    """``phong_kernel(n).direct(c, cmin)`` with every cosine within ``SERIES_X`` of 1
    (``ln c`` from its six-term series) against float64 ``c^n`` of the same float32
    cosines: the series' remainder (≤ 1.2e-8 in ``ln c``) and float32 rounding only."""
    from envmap.prefilter.cubesym import SERIES_X, phong_kernel

    rng = np.random.default_rng(5)
    c = (1.0 - SERIES_X * rng.uniform(0.0, 1.0, (64, 3000)) ** 2).astype(np.float32)
    want = c.astype(np.float64) ** n
    got = phong_kernel(n).direct(c.copy(), 1.0 - SERIES_X).astype(np.float64)
    keep = want > 1e-30  # float32 underflows below 1e-38
    rel = np.abs(got - want)[keep] / want[keep]
    # ln K off by ≤ n·1.2e-8 (remainder) plus float32 rounding of the Horner sum (a few
    # ulp of |ln K| ≤ 70 where K > 1e-30): measured ≤ 1.8e-7 · (1 + |ln K|) at
    # n = 50 … 2048 (the log branch: ~6e-8 · |ln K|); bound 1e-6 · (1 + |ln K|)
    lnk = np.abs(np.log(want[keep]))
    print(f"\nn={n:g}: max rel {rel.max():.1e}, max rel/(1+|ln K|) {(rel / (1 + lnk)).max():.1e}")
    assert np.all(rel <= 1e-6 * (1.0 + lnk))
    # a cmin too low for the series takes the log (the same float32 values as before)
    low = c.copy()
    low[0, 0] = 0.5
    ref = np.exp(np.float32(n) * np.log(low))
    np.testing.assert_array_equal(phong_kernel(n).direct(low.copy(), 0.4), ref)


def test_rotated_flux_is_the_rotated_pixels_times_their_solid_angles(monkeypatch):
    """``cubesym.rotated_flux`` (written in bands of rows) against ``rotated_pixels``
    (whole faces at once) times each row's solid angle, then the solid angle: the same
    float32 products, bit for bit, for one band and for many."""
    from envmap.prefilter import cubesym

    rng = np.random.default_rng(9)
    px = rng.uniform(0.0, 3.0, (6, 12, 12, 3)).astype(np.float32)
    px[1, 2, 3, 0] = np.inf  # non-finite texels read as 0 in both
    em = envmap.EnvMap(px, "cubemap")
    om = em.solid_angle.reshape(-1, 1).astype(np.float32)
    want = np.concatenate([cubesym.rotated_pixels(em) * om, om], axis=1)
    np.testing.assert_array_equal(cubesym.rotated_flux(em), want)
    monkeypatch.setattr(cubesym, "_BAND_BYTES", 1)  # one row per band
    np.testing.assert_array_equal(cubesym.rotated_flux(em), want)


def test_auto_levels_on_two_threads_are_those_of_one():
    """``levels="auto"`` filters its levels on envmap's threads, the reduced sources made
    once under a lock: the chain on 2 threads is the chain on 1, bit for bit (a 6 × 32²
    esplanade cube: levels from the input and from a moment source)."""
    from envmap.threads import limit_threads

    em = envmap.load(f"{PROBES}/esplanade.exr").to("cubemap", size=32, filter="area")
    em = em.with_pixels(np.maximum(em.pixels, 0.0))
    chains = []
    for nt in (1, 2):
        with limit_threads(nt):
            chains.append(envmap.prefilter(em.with_pixels(em.pixels.copy()), "phong",
                                           levels="auto", tolerance=3e-2))  # fmt: skip
    kinds = set(chains[0].design["source_kinds"])
    assert {"full", "moments"} <= kinds
    for a, b in zip(chains[0].levels, chains[1].levels, strict=True):
        np.testing.assert_array_equal(a.pixels, b.pixels)
