"""Accuracy of any → any conversion against analytic probes rendered directly into
the target as texel averages (docs/conventions.md §6.1: solid-angle weighted relative RMSE on
luminance).

Sources and expected images are rendered with the tests' independent geometry oracle
(``oracle_projections``, via the ``render_cached`` fixture), never with the
``envmap.projections`` under test.

Bounds are the errors measured when the test was written (printed by the test, see
``-s``) with ~30 % headroom, so a regression in geometry, seams or filtering fails
while float noise and platform differences in OpenCV's fixed-point interpolation
(1/32-texel weights) do not.  The ``smooth`` probe (sky gradient only) isolates
geometry/seam errors; the ``probe`` (sun + hard-edged patches) measures filtering.
"""

from __future__ import annotations

import numpy as np
import pytest
from oracle_projections import render as oracle_render

import envmap
from envmap import EnvMap, metrics
from envmap.geometry import yaw_pitch_roll

SRC_SIZE = {
    "latlong": 128,
    "cubemap": 64,
    "mirror_ball": 256,
    "angular": 256,
    "octahedral": 128,
    "dual_paraboloid": 64,
}

# (source, target, target size) → bound on e_rel(Y) per filter, smooth probe.
# Sources have ≈ 2× the target's linear resolution.  Mirror ball and angular sources
# squeeze the neighbourhood of −F into their outermost texel ring, which is why their
# bounds are larger (see test_mirror_ball_error_is_at_the_rim).
SMOOTH_BOUNDS = {
    ("latlong", "cubemap", 32): {
        "nearest": 0.036,
        "bilinear": 0.0096,
        "bicubic": 0.021,
        "area": 0.0073,
    },
    ("latlong", "mirror_ball", 64): {
        "nearest": 0.048,
        "bilinear": 0.036,
        "bicubic": 0.039,
        "area": 0.013,
    },
    ("latlong", "angular", 64): {
        "nearest": 0.048,
        "bilinear": 0.013,
        "bicubic": 0.015,
        "area": 0.0074,
    },
    ("latlong", "dual_paraboloid", 32): {
        "nearest": 0.049,
        "bilinear": 0.023,
        "bicubic": 0.024,
        "area": 0.0033,
    },
    ("latlong", "octahedral", 64): {
        "nearest": 0.037,
        "bilinear": 0.011,
        "bicubic": 0.019,
        "area": 0.0076,
    },
    ("cubemap", "latlong", 32): {
        "nearest": 0.047,
        "bilinear": 0.0041,
        "bicubic": 0.0055,
        "area": 0.0017,
    },
    ("mirror_ball", "latlong", 32): {
        "nearest": 0.035,
        "bilinear": 0.028,
        "bicubic": 0.028,
        "area": 0.030,
    },
    ("angular", "cubemap", 32): {
        "nearest": 0.028,
        "bilinear": 0.016,
        "bicubic": 0.021,
        "area": 0.017,
    },
    ("octahedral", "latlong", 32): {
        "nearest": 0.053,
        "bilinear": 0.0031,
        "bicubic": 0.0077,
        "area": 0.0034,
    },
    ("dual_paraboloid", "latlong", 32): {
        "nearest": 0.105,
        "bilinear": 0.0091,
        "bicubic": 0.013,
        "area": 0.0096,
    },
    ("latlong", "latlong", 32): {
        "nearest": 0.080,
        "bilinear": 0.0031,
        "bicubic": 0.0042,
        "area": 0.0001,
    },
}


@pytest.mark.parametrize("pair", list(SMOOTH_BOUNDS), ids=lambda p: f"{p[0]}-{p[1]}{p[2]}")
def test_accuracy_smooth(pair, render_cached):
    s, d, size = pair
    src = render_cached("smooth", s, SRC_SIZE[s], 8)
    ref = render_cached("smooth", d, size, 16)
    errs = {}
    for filt in SMOOTH_BOUNDS[pair]:
        out = envmap.convert(src, d, size=size, filter=filt)
        assert out.projection == ref.projection and out.shape == ref.shape
        assert np.all(np.isfinite(out.pixels))
        errs[filt] = metrics.rel_rmse_luminance(out, ref)
    print(f"\nsmooth {s}→{d}{size}: " + ", ".join(f"{k}={v:.5f}" for k, v in errs.items()))
    for filt, bound in SMOOTH_BOUNDS[pair].items():
        assert errs[filt] <= bound, (filt, errs[filt], bound)


# 4× downsampling of the sharp probe (sun + hard patches): aliasing dominates
# bilinear point sampling; the footprint filter must be ≥ 2× better (the issue's
# criterion).  Measured (source 4² samples per texel, reference texel averages of 16²): bilinear /
# area = 0.200 / 0.0005, 0.165 / 0.029, 0.249 / 0.046, 0.325 / 0.031 (5.5× to 420×);
# the last number of each case bounds e_area at ~1.25× its measured value.  Half the
# sizes of the first version (512 → 256 sources): the same ratios within 2×, 5× faster.
DOWN4 = [
    ("latlong", 256, "latlong", 64, 0.001),
    ("latlong", 256, "cubemap", 32, 0.037),
    ("cubemap", 128, "latlong", 32, 0.057),
    ("latlong", 256, "octahedral", 64, 0.039),
]


@pytest.mark.parametrize("case", DOWN4, ids=lambda c: f"{c[0]}{c[1]}-{c[2]}{c[3]}")
def test_area_filter_beats_bilinear_when_downsampling(case, render_cached):
    s, ss, d, ds, area_bound = case
    src = render_cached("probe", s, ss, 4)
    ref = render_cached("probe", d, ds, 16)
    e_bil = metrics.rel_rmse_luminance(envmap.convert(src, d, size=ds, filter="bilinear"), ref)
    e_area = metrics.rel_rmse_luminance(envmap.convert(src, d, size=ds, filter="area"), ref)
    print(f"\n4x down {s}{ss}→{d}{ds}: bilinear {e_bil:.4f}, area {e_area:.4f}")
    assert e_area * 2 <= e_bil
    assert e_area <= area_bound


def test_mirror_ball_error_is_at_the_rim(render_cached):
    """Away from −F (> 30°) the mirror-ball → lat-long error is small; the large
    overall figure comes from the rim, where ~10° around −F share one texel ring."""
    src = render_cached("smooth", "mirror_ball", 256, 8)
    ref = render_cached("smooth", "latlong", 32, 16)
    out = envmap.convert(src, "latlong", size=32, filter="bilinear")
    away = out.directions()[..., 2] > -np.cos(np.radians(30))
    w = out.solid_angle * away
    ya, yb = metrics.luminance(out.pixels), metrics.luminance(ref.pixels)
    e_away = np.sqrt(np.sum(w * (ya - yb) ** 2) / np.sum(w * yb**2))
    print(f"\nmirror ball→latlong away from −F: {e_away:.5f}")
    assert e_away <= 0.0036  # measured 0.0027


@pytest.mark.parametrize(
    "mid", ["cubemap", "mirror_ball", "angular", "dual_paraboloid", "octahedral", "latlong"]
)
def test_flux_round_trip(mid, render_cached):
    """lat-long → X → lat-long at default settings keeps ∫L dω: measured ≤ 1.0e-3
    (mirror ball; octahedral 9.4e-4, others ≤ 3.6e-4), bound 1.3e-3."""
    src = render_cached("probe", "latlong", 128, 8)
    # bilinear (the default until issue 16, now one option away), automatic size
    there = envmap.convert(src, mid, filter="bilinear")
    back = envmap.convert(there, "latlong", size=src.size, filter="bilinear")
    err = metrics.flux_error(back, src)
    print(f"\nflux round trip via {mid}{list(there.shape)}: {err}")
    assert np.all(err <= 1.3e-3)


def test_flux_of_a_constant_is_exact_for_full_sphere_targets():
    em = EnvMap(np.full((64, 128, 1), 2.5), "latlong")
    for name in envmap.projections.names():
        out = envmap.convert(em, name, size=32 if name != "latlong" else 64, filter="bilinear")
        valid = out.valid
        assert np.allclose(out.pixels[valid], 2.5, rtol=1e-6), name
        assert np.all(out.pixels[~valid] == 0), name  # invalid target texels are 0
        f = out.flux()[0] / (2.5 * 4 * np.pi)
        # disks lose the texels whose centre is outside the disk (docs/conventions.md §2.3)
        lost = 1 - np.sum(out.solid_angle * valid) / (4 * np.pi)
        assert abs(f - (1 - lost)) < 1e-6, name


def test_rotation_matches_rotated_render(render_cached):
    """convert(rotation=Q) holds L(Q⁻¹ d): compare with the probe rendered rotated."""
    from conftest import SMOOTH

    q = yaw_pitch_roll(30.0, 20.0, 10.0)
    src = render_cached("smooth", "latlong", 128, 8)
    out = envmap.convert(src, "cubemap", size=32, rotation=q)
    ref = oracle_render(SMOOTH, "cubemap", 32, samples_per_axis=16, rotation=q)
    e = metrics.rel_rmse_luminance(out, ref)
    unrotated = metrics.rel_rmse_luminance(envmap.convert(src, "cubemap", size=32), ref)
    print(f"\nrotated: {e:.5f} (unrotated vs rotated ref: {unrotated:.3f})")
    assert e <= 0.0083  # measured 0.00636 (1.3×)
    assert unrotated > 10 * e  # the rotation did something


def test_yaw_moves_forward_to_plus_x(render_cached):
    """Yaw +90° brings the content seen at F = +Z to +X (docs/conventions.md §1.1)."""
    src = render_cached("probe", "latlong", 128, 8)
    out = envmap.convert(src, "latlong", size=64, rotation=(90, 0, 0))
    blue = envmap.sample(out, [1.0, 0.0, 0.0])  # the +Z patch is blue (0.1, 0.1, 1)
    assert np.allclose(blue, [0.1, 0.1, 1.0], atol=1e-3)
    assert np.allclose(envmap.sample(out, [0.0, 0.0, -1.0]), [1.0, 0.1, 0.1], atol=1e-3)


def test_nearest_quarter_turn_is_an_exact_column_roll():
    rng = np.random.default_rng(1)
    px = rng.random((32, 64, 3), dtype=np.float32)
    em = EnvMap(px, "latlong")
    out = envmap.convert(em, "latlong", size=32, filter="nearest", rotation=(90, 0, 0))
    # out(d) = in(R⁻¹ d): the column at u = 0.25 (+X) shows the input's u = 0.5 (+Z)
    assert np.array_equal(out.pixels, np.roll(px, -16, axis=1))


def test_identity_conversion_is_exact_for_every_filter():
    rng = np.random.default_rng(2)
    for name in envmap.projections.names():
        p = envmap.projections.get(name)
        em = EnvMap(rng.random(p.shape(16) + (2,), dtype=np.float32), name)
        for filt in envmap.FILTERS.names():
            out = envmap.convert(em, name, size=16, filter=filt, rotation=np.eye(3))
            assert np.array_equal(out.pixels, em.pixels), (name, filt)


def test_disks_never_blend_across_the_rim():
    """Garbage outside a mirror ball's disk (a photo's background) must not leak."""
    p = envmap.projections.get("mirror_ball")
    rng = np.random.default_rng(3)
    px = rng.random((64, 64, 3), dtype=np.float32)
    valid = p.valid_mask((64, 64))
    clean = np.where(valid[..., None], px, 0.0)
    dirty = np.where(valid[..., None], px, 1e6)
    for filt in envmap.FILTERS.names():
        a = envmap.convert(EnvMap(clean, p), "latlong", size=32, filter=filt)
        b = envmap.convert(EnvMap(dirty, p), "latlong", size=32, filter=filt)
        assert np.array_equal(a.pixels, b.pixels), filt


def _linear_env(d):
    return 1.0 + 0.5 * d[..., 0:1] + 0.25 * d[..., 1:2] - 0.3 * d[..., 2:3]


@pytest.mark.parametrize("src_name", ["cubemap", "latlong", "octahedral", "dual_paraboloid"])
def test_no_jump_across_seams(src_name):
    """Bilinear lookups of a smooth (linear) environment next to a seam — cube edges,
    the lat-long seam and poles, octahedral folds, the paraboloid rim — are as accurate
    as in the interior: max error within 2 texels of the singular set ≤ 3× the
    interior max.  A wrong wrap (clamping, wrong face) gives 10–100×; the cube's
    topological-neighbour padding (GPU seamless filtering) measured 8×."""
    p = envmap.projections.get(src_name)
    src = EnvMap(_linear_env(p.texel_dirs(p.shape(32))[0]), p)
    # directions of a fine lat-long grid, offset so nothing lands on texel centres
    rng = np.random.default_rng(4)
    d = rng.normal(size=(200_000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    got = envmap.sample(src, d)[..., 0]
    err = np.abs(got - _linear_env(d)[..., 0])
    # distance to the seam in source texels
    uv = p.dir_to_uv(d)
    gh, gw = p.uv_grid_shape(src.shape)
    near = _near_seam(src_name, d, uv, gh, gw)
    print(f"\n{src_name}: interior max {err[~near].max():.2e}, seam max {err[near].max():.2e}")
    assert near.sum() > 1000
    # the paraboloid rim: an outside texel of one half reads the other half just inside
    # its rim, where part of the bilinear block is itself outside (weights renormalised
    # over valid texels → first-order there); measured 5.5× the interior max
    ratio = 6.5 if src_name == "dual_paraboloid" else 3.0
    assert err[near].max() <= ratio * err[~near].max()


def _near_seam(name, d, uv, gh, gw):
    if name == "cubemap":
        s = (uv[:, 0] * 6) % 1.0
        t = uv[:, 1]
        return (np.minimum(s, 1 - s) * gh < 2) | (np.minimum(t, 1 - t) * gh < 2)
    if name == "latlong":
        return (np.minimum(uv[:, 0], 1 - uv[:, 0]) * gw < 2) | (
            np.minimum(uv[:, 1], 1 - uv[:, 1]) * gh < 2
        )
    if name == "octahedral":
        # the outer edges (the mirrored-fold identification); the inner folds (diamond,
        # axes) are C0 kinks of the map itself, where bilinear is first-order accurate
        pq = np.abs(2 * uv - 1)
        return np.min(1 - pq, 1) * gh < 2
    # dual paraboloid: near the equator z = 0 (the rim of both disks)
    return np.abs(d[:, 2]) * gh < 2


def test_second_call_uses_cached_maps():
    from envmap.sampling import MAP_CACHE

    em = EnvMap(np.ones((32, 64, 3), np.float32), "latlong")
    envmap.convert(em, "octahedral", size=30, filter="bilinear")  # one point map
    hits = MAP_CACHE.hits
    envmap.convert(em.with_pixels(np.zeros((32, 64, 3))), "octahedral", size=30,
                   filter="bilinear")  # fmt: skip
    assert MAP_CACHE.hits == hits + 1


def test_inputs_are_not_modified_and_outputs_are_read_only():
    px = np.random.default_rng(5).random((16, 32, 4)).astype(np.float32)
    keep = px.copy()
    em = EnvMap(px, "latlong", {"colorspace": "acescg"})
    px[0, 0, 0] = 99.0  # the EnvMap copied its input
    assert em.pixels[0, 0, 0] == keep[0, 0, 0]
    out = envmap.convert(em, "cubemap", size=8)
    assert not out.pixels.flags.writeable
    with pytest.raises(ValueError):
        out.pixels[0, 0, 0, 0] = 1.0
    assert out.channels == 4 and out.colorspace == "acescg"
    assert out.meta["provenance"][-1].startswith("convert latlong")


def test_many_channels():
    """Channel counts above OpenCV's 4 are processed in groups, identically."""
    rng = np.random.default_rng(6)
    px = rng.random((16, 32, 7), dtype=np.float32)
    out7 = envmap.convert(EnvMap(px, "latlong"), "cubemap", size=8)
    for c in range(7):
        one = envmap.convert(EnvMap(px[..., c : c + 1], "latlong"), "cubemap", size=8)
        assert np.array_equal(out7.pixels[..., c], one.pixels[..., 0])


def test_auto_size_keeps_resolution():
    em = EnvMap(np.ones((256, 512, 1), np.float32), "latlong")
    # lat-long → lat-long keeps the size; → angular: centre density π²·4/N² matches the
    # equator texel (π/256)² → N = 2·256
    assert envmap.convert(em, "latlong").size == 256
    assert (
        abs(envmap.convert(em, "angular").size - 512) <= 2
    )  # "about": median over the densest texels
    assert "chosen" in envmap.convert(em, "cubemap").meta["provenance"][-1]


def test_bad_arguments():
    em = EnvMap(np.ones((8, 16, 3)), "latlong")
    with pytest.raises(envmap.UsageError, match="did you mean 'cubemap'"):
        envmap.convert(em, "cubemp")
    with pytest.raises(envmap.UsageError, match="filter"):
        envmap.convert(em, "cubemap", filter="lanczos9")
    with pytest.raises(envmap.UsageError):
        envmap.convert(em, "cubemap", size=0)
    with pytest.raises(envmap.UsageError):
        envmap.convert(em, "octahedral", size=15)  # octahedral needs an even size
    with pytest.raises(envmap.UsageError, match="orthonormal"):
        envmap.convert(em, "cubemap", size=4, rotation=np.diag([1.0, 1.0, -1.0]))


def test_area_filter_is_bilinear_when_no_texel_covers_more_than_one_source_texel():
    """Upsampling: each target texel is smaller than the source texels it reads, so the
    footprint filter reduces exactly to its centre sample."""
    rng = np.random.default_rng(7)
    # a mirror ball has uniform texel solid angles (16/N²), larger here than every
    # target texel; a lat-long source would not do: its pole rows are tiny texels
    em = EnvMap(rng.random((32, 32, 3), dtype=np.float32), "mirror_ball")
    for to, size in (("cubemap", 64), ("latlong", 128), ("octahedral", 128)):
        a = envmap.convert(em, to, size=size, filter="area")
        b = envmap.convert(em, to, size=size, filter="bilinear")
        assert np.array_equal(a.pixels, b.pixels), to
    ll = EnvMap(rng.random((32, 64, 3), dtype=np.float32), "latlong")
    a = envmap.convert(ll, "latlong", size=128, filter="area")
    assert np.array_equal(a.pixels, envmap.convert(ll, "latlong", size=128).pixels)


def test_filter_flags_are_opencvs():
    """filters.py spells OpenCV's interpolation flags as ints so ``import envmap`` does not
    load cv2; they must equal OpenCV's own values (exact: they are enum constants)."""
    import subprocess
    import sys

    import cv2

    from envmap.sampling import filters

    assert filters.INTER_NEAREST == cv2.INTER_NEAREST
    assert filters.INTER_LINEAR == cv2.INTER_LINEAR
    assert filters.INTER_CUBIC == cv2.INTER_CUBIC
    code = "import sys, envmap; print('cv2' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
