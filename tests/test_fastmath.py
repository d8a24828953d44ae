"""The float32 fast paths of map building (issue 18, first-call conversion) against
float64 numpy: the vectorised atan2, the separable disk texel directions, the disk
valid masks built without the uv table, and lat-long atlas coordinates."""

from __future__ import annotations

import numpy as np
import pytest

from envmap import projections
from envmap.projections.fastmath import atan2_f32


def _angle_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a − b| modulo 2π, in (−π, π]."""
    return np.abs((a - b + np.pi) % (2 * np.pi) - np.pi)


def test_atan2_f32_matches_float64():
    rng = np.random.default_rng(5)
    n = 200_000
    x = rng.standard_normal(n).astype(np.float32)
    y = rng.standard_normal(n).astype(np.float32)
    # axes, signed zeros, tiny and unequal magnitudes
    x[:10] = [0, 0, 1, -1, 1e-30, -1e-30, 1e-3, 3, -0.0, 1e20]
    y[:10] = [1, -1, 0, 0, 0, 1e-30, 1e3, -1e-6, -1, 1e-20]
    got = atan2_f32(y, x).astype(np.float64)
    ref = np.arctan2(y.astype(np.float64), x.astype(np.float64))
    err = _angle_diff(got, ref)
    # measured 3.2e-7 rad, for angles near 2π (half a float32 ulp there is 2.4e-7;
    # numpy's float32 arctan2, in (−π, π], 2.4e-7); 4e-7 leaves 25 % margin and is
    # 400× below the 1.7e-4 of cv2.phase alone
    assert err.max() < 4e-7
    # the range is [0, 2π) up to the correction (< 2e-4 rad)
    assert got.min() > -2e-4 and got.max() < 2 * np.pi + 2e-4
    assert atan2_f32(np.zeros(3, np.float32), np.zeros(3, np.float32)).tolist() == [0, 0, 0]
    assert atan2_f32(y[:6].reshape(2, 3), x[:6].reshape(2, 3)).shape == (2, 3)


@pytest.mark.parametrize("name", ["mirror_ball", "angular"])
@pytest.mark.parametrize("n", [7, 64, 1000])
def test_disk_texel_dirs_block_float32(name, n):
    proj = projections.get(name)
    shape = (n, n)
    ref, valid = proj.uv_to_dir(proj.texel_uv(shape))  # float64 (the generic rows)
    lo, hi = n * (n // 3), n * n  # whole rows, not starting at row 0
    got = proj.texel_dirs_block(shape, lo, hi, np.float32)
    assert got.dtype == np.float32 and got.shape == (hi - lo, 3)
    r = ref.reshape(-1, 3)[lo:hi]
    g = got.astype(np.float64)
    cos = np.sum(g * r, axis=-1) / np.linalg.norm(g, axis=-1)
    ang = np.arccos(np.clip(cos, -1, 1))[valid.reshape(-1)[lo:hi]]
    # measured ≤ 6.7e-8 (mirror ball) / 1.5e-7 rad (angular, sin/cos in float32) at
    # n ≤ 4096, against 5e-8 for rounding the float64 directions to float32
    assert ang.max() < 3e-7
    assert np.abs(np.linalg.norm(g, axis=-1) - 1).max() < 5e-7  # unit to rounding


@pytest.mark.parametrize("name", ["mirror_ball", "angular"])
def test_disk_valid_mask_is_uv_to_dir_mask(name):
    for n in (5, 6, 255, 256):
        proj = projections.get(name)
        _, valid = proj.uv_to_dir(proj.texel_uv((n, n)))
        assert np.array_equal(proj.valid_mask((n, n)), valid)  # bit for bit


def _runs_cases():
    from envmap.projections.disk import MirrorBall

    for name in ("mirror_ball", "angular", "dual_paraboloid"):
        yield projections.get(name)
    for r in (0.9, 0.37, 1e-3):  # captured balls: rows with no valid texel at all
        yield MirrorBall(r_max=r)


@pytest.mark.parametrize("proj", list(_runs_cases()), ids=str)
def test_valid_runs_are_the_uv_to_dir_mask(proj):
    """The rows' valid runs (found by bisection, no full grid) and the mask built from
    them against uv_to_dir's mask on the full texel-centre table, bit for bit: every
    size to 70 (odd and even, a texel on the axes or not) and a few large ones whose
    rim rows end one texel either side of the real-number boundary."""
    from envmap.projections.base import runs_mask

    for n in [*range(1, 71), 255, 256, 1000, 1023]:
        shape = proj.shape(n)
        _, want = proj.uv_to_dir(proj.texel_uv(shape))
        starts, stops = proj.valid_runs(shape)
        assert np.array_equal(runs_mask(starts, stops, shape[-1]), want), n
        assert np.array_equal(proj.valid_mask(shape), want), n
        assert (starts <= stops).all()  # (disjoint runs: a texel counted once)
        assert (stops - starts).sum() == want.sum()
    # the wide-image branch of runs_mask (columns ≥ 2¹⁵) against its uint16 branch
    s, e = proj.valid_runs(proj.shape(64))
    m = runs_mask(s + 2**15, e + 2**15, 200, col0=2**15 - 20)
    assert np.array_equal(m, runs_mask(s, e, 200, col0=-20))


@pytest.mark.parametrize("name", ["latlong", "mirror_ball", "angular"])
def test_float32_atlas_xy(name):
    """The float32 hot path (vectorised atan2; the mirror ball without trigonometry)
    against the float64 dir_to_uv → uv_to_atlas_xy path."""
    proj = projections.get(name)
    shape, pad = proj.shape(512), 2
    w = shape[-1]
    rng = np.random.default_rng(2)
    d = rng.standard_normal((50_000, 3))
    # poles and the u = 0 seam of the lat-long; the disks' centre, rim and near-rim
    d[:6] = [[0, 1, 0], [0, -1, 0], [0, 0, -1], [1e-9, 0, -1], [0, 0, 1], [1e-4, 0, -1]]
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    ref = proj.uv_to_atlas_xy(proj.dir_to_uv(d), shape, pad)
    got = proj.dir_to_atlas_xy(d.astype(np.float32), shape, pad, trusted=True)
    dx = np.abs(got[:, 0] - ref[:, 0])
    if name == "latlong":  # u is periodic: pad columns read the same texels
        dx = np.minimum(dx, np.abs(dx - w))
    # float32 coordinates near 1024 have an ulp of 1.2e-4 texel; measured 1.5e-4
    # (lat-long), 1.2e-4 / 1.1e-4 (disks), float32 rounding of the directions included
    assert dx.max() < 3e-4
    assert np.abs(got[:, 1] - ref[:, 1]).max() < 3e-4
    if name == "latlong":
        assert got[0, 0] == ref[0, 0] and got[1, 0] == ref[1, 0]  # poles: u = 0.5
        # never more than the atan2 correction past the image columns (into the padding)
        assert got[:, 0].min() > pad - 0.5 - 0.1 and got[:, 0].max() < w + pad - 0.5 + 0.1


@pytest.mark.parametrize(("name", "size"), [("latlong", 33), ("cubemap", 17)])
@pytest.mark.parametrize("offset", [(0.0, 0.0), (-0.375, 0.125), (0.25, -0.25)])
def test_subtexel_samples_separable(name, size, offset):
    """The separable supersample points of the ``area`` filter against float64
    ``uv_to_dir`` / ``uv_density`` at the offset texel centres (written out here)."""
    proj = projections.get(name)
    shape = proj.shape(size)
    d, valid, dens = proj.subtexel_samples(shape, offset)
    gh, gw = proj.uv_grid_shape(shape)
    u = (np.arange(gw) + 0.5 + offset[0]) / gw
    v = (np.arange(gh) + 0.5 + offset[1]) / gh
    uv = np.stack(np.meshgrid(u, v), -1)
    if name == "cubemap":  # hstrip columns → faces (6, n, n)
        uv = uv.reshape(gh, 6, size, 2).transpose(1, 0, 2, 3)
    want, want_valid = proj.uv_to_dir(uv)
    assert d.dtype == np.float32 and d.shape == shape + (3,)
    assert np.array_equal(valid, want_valid)
    # float32 rounding of unit vectors: ≤ 1 ulp of 1 per component, 2 for products
    assert np.abs(d - want).max() < 2.5e-7
    rel = np.abs(dens / proj.uv_density(uv) - 1.0)
    assert rel.max() < 5e-7  # density rounded once (float32: 6e-8 relative per op)


def test_latlong_uv_f32_matches_float64():
    """Float32 lat-long ``uv`` (atan2_f32, the area filter's plan) against float64
    ``arctan2`` written out here; poles and the −Z seam included."""
    rng = np.random.default_rng(7)
    d = rng.standard_normal((100_000, 3))
    d[:6] = [[0, 1, 0], [0, -1, 0], [0, 0, -1], [1e-9, 0, -1], [-1e-9, 0, -1], [0, 0, 1]]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    got = projections.get("latlong")._dir_to_uv(d.astype(np.float32)).astype(np.float64)
    x, y, z = d.T
    rho = np.hypot(x, z)
    u = np.where(rho == 0, 0.5, (0.5 - np.arctan2(x, z) / (2 * np.pi)) % 1.0)
    v = np.arctan2(rho, y) / np.pi
    du = np.abs(got[:, 0] - u)
    du = np.minimum(du, 1.0 - du)  # u = 0 and u = 1 are the same seam
    # atan2_f32 is within 4e-7 rad (6.4e-8 in u) plus float32 rounding of the inputs
    # and of u, v (≤ 6e-8 each): measured 1.2e-7; 3e-7 leaves 2.5× margin
    assert du.max() < 3e-7
    assert np.abs(got[:, 1] - v).max() < 3e-7
    assert got.min() >= 0.0 and got.max() <= 1.0


@pytest.mark.parametrize("n", [7, 16, 33])
def test_mirrored_disk_quadrature(n):
    """The quadrant-and-mirror texel integration of a radial density (the angular
    map's solid angles) against the full integration and the closed total 4π."""
    from envmap.projections.diskmath import integrate_over_disk_texels

    def dens(a, b):
        return np.pi**2 * np.sinc(np.sqrt(a * a + b * b))  # the angular map's dω/(da db)

    full = integrate_over_disk_texels(n, dens)
    quad = integrate_over_disk_texels(n, dens, mirrored=True)
    # float64 rounding of sums taken in another order: measured ≤ 5.5e-15 relative
    assert np.abs(quad - full).max() <= 1e-13 * full.max()
    assert abs(quad.sum() - 4 * np.pi) < 1e-9  # the quadrature's own budget is 1e-5/texel
    # radial: one triangle of the quadrant, transposed onto the other (the rim texels'
    # chords then run the other way: their quadrature, not only the rounding, differs;
    # measured ≤ 5.5e-15 of the largest texel at n = 7 … 64, 2.9e-14 at 130)
    rad = integrate_over_disk_texels(n, dens, mirrored=True, radial=True)
    assert np.array_equal(rad, rad.T)
    assert np.abs(rad - full).max() <= 1e-13 * full.max()


@pytest.mark.parametrize("name", ["mirror_ball", "angular"])
@pytest.mark.parametrize("offset", [(0.0, 0.0), (-0.375, 0.125), (1 / 3, -1 / 3)])
def test_disk_subtexel_samples_bit_identical(name, offset):
    """The separable disk supersamples repeat the float32 operations of ``uv_to_dir``
    and ``uv_density`` on the full uv table (the base class's evaluation)."""
    from envmap.projections.base import Projection

    proj = projections.get(name)
    for n in (17, 64):
        got = proj.subtexel_samples((n, n), offset)
        want = Projection.subtexel_samples(proj, (n, n), offset)
        for g, w in zip(got, want, strict=True):
            assert g.dtype == w.dtype and np.array_equal(g, w)
    # and the points are the offset texel centres (float64, written out here)
    n = 33
    d, valid, _ = proj.subtexel_samples((n, n), offset)
    c = (np.arange(n) + 0.5) / n
    uv = np.stack(np.meshgrid(c + offset[0] / n, c + offset[1] / n), -1)
    ref, ref_valid = proj.uv_to_dir(uv)
    # away from the rim (the −Z singularity, where any uv rounding is amplified without
    # bound): float32 uv (6e-8) times the mirror ball's dθ/dr = 2/sqrt(1 − r²) ≤ 20
    # gives ≤ 1.2e-6 per component; 5e-6 leaves 4× margin
    ok = valid & ref_valid & (ref[..., 2] > -0.98)
    assert np.abs(d - ref)[ok].max() < 5e-6


def test_cube_uv_f32_is_the_general_path():
    """The cube's float32 ``_dir_to_uv`` (no gathers, no einsum; the ``area`` plan's
    hot path for cube sources) gives the general path's bits, face ties and the ulp
    steps at s ≈ 1 included; and its uv map back to the directions (float64 ground
    truth: the face's OpenGL table), within float32 rounding."""
    from envmap.projections.cubemap import CubeMap

    rng = np.random.default_rng(8)
    d = rng.standard_normal((100_000, 3))
    ties = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1], [1, 1, 0],
            [1, -1, 1], [-1, -1, -1], [0, -0.0, 1], [-0.0, 1, 0], [1, 1, 1],
            [-1, 1, -1]]  # fmt: skip
    a = rng.uniform(-1, 1, 20_000)
    edges = [np.stack([np.full_like(a, 1 - e), a, np.full_like(a, sz)], -1)
             for e in (1e-7, 3e-8) for sz in (1.0, -1.0)]  # fmt: skip
    d = np.concatenate([d, np.array(ties, float), *edges])
    d = (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
    got = CubeMap._uv_f32(d)
    assert np.array_equal(got, CubeMap._uv_general(d))
    assert np.array_equal(CubeMap._uv_f32(d[:3000].reshape(-1, 2, 3)), got[:3000].reshape(-1, 2, 2))
    back, valid = CubeMap().uv_to_dir(got)  # read as float32 uv, as the plan reads it
    assert valid.all()
    err = np.abs(back.astype(np.float64) - d).max()
    assert err < 2e-6, err  # measured 8.8e-7 (float32 uv: 6·u spans six faces); 2× margin


@pytest.mark.parametrize("offset", [(0.0, 0.0), (-0.375, 0.125), (1 / 3, -1 / 3)])
def test_octahedral_subtexel_samples_bit_identical(offset):
    """The octahedral map's separable supersamples (the ``area`` plan of an octahedral
    target) repeat the float32 operations of ``uv_to_dir`` and ``uv_density`` on the
    uv table (the base class's evaluation), and are the offset texel centres (float64
    directions written out here) to float32 rounding."""
    from envmap.projections.base import Projection

    proj = projections.get("octahedral")
    for n in (16, 64):
        got = proj.subtexel_samples((n, n), offset)
        want = Projection.subtexel_samples(proj, (n, n), offset)
        for g, w in zip(got, want, strict=True):
            assert g.dtype == w.dtype and np.array_equal(g, w)
    n = 32
    d, valid, _ = proj.subtexel_samples((n, n), offset)
    c = (np.arange(n) + 0.5) / n
    p, q = np.meshgrid(2 * (c + offset[0] / n) - 1, 2 * (c + offset[1] / n) - 1)
    h = 1 - np.abs(p) - np.abs(q)  # the octahedron point, folded below the equator
    px = np.where(h < 0, (1 - np.abs(q)) * np.where(p >= 0, 1, -1), p)
    pz = np.where(h < 0, (1 - np.abs(p)) * np.where(q >= 0, 1, -1), q)
    ref = np.stack([px, h, pz], -1)
    ref /= np.linalg.norm(ref, axis=-1, keepdims=True)
    assert valid.all()
    err = np.abs(d - ref).max()
    assert err < 5e-7, err  # float32 uv and arithmetic: measured 1.7e-7; 3× margin


@pytest.mark.parametrize("offset", [(0.0, 0.0), (-0.375, 0.125), (1 / 3, -1 / 3)])
def test_paraboloid_subtexel_samples_bit_identical(offset):
    """The dual paraboloid's separable supersamples repeat the float32 operations of
    ``uv_to_dir`` and ``uv_density`` on the uv table (the base class's evaluation), and
    are the offset texel centres (float64 ``uv_to_dir``) to float32 rounding."""
    from envmap.projections.base import Projection

    proj = projections.get("dual_paraboloid")
    for n in (7, 32):
        got = proj.subtexel_samples((n, 2 * n), offset)
        want = Projection.subtexel_samples(proj, (n, 2 * n), offset)
        for g, w in zip(got, want, strict=True):
            assert g.dtype == w.dtype and g.shape == w.shape and np.array_equal(g, w)
    n = 32
    d, valid, _ = proj.subtexel_samples((n, 2 * n), offset)
    u = (np.arange(2 * n) + 0.5 + offset[0]) / (2 * n)
    v = (np.arange(n) + 0.5 + offset[1]) / n
    ref, ref_valid = proj.uv_to_dir(np.stack(np.meshgrid(u, v), -1))
    assert np.array_equal(valid, ref_valid)
    err = np.abs(d - ref)[valid].max()
    assert err < 5e-7, err  # float32 uv and arithmetic: measured 1.8e-7; 2.5× margin


@pytest.mark.parametrize("pad", [1, 2, 4])
def test_paraboloid_fixup_texels_are_the_full_grid_rule(pad):
    """The dual paraboloid's atlas fix-ups found per row near the rims (O(perimeter))
    are the texels the full-grid rule picks — outside their half's disk, within
    pad + 1 texels beyond a rim — in the same row-major order."""
    proj = projections.get("dual_paraboloid")
    for n in (1, 2, 3, 8, 33, 128):
        got = proj._fixup_texels((n, 2 * n), pad)
        want = proj._fixup_texels_grid((n, 2 * n), pad)
        assert all(np.array_equal(g, w) for g, w in zip(got, want, strict=True)), n
    # and the rule itself, written out for one size: distance to the nearer centre
    n = 16
    ii, jj = proj._fixup_texels((n, 2 * n), pad)
    c = (n - 1) / 2
    d = np.minimum(np.hypot(ii - c, jj - c), np.hypot(ii - n - c, jj - c))
    assert d.max() <= n / 2 + pad + 1 and d.min() >= n / 2 - 1  # (the rim's band)


def test_angular_valid_mask_without_sqrt():
    """The angular map's ``sqrt(a² + b²) ≤ 1`` decided as ``a² + b² ≤ nextafter(1)``:
    the same answers (a correctly rounded square root is ≤ 1 exactly up to the next
    float after 1), at and around 1 in both float types, and the same texel masks."""
    for dt in (np.float32, np.float64):
        x = [dt(1)]
        up = dn = dt(1)
        for _ in range(6):
            up, dn = np.nextafter(up, dt(2)), np.nextafter(dn, dt(0))
            x += [up, dn]
        x = np.array(x + [np.nan, np.inf, 0.0], dtype=dt)
        x = np.concatenate([x, np.random.default_rng(9).uniform(0, 2, 50_000).astype(dt)])
        a, b = np.sqrt(x), np.zeros_like(x)  # a² rounds back to about x
        want = np.sqrt(a * a + b * b) <= 1.0
        assert np.array_equal(projections.get("angular")._valid_ab(a, b), want)
    proj = projections.get("angular")
    for n in (1, 2, 7, 64, 255):
        c = (np.arange(n) + 0.5) / n
        aa, bb = np.meshgrid(2 * c - 1, 1 - 2 * c)
        assert np.array_equal(proj.valid_mask((n, n)), np.sqrt(aa * aa + bb * bb) <= 1.0)


@pytest.mark.parametrize("rmax", [1.0, 0.9])
def test_nearest_disk_texel_is_the_brute_force_nearest(rmax):
    """The nearest valid disk texel of the texels around the rim (the disks' atlas
    fix-ups; integer positions take the row-by-row search) and of the same positions
    as floats (the 5 × 5 tests) against a search over every valid texel: the nearest,
    the first in row-major order among equally near ones."""
    from envmap.projections.diskmath import nearest_disk_texel

    for n in [*range(2, 41), 64, 101]:
        a = 2.0 * (np.arange(n) + 0.5) / n - 1.0
        vr, vc = np.nonzero(a[:, None] ** 2 + a[None, :] ** 2 <= rmax * rmax)  # row-major
        c = (n - 1) / 2
        ii, jj = (g.ravel() for g in np.meshgrid(np.arange(-4, n + 4), np.arange(-4, n + 4)))
        r = np.hypot(ii - c, jj - c)
        keep = (r >= rmax * n / 2 - 1.5) & (r <= rmax * n / 2 + 4)
        ii, jj = ii[keep], jj[keep]
        k = np.argmin((ii[:, None] - vc) ** 2 + (jj[:, None] - vr) ** 2, axis=1)  # first min
        for pts in ((ii, jj), (ii.astype(np.float64), jj.astype(np.float64))):
            bi, bj = nearest_disk_texel(*pts, n, rmax)
            assert np.array_equal(bi, vc[k]) and np.array_equal(bj, vr[k]), n
    for empty in (np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros((0, 2))):
        bi, bj = nearest_disk_texel(empty, empty, 16, rmax)  # (no points: no texels)
        assert bi.shape == bj.shape == empty.shape and bi.dtype == bj.dtype == np.int64


def test_cube_fused_atlas_xy_is_the_face_path():
    """The cube's fused float32 atlas coordinates (convert's hot path) against the
    face selection and face coordinates they fuse (dir_to_face_st_fast, then the face
    blocks' offsets), bit for bit — ties between components (edges, corners) and
    signed zeros included — and against the float64 uv path to float32 rounding."""
    from envmap.projections.cubemap import dir_to_face_st_fast

    proj = projections.get("cubemap")
    rng = np.random.default_rng(4)
    d = rng.standard_normal((20_000, 3))
    e = np.array([[1, 1, 1], [1, 1, 0], [1, 0, 1], [0, 1, 1], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    signs = np.array([[sx, sy, sz] for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)])
    d = np.concatenate([d, (e[:, None] * signs[None]).reshape(-1, 3)])
    d = (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
    d = np.concatenate([d, np.float32([[-0.0, -0.0, 1], [0, -0.0, -1], [-0.0, 1, 0]])])
    for n, pad in ((512, 1), (37, 2), (8, 4)):
        shape = proj.shape(n)
        want = proj._face_xy(*dir_to_face_st_fast(d), shape, pad)
        got = proj.dir_to_atlas_xy(d, shape, pad, trusted=True)
        assert np.array_equal(got.view(np.uint32), want.view(np.uint32)), n
        ref = proj.uv_to_atlas_xy(proj.dir_to_uv(d.astype(np.float64)), shape, pad)
        # float32 arithmetic against float64: measured ≤ 6.1e-8 × the atlas width
        # (≈ 1 ulp of the coordinates), bound 2e-7 (3×); a wrong face or offset is
        # off by whole texels
        assert np.abs(got - ref).max() < 2e-7 * 3 * (n + 2 * pad), n
