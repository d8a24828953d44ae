"""Remap maps built on a quarter (lat-long, disks) or half (cube) of the target grid
and mirrored to the rest (issue 18, first-call conversion): against the same maps
computed texel by texel, and against the directions of the target texels."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from projection_helpers import random_dirs

from envmap import projections
from envmap.sampling import filters
from envmap.sampling.atlas import build_atlas, remap
from envmap.sampling.maps import _mirror_plan, directions_to_atlas_xy, point_maps

NAMES = ["latlong", "cubemap", "mirror_ball", "angular", "octahedral", "dual_paraboloid"]
# odd sizes put a texel row / column on the mirror plane (it maps to itself); the
# octahedral map needs even sizes (no texel on its mirror planes)
SIZES = {"latlong": (32, 31), "cubemap": (24, 13), "mirror_ball": (64, 47), "angular": (64, 47),
         "octahedral": (64, 46), "dual_paraboloid": (32, 13)}  # fmt: skip
BILINEAR = filters.get("bilinear")


def _cases():
    for s, d in itertools.product(NAMES, NAMES):
        for ss, ds in zip(SIZES[s], SIZES[d], strict=True):
            yield s, ss, d, ds


def _maps(s, ss, d, ds):
    src, dst = projections.get(s), projections.get(d)
    src_shape, dst_shape = src.shape(ss), dst.shape(ds)
    mirrored = point_maps(src, src_shape, dst, dst_shape, None, BILINEAR)
    direct = directions_to_atlas_xy(src, src_shape, None, None, 2, dst, dst_shape)
    if dst.has_invalid_texels:
        direct[~dst.valid_mask(dst_shape).ravel()] = -10.0
    return src, src_shape, dst, dst_shape, mirrored, direct.reshape(mirrored.shape)


@pytest.mark.parametrize(("s", "ss", "d", "ds"), list(_cases()))
def test_mirrored_maps_match_direct(s, ss, d, ds):
    src, src_shape, dst, dst_shape, mirrored, direct = _maps(s, ss, d, ds)
    col, row, _ = _mirror_plan(src, dst, dst_shape)
    assert col is not None or row is not None  # every pair here is mirrored
    # both maps read a noise image: coordinates that differ by float rounding read
    # values within ~1e-3 (the noise changes by ≤ 1 per texel; lat-long poles amplify
    # the rounding to ~2e-3 texel); a wrong face, sign or offset reads other texels
    rng = np.random.default_rng(0)
    pix = rng.random(src_shape + (1,), dtype=np.float32)
    atlas = build_atlas(pix, src, 2)
    a = remap(atlas, mirrored, 1)
    b = remap(atlas, direct, 1)
    assert np.abs(a - b).max() < 5e-3
    # invalid target texels read 0 in both
    if dst.has_invalid_texels:
        bad = ~dst.valid_mask(dst_shape).reshape(a.shape[:2])
        assert not a[bad].any()


@pytest.mark.parametrize(("s", "ss", "d", "ds"), list(_cases())[::2])
def test_mirrored_maps_sample_directions(s, ss, d, ds):
    """Independent of the direct maps: a source holding its own texel directions,
    read through the mirrored maps, gives the target's texel directions."""
    src, src_shape, dst, dst_shape, mirrored, _ = _maps(s, ss, d, ds)
    dirs, _ = src.uv_to_dir(src.texel_uv(src_shape))
    atlas = build_atlas(dirs.astype(np.float32), src, 2)
    got = remap(atlas, mirrored, 1).reshape(dst_shape + (3,)).astype(np.float64)
    want, valid = dst.uv_to_dir(dst.texel_uv(dst_shape))
    valid = valid & dst.valid_mask(dst_shape)
    if src.has_invalid_texels:  # a disk's texels grow without bound towards its rim
        valid &= want[..., 2] > -0.5
    err = np.linalg.norm(got - want, axis=-1)[valid]
    # bilinear interpolation of a unit-vector field: chord error ≲ h²/8 per texel of
    # angle h (h ≤ 0.2 rad: the lat-long's 32 rows, the disks up to 120° from F:
    # ≤ 5e-3), measured ≤ 2.9e-3 over these pairs; 1e-2 leaves 3× margin, and a
    # mirror error (wrong face, sign or block) is O(0.1–1)
    # Octahedral and dual paraboloid sources have creases in their direction fields
    # (the fold |p| + |q| = 1 and the axes; the rim seam between the halves, read
    # through the atlas's interpolated taps), where bilinear interpolation errs to
    # first order: ≈ h/4 for texels of h ≈ 0.05–0.1 rad, measured ≤ 1.8e-2 (octahedral
    # 64²) and ≤ 2.2e-2 (dual paraboloid 32 × 64); 3e-2 is still far below a mirror error
    tol = 3e-2 if s in ("octahedral", "dual_paraboloid") else 1e-2
    assert err.max() < tol


@pytest.mark.parametrize("name", NAMES)
def test_texel_mirrors_are_direction_mirrors(name):
    """Every mirror a target declares (whole rows reversed, each block of p columns
    reversed — the dual paraboloid's halves —, or rows mapped) takes each texel's
    direction to the direction with that component negated, against uv_to_dir."""
    proj = projections.get(name)
    for size in SIZES[name]:
        shape = proj.shape(size)
        want, _ = proj.uv_to_dir(proj.texel_uv(shape))
        want = want.reshape(-1, want.shape[-1] if proj.image_ndim == 2 else 3)
        h, w = (shape[0] * shape[1], shape[2]) if proj.image_ndim == 3 else shape
        d = want.reshape(h, w, 3)
        for k, (rows, rev) in proj.texel_mirrors(shape).items():
            p = w if rev is True else (int(rev) if rev else None)
            c = np.arange(w)
            cols = c if p is None else (c // p) * p + p - 1 - c % p
            r = np.arange(h) if rows is None else rows
            img = d[r][:, cols]
            flip = d.copy()
            flip[..., k] *= -1
            # float64 texel centres mirror to ~1e-16 (u = (i + ½)/w rounds); a wrong
            # column, row or component is off by O(1/size) or more
            assert np.abs(img - flip).max() < 1e-9, (name, size, k)


@pytest.mark.parametrize("name", NAMES)
def test_texel_dirs_block_column_ranges(name):
    """Directions of columns col0 … ncols − 1 of whole rows (the valid-column spans of
    mirrored map building) are those columns of the whole rows, bit for bit."""
    proj = projections.get(name)
    shape = proj.shape(SIZES[name][0])
    h, w = (shape[0] * shape[1], shape[2]) if proj.image_ndim == 3 else shape
    full = proj.texel_dirs_block(shape, 0, h * w, np.float32).reshape(h, w, 3)
    for r0, r1, c0, c1 in [(0, h, 0, w), (1, 4, 3, w - 2), (0, 2, w // 2, w // 2 + 1)]:
        got = proj.texel_dirs_block(shape, r0 * w, r1 * w, np.float32, ncols=c1, col0=c0)
        assert np.array_equal(got.reshape(r1 - r0, c1 - c0, 3), full[r0:r1, c0:c1])


def test_cube_pair_mirrors_are_the_face_rule():
    """The cube's mirror of float32 coordinate pairs (one table lookup per pair)
    against the face-by-face rule of the general path (float64 pairs: the same
    differences, exact there), bit for bit, outside pairs (−10) included; and against
    the atlas coordinates of the mirrored directions to float rounding."""
    cube = projections.get("cubemap")
    d = random_dirs(4000, seed=8)
    for n, pad in ((512, 1), (13, 2)):
        shape = cube.shape(n)
        xy = cube.dir_to_atlas_xy(d, shape, pad).astype(np.float32)
        xy[::7] = -10.0
        for axis in (0, 1):
            fast = xy.copy()
            cube.mirror_atlas_xy(fast, shape, pad, axis)
            slow = xy.astype(np.float64)
            cube.mirror_atlas_xy(slow, shape, pad, axis)
            assert np.array_equal(fast, slow.astype(np.float32)), (n, axis)
            flip = d.copy()
            flip[:, axis] *= -1
            want = cube.dir_to_atlas_xy(flip, shape, pad)
            ok = xy[:, 0] > -5
            assert (fast[~ok] == -10).all()
            assert np.abs(fast[ok] - want[ok]).max() < 1e-3  # float32 rounding of ~1500


@pytest.mark.parametrize(
    ("s", "d"),
    [("latlong", "octahedral"), ("angular", "octahedral"), ("octahedral", "mirror_ball"),
     ("octahedral", "dual_paraboloid"), ("cubemap", "octahedral")],
)  # fmt: skip
def test_flipped_row_directions_are_exact(s, d):
    """Where the source cannot flip the target's rows in its coordinates, the flipped
    rows' directions are the domain rows' with one component negated (targets with
    integer texel-centre grids): their coordinates — the domain columns, before any
    column mirror — are those computed texel by texel, bit for bit."""
    src, dst = projections.get(s), projections.get(d)
    for ss, ds in zip(SIZES[s], SIZES[d], strict=True):
        src_shape, dst_shape = src.shape(ss), dst.shape(ds)
        col, row, _ = _mirror_plan(src, dst, dst_shape)
        assert row is None and dst.texel_dirs_mirror_exact  # (the case under test)
        got = point_maps(src, src_shape, dst, dst_shape, None, BILINEAR)
        want = directions_to_atlas_xy(src, src_shape, None, None, BILINEAR.pad, dst, dst_shape)
        if dst.has_invalid_texels:
            want[~dst.valid_mask(dst_shape).ravel()] = -10.0
        want = want.reshape(got.shape)
        h, w = got.shape[:2]
        p = w if col is None else col[2]
        for a in range(0, w, p):
            cols = slice(a, a + (p + 1) // 2)
            assert np.array_equal(got[h // 2 :, cols], want[h // 2 :, cols]), (ss, ds)


def test_dual_paraboloid_atlas_x_mirror():
    """The dual paraboloid's atlas x mirror (each half reflected about its centre)
    against the coordinates of the mirrored directions, both halves, to float32
    rounding; outside pairs (−10) stay outside."""
    dp = projections.get("dual_paraboloid")
    d = random_dirs(5000, seed=11)
    for n, pad in ((1024, 1), (13, 2)):
        shape = dp.shape(n)
        xy = dp.dir_to_atlas_xy(d.astype(np.float32), shape, pad, trusted=True)
        xy[::9] = -10.0
        got = xy.copy()
        dp.mirror_atlas_xy(got, shape, pad, 0)
        flip = d * np.array([-1.0, 1.0, 1.0])
        want = dp.dir_to_atlas_xy(flip.astype(np.float32), shape, pad, trusted=True)
        ok = xy[:, 0] > -5
        assert (got[~ok] == -10).all()
        # float32 coordinates up to ~2n: measured ≤ 1 ulp (1.2e-4 at n = 1024); a wrong
        # half or reflection centre is off by whole texels
        assert np.abs(got[ok] - want[ok]).max() <= 4 * np.spacing(np.float32(2 * n + 2 * pad))


@pytest.mark.parametrize(("s", "d"), [("mirror_ball", "angular"), ("angular", "mirror_ball")])
def test_disk_quarter_transpose_is_exact(s, d):
    """Disk → disk: the quarter's texels above its diagonal are those below it with
    the coordinates swapped (the transpose maps (x, y, z) to (−y, −x, z)); the whole
    quarter equals the maps computed texel by texel, bit for bit."""
    src, dst = projections.get(s), projections.get(d)
    for size in (64, 47, 256):
        src_shape, dst_shape = src.shape(size), dst.shape(size + 3)
        got = point_maps(src, src_shape, dst, dst_shape, None, BILINEAR)
        want = directions_to_atlas_xy(src, src_shape, None, None, BILINEAR.pad, dst, dst_shape)
        want[~dst.valid_mask(dst_shape).ravel()] = -10.0
        m = (dst_shape[0] + 1) // 2
        assert np.array_equal(got[:m, :m], want.reshape(got.shape)[:m, :m]), size
