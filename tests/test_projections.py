"""Contract tests for every registered projection (docs/conventions.md §0–§2).

Everything is parametrised over ``envmap.projections.names()``, so a newly registered
projection is tested automatically; the per-projection tables below (labelled axes,
singular points, disk layout, float32 conditioning) MUST have an entry for every
registered name (``test_every_projection_has_table_entries``).

Singular-set probes and the wrap rule (seams, padded atlases) are tested in
``test_projection_singular.py``.

Angles between unit vectors are always ``atan2(|a × b|, a · b)`` (docs/conventions.md §0).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from projection_helpers import allowed_shapes, angle, random_dirs, unit

from envmap import projections
from envmap.errors import UsageError

NAMES = projections.names()
FOUR_PI = 4.0 * np.pi
S2 = np.sqrt(0.5)


# -- helpers ---------------------------------------------------------------------------------------
def texel_boxes(proj, shape):
    """Texel-centre uv ``shape + (2,)`` and the half texel size ``(du, dv)`` in uv."""
    rows, cols = proj.uv_grid_shape(shape)
    return proj.texel_uv(shape), np.array([0.5 / cols, 0.5 / rows])


def gauss_legendre(n: int):
    x, w = np.polynomial.legendre.leggauss(n)
    return x / 2.0, w / 2.0  # on [−1/2, 1/2]


def integrate_density(proj, uv, half, nodes, weights):
    """∫ uv_density over boxes ``uv ± half`` with a tensor rule on [−½, ½]²."""
    acc = np.zeros(uv.shape[:-1])
    for xa, wa in zip(nodes, weights, strict=True):
        for xb, wb in zip(nodes, weights, strict=True):
            acc += wa * wb * proj.uv_density(uv + 2.0 * half * np.array([xa, xb]))
    return acc * 4.0 * half[0] * half[1]


# -- per-projection tables (every registered name MUST appear) -------------------------------------
# Labelled axes, docs/conventions.md §2.x "Axes": (direction, uv that dir_to_uv must return,
# further uv that uv_to_dir must map back to the same direction).
MB_HI, MB_LO = (1.0 + S2) / 2.0, (1.0 - S2) / 2.0  # mirror ball at 90° from F: r = sin 45°
AXES = {
    "latlong": [
        ((0, 0, 1), (0.5, 0.5), []),
        ((1, 0, 0), (0.25, 0.5), []),
        ((-1, 0, 0), (0.75, 0.5), []),
        ((0.0, 0, -1), (0.0, 0.5), [(1.0, 0.5)]),  # −Z: u = 0 ≡ 1 after the wrap
        ((-0.0, 0, -1), (0.0, 0.5), [(1.0, 0.5)]),  # … for both signs of zero
        ((0, 1, 0), (0.5, 0.0), [(0.0, 0.0), (0.9, 0.0)]),  # poles: u = 0.5 by rule
        ((-0.0, 1, -0.0), (0.5, 0.0), []),
        ((0, -1, 0), (0.5, 1.0), [(0.3, 1.0)]),
    ],
    "cubemap": [  # face centres (s, t) = (½, ½); u = (f + s)/6 (hstrip atlas)
        ((1, 0, 0), ((0 + 0.5) / 6, 0.5), []),
        ((-1, 0, 0), ((1 + 0.5) / 6, 0.5), []),
        ((0, 1, 0), ((2 + 0.5) / 6, 0.5), []),
        ((0, -1, 0), ((3 + 0.5) / 6, 0.5), []),
        ((0, 0, 1), ((4 + 0.5) / 6, 0.5), []),
        ((0, 0, -1), ((5 + 0.5) / 6, 0.5), []),
    ],
    "mirror_ball": [
        ((0, 0, 1), (0.5, 0.5), []),
        ((1, 0, 0), (MB_HI, 0.5), []),
        ((-1, 0, 0), (MB_LO, 0.5), []),
        ((0, 1, 0), (0.5, MB_LO), []),
        ((0, -1, 0), (0.5, MB_HI), []),
        ((0, 0, -1), (1.0, 0.5), [(0.0, 0.5), (0.5, 0.0), (0.5 + S2 / 2, 0.5 - S2 / 2)]),
    ],
    "angular": [
        ((0, 0, 1), (0.5, 0.5), []),
        ((1, 0, 0), (0.75, 0.5), []),
        ((-1, 0, 0), (0.25, 0.5), []),
        ((0, 1, 0), (0.5, 0.25), []),
        ((0, -1, 0), (0.5, 0.75), []),
        ((0, 0, -1), (1.0, 0.5), [(0.0, 0.5), (0.5, 1.0)]),  # the whole rim is −F
    ],
    "dual_paraboloid": [
        ((0, 0, 1), (0.25, 0.5), []),
        ((0, 0, -1), (0.75, 0.5), []),
        ((1, 0, 0), (0.5, 0.5), []),  # the shared edge of both disks
        ((-1, 0, 0), (0.0, 0.5), [(1.0, 0.5)]),  # front u = 0 ≡ back u = 1
        ((0, 1, 0), (0.25, 0.0), [(0.75, 0.0)]),  # z = 0 belongs to the front half
        ((0, -1, 0), (0.25, 1.0), [(0.75, 1.0)]),
    ],
    "octahedral": [
        ((0, 1, 0), (0.5, 0.5), []),
        ((1, 0, 0), (1.0, 0.5), []),
        ((-1, 0, 0), (0.0, 0.5), []),
        ((0, 0, 1), (0.5, 1.0), []),
        ((0, 0, -1), (0.5, 0.0), []),
        ((0, -1, 0), None, [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]),  # any corner
    ],
}

# Points of each projection's singular set (§2.x "Singular / degenerate") around which the
# direction round trip is excused; only where the map's conditioning requires it (the
# poles of lat-long, the rim point −F of the disk maps).  Folds, seams and cube edges are
# NOT excused: the formulas are well conditioned there.
SINGULAR_POINTS = {
    "latlong": [(0, 1, 0), (0, -1, 0)],
    "cubemap": [],
    "mirror_ball": [(0, 0, -1)],
    "angular": [(0, 0, -1)],
    "dual_paraboloid": [],
    "octahedral": [],
}
EXCUSE_RADIUS = 1e-3  # rad around each singular point


def _mirror_ball_f32_tol(d: np.ndarray) -> np.ndarray:
    # float32 uv has a quantisation of ½ ulp ≈ 3e-8 (u ∈ [½, 1)), i.e. 6e-8 in a and b;
    # the mirror ball turns a radius error into an angle error κ = dθ/dr = 2/cos(θ/2)
    # = 2/sin(ε/2), ε = angle from −F (§2.3).  So 1e-6 is reachable only where κ ≲ 6:
    # allow 1.5e-7·κ (≈ 2.5 × the quantisation limit 6e-8·√2·κ) elsewhere.
    eps = angle(d, (0.0, 0.0, -1.0))
    return np.maximum(1e-6, 1.5e-7 * 2.0 / np.sin(eps / 2.0))


def _const_f32_tol(d: np.ndarray) -> np.ndarray:
    return np.full(d.shape[:-1], 1e-6)  # docs/conventions.md §2 common rules


FLOAT32_TOL = {
    "latlong": _const_f32_tol,
    "cubemap": _const_f32_tol,
    "mirror_ball": _mirror_ball_f32_tol,
    "angular": _const_f32_tol,
    "dual_paraboloid": _const_f32_tol,
    "octahedral": _const_f32_tol,
}

# Disk layout: the uv column ranges of each square disk region (None: full sphere).
DISKS = {
    "latlong": None,
    "cubemap": None,
    "mirror_ball": [(0.0, 1.0)],
    "angular": [(0.0, 1.0)],
    "dual_paraboloid": [(0.0, 0.5), (0.5, 1.0)],  # front, back (§2.5)
    "octahedral": None,
}

TABLES = {
    "AXES": AXES,
    "SINGULAR_POINTS": SINGULAR_POINTS,
    "FLOAT32_TOL": FLOAT32_TOL,
    "DISKS": DISKS,
}


def test_every_projection_has_table_entries():
    assert NAMES, "no projections registered"
    for table_name, table in TABLES.items():
        missing = [n for n in NAMES if n not in table]
        assert not missing, f"{table_name} has no entry for {missing}"


def test_registry_get_returns_registered_objects():
    for name in NAMES:
        proj = projections.get(name)
        assert projections.get(proj) is proj
        assert proj.name == name
    assert len(set(NAMES)) == len(NAMES)


# -- shapes ----------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "name, bad",
    [
        ("cubemap", [(6, 4, 5), (5, 4, 4), (4, 4), (6, 4, 4, 4), (24, 4)]),
        ("mirror_ball", [(8, 9), (16, 8), (8,)]),
        ("angular", [(8, 9), (16, 8)]),
        ("dual_paraboloid", [(8, 8), (8, 15), (9, 16)]),
        ("octahedral", [(7, 7), (9, 9), (8, 9)]),
        ("latlong", [(8,), (0, 16), (2, 3, 4)]),
    ],
)
def test_check_shape_rejects(name, bad):
    proj = projections.get(name)
    for shape in bad:
        with pytest.raises(UsageError):
            proj.check_shape(shape)


@pytest.mark.parametrize("name", NAMES)
def test_shape_is_accepted(name):
    proj = projections.get(name)
    for n in (2, 4, 16):
        assert proj.check_shape(proj.shape(n)) == tuple(proj.shape(n))


def test_latlong_accepts_any_w_by_h():
    proj = projections.get("latlong")
    for shape in [(8, 16), (7, 13), (16, 16), (1, 1), (5, 40)]:
        assert proj.check_shape(shape) == shape


def test_shape_conventions():
    get = projections.get
    assert tuple(get("cubemap").shape(8)) == (6, 8, 8)
    assert tuple(get("latlong").shape(8)) == (8, 16)  # 2:1 recommended
    assert tuple(get("dual_paraboloid").shape(8)) == (8, 16)  # W = 2H
    for name in ("mirror_ball", "angular", "octahedral"):
        assert tuple(get(name).shape(8)) == (8, 8)


# -- texel grid ------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_texel_uv_is_the_grid_of_texel_centres(name):
    """§1.2: texel centres at ((i + ½)/W, (j + ½)/H) of the uv grid (cube: hstrip)."""
    proj = projections.get(name)
    for shape in allowed_shapes(proj, (4, 7)):
        rows, cols = proj.uv_grid_shape(shape)
        uv = proj.texel_uv(shape)
        assert uv.shape == tuple(shape) + (2,)
        x = uv[..., 0] * cols - 0.5
        y = uv[..., 1] * rows - 0.5
        # exact to rounding (1e-9 texel); every grid cell exactly once
        assert np.abs(x - np.round(x)).max() < 1e-9 and np.abs(y - np.round(y)).max() < 1e-9
        cells = np.round(y).astype(int) * cols + np.round(x).astype(int)
        assert sorted(cells.ravel().tolist()) == list(range(rows * cols))


@pytest.mark.parametrize("name", NAMES)
def test_texel_dirs_match_uv_to_dir(name):
    proj = projections.get(name)
    for shape in allowed_shapes(proj, (4, 7)):
        d_ref, v_ref = proj.uv_to_dir(proj.texel_uv(shape))
        d, v = proj.texel_dirs(shape)
        # same formula, possibly evaluated in another order: a few ulp
        assert np.abs(d - d_ref).max() < 1e-15
        assert np.array_equal(v, v_ref) and np.array_equal(proj.valid_mask(shape), v_ref)
        d32, _ = proj.texel_dirs(shape, np.float32)
        assert d32.dtype == np.float32 and np.abs(d32 - d_ref).max() < 1e-7  # one f32 rounding
        assert np.abs(np.linalg.norm(d, axis=-1) - 1.0).max() < 1e-15


# -- round trips (docs/conventions.md §2 common rules) ---------------------------------------------
def _not_excused(name, d):
    keep = np.ones(d.shape[:-1], dtype=bool)
    for p in SINGULAR_POINTS[name]:
        keep &= angle(d, unit(p)) > EXCUSE_RADIUS
    return keep


@pytest.mark.parametrize("name", NAMES)
def test_dir_uv_dir_float64(name):
    proj = projections.get(name)
    d = random_dirs(100_000, seed=1)
    d = d[_not_excused(name, d)]
    back, valid = proj.uv_to_dir(proj.dir_to_uv(d))
    assert valid.all()
    assert angle(back, d).max() <= 1e-12  # §2: ≤ 1e-12 in float64


@pytest.mark.parametrize("name", NAMES)
def test_dir_uv_dir_float32(name):
    proj = projections.get(name)
    d = random_dirs(100_000, seed=2).astype(np.float32)
    d = d[_not_excused(name, d.astype(np.float64))]
    uv = proj.dir_to_uv(d)
    assert uv.dtype == np.float32
    back, _ = proj.uv_to_dir(uv)
    # angle against the float32 input itself (the float32 rounding of d is not an error)
    err = angle(back, unit(d.astype(np.float64)))
    assert (err <= FLOAT32_TOL[name](d.astype(np.float64))).all(), err.max()


def test_mirror_ball_float32_front_hemisphere_meets_1e6():
    """Where the mirror ball is well conditioned (z ≥ 0: κ ≤ 2√2) the plain §2 bound holds."""
    proj = projections.get("mirror_ball")
    d = random_dirs(50_000, seed=3)
    d = d[d[:, 2] >= 0].astype(np.float32)
    back, _ = proj.uv_to_dir(proj.dir_to_uv(d))
    assert angle(back, unit(d.astype(np.float64))).max() <= 1e-6


@pytest.mark.parametrize("name", NAMES)
def test_texel_centre_uv_dir_uv(name):
    """§2: texel centre uv → dir → uv within 1e-9 texel, every valid texel."""
    proj = projections.get(name)
    for shape in allowed_shapes(proj, (4, 7, 16, 33, 64)):
        rows, cols = proj.uv_grid_shape(shape)
        uv = proj.texel_uv(shape)
        d, valid = proj.uv_to_dir(uv)
        uv2 = proj.dir_to_uv(d[valid])
        du = uv2[:, 0] - uv[valid][:, 0]
        if name == "latlong":
            du = du - np.round(du)  # u is periodic
        assert np.abs(du * cols).max() <= 1e-9, shape
        assert np.abs((uv2[:, 1] - uv[valid][:, 1]) * rows).max() <= 1e-9, shape


# -- labelled axes (docs/conventions.md §1.1, §2.x "Axes") -----------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_labelled_axes(name):
    proj = projections.get(name)
    assert AXES[name], "every projection needs labelled axes"
    for d, uv, alt in AXES[name]:
        d = np.asarray(d, dtype=np.float64)
        got = proj.dir_to_uv(d)
        if uv is not None:
            # closed-form values at axis points: only rounding of the formulas (1e-12)
            assert np.abs(got - uv).max() <= 1e-12, (d, got, uv)
        else:
            assert any(np.abs(got - a).max() <= 1e-12 for a in alt), (d, got)
        for a in ([uv] if uv is not None else []) + list(alt):
            back, valid = proj.uv_to_dir(np.asarray(a, dtype=np.float64))
            assert valid, (d, a)
            assert angle(back, unit(d)) <= 1e-12, (d, a, back)


def test_latlong_turning_right_increases_u():
    """§2.1: the image is the non-mirrored view from the centre (right = −X)."""
    proj = projections.get("latlong")
    lam = np.linspace(0.1, 3.0, 30)  # turn from +Z toward −X (right = F × U = −X)
    u = proj.dir_to_uv(np.stack([-np.sin(lam), 0 * lam, np.cos(lam)], -1))[:, 0]
    assert np.all(np.diff(u) > 0)
    assert np.abs(u - (0.5 + lam / (2 * np.pi))).max() < 1e-14


def test_cube_face_centres_via_face_st():
    proj = projections.get("cubemap")
    axes = np.array([d for d, _, _ in AXES["cubemap"]], dtype=float)
    f, s, t = proj.dir_to_face_st(axes)
    assert list(f) == [0, 1, 2, 3, 4, 5]  # OpenGL order +X −X +Y −Y +Z −Z
    assert np.all(s == 0.5) and np.all(t == 0.5)


# Spec tables of §2.2 written out independently of the implementation.
CUBE_SC_TC = [  # (sc, tc) as functions of (x, y, z) for faces +X −X +Y −Y +Z −Z
    lambda x, y, z: (-z, -y),
    lambda x, y, z: (z, -y),
    lambda x, y, z: (x, z),
    lambda x, y, z: (x, -z),
    lambda x, y, z: (x, -y),
    lambda x, y, z: (-x, -y),
]
CUBE_FROM_AB = [  # (f, α, β) → unnormalised direction
    lambda a, b: (1 + 0 * a, -b, -a),
    lambda a, b: (-1 + 0 * a, -b, a),
    lambda a, b: (a, 1 + 0 * a, b),
    lambda a, b: (a, -1 + 0 * a, -b),
    lambda a, b: (a, -b, 1 + 0 * a),
    lambda a, b: (-a, -b, -1 + 0 * a),
]


def spec_cube_face(d: np.ndarray) -> np.ndarray:
    """§2.2 face selection: largest |component|, exact ties X before Y before Z."""
    ax, ay, az = np.abs(d).T
    axis = np.where((ax >= ay) & (ax >= az), 0, np.where(ay >= az, 1, 2))
    comp = d[np.arange(len(d)), axis]
    return 2 * axis + (comp < 0)


def test_cube_matches_the_opengl_tables():
    proj = projections.get("cubemap")
    d = random_dirs(20_000, seed=4)
    f_ref = spec_cube_face(d)
    f, s, t = proj.dir_to_face_st(d)
    assert np.array_equal(f, f_ref)
    for face in range(6):
        m = f_ref == face
        sc, tc = CUBE_SC_TC[face](*d[m].T)
        ma = np.abs(d[m][:, face // 2])
        assert np.abs(s[m] - (sc / ma + 1) / 2).max() < 1e-15
        assert np.abs(t[m] - (tc / ma + 1) / 2).max() < 1e-15
    # (f, s, t) → dir through the hstrip uv
    rng = np.random.default_rng(5)
    for face in range(6):
        st_ = rng.uniform(0.001, 0.999, size=(500, 2))
        uv = np.stack([(face + st_[:, 0]) / 6, st_[:, 1]], -1)
        got, valid = proj.uv_to_dir(uv)
        want = unit(np.stack(CUBE_FROM_AB[face](2 * st_[:, 0] - 1, 2 * st_[:, 1] - 1), -1))
        # s = 6u − f loses up to ulp(6) ≈ 9e-16 in the hstrip encoding: 1e-14
        assert valid.all() and angle(got, want).max() < 1e-14


# -- solid angles ----------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_solid_angles_sum_to_4pi(name):
    proj = projections.get(name)
    shapes = allowed_shapes(proj, (8, 7, 256))
    assert len(shapes) >= 2
    for shape in shapes:
        om = proj.texel_solid_angle(shape)
        assert om.shape == tuple(shape) and om.dtype == np.float64
        # measured |ΣΩ − 4π| ≤ 7.1e-15 (≤ 5.6e-16 relative) for every projection and
        # shape, closed forms and the supersampled angular map alike: only the float64
        # summation of ≤ 2.6e5 terms is left; bound 3e-15 relative (~5×)
        assert abs(om.sum() / FOUR_PI - 1.0) <= 3e-15, shape


@pytest.mark.parametrize("name", NAMES)
def test_solid_angle_signs_and_zeros(name):
    """Ω ≥ 0; Ω > 0 for every valid texel and every texel that overlaps a disk; Ω = 0
    exactly for texels outside the disks (they carry no part of the sphere)."""
    proj = projections.get(name)
    for shape in allowed_shapes(proj, (8, 7, 32)):
        om = proj.texel_solid_angle(shape)
        valid = proj.valid_mask(shape)
        assert (om >= 0).all() and (om[valid] > 0).all()
        if DISKS[name] is None:
            assert valid.all() and (om > 0).all()
        else:
            # nearest point of the texel square to the disk centre, in exact integers
            n, A, B = _disk_grid(proj, shape)
            near_a = np.maximum(np.abs(A) - 1, 0)  # the texel spans A ± 1 (units of 1/n)
            near_b = np.maximum(np.abs(B) - 1, 0)
            touches = near_a**2 + near_b**2 < n * n
            assert (om[touches] > 0).all(), shape
            assert (om[~touches] == 0).all(), shape


def _disk_grid(proj, shape):
    """Per texel: ``n`` (disk size in texels), centre offsets ``A = a·n``, ``B = b·n``
    (odd/even integers), from the texel's grid cell and its disk square."""
    rows, cols = proj.uv_grid_shape(shape)
    uv = proj.texel_uv(shape)
    col = np.round(uv[..., 0] * cols - 0.5).astype(np.int64)
    row = np.round(uv[..., 1] * rows - 0.5).astype(np.int64)
    squares = DISKS[proj.name]
    n = cols // len(squares)
    assert n == rows, "disk squares are rows × rows"
    k = col // n
    return n, 2 * (col - k * n) + 1 - n, n - 2 * row - 1


@pytest.mark.parametrize("name", NAMES)
def test_solid_angle_matches_density_integral(name):
    """Ω_ij = ∫ uv_density over the texel.  Gauss–Legendre 16² is exact to ~1e-14 where
    the density is smooth over the texel (detected as GL 8² ≈ GL 16² to 1e-10 of the mean
    Ω): measured ≤ 6.3e-14 of the mean Ω there (cube), tolerance 2e-13.  Texels cut by a
    rim or a fold (disk rims, the octahedral diamond) use midpoint 96² instead: a jump
    across a curve in the texel costs O(1/96) of a sliver; measured ≤ 6.2e-4 of the mean
    Ω (mirror ball), tolerance 1e-3."""
    proj = projections.get(name)
    for shape in allowed_shapes(proj, (8, 7, 32)):
        om = proj.texel_solid_angle(shape)
        uv, half = texel_boxes(proj, shape)
        q8 = integrate_density(proj, uv, half, *gauss_legendre(8))
        q16 = integrate_density(proj, uv, half, *gauss_legendre(16))
        mean = om.mean()
        rough = np.abs(q8 - q16) > 1e-10 * mean
        # rough texels lie along curves: O(perimeter) of them, never most of the image
        assert rough.sum() <= 8 * max(proj.uv_grid_shape(shape)), (shape, rough.sum())
        assert np.abs(om - q16)[~rough].max() <= 2e-13 * mean, shape
        if rough.any():
            k = 96
            x = (np.arange(k) + 0.5) / k - 0.5
            qm = integrate_density(proj, uv[rough], half, x, np.full(k, 1.0 / k))
            assert np.abs(om[rough] - qm).max() <= 1e-3 * mean, shape


@pytest.mark.parametrize("name", NAMES)
def test_uv_density_is_the_jacobian_of_uv_to_dir(name):
    """uv_density = |∂d/∂u × ∂d/∂v| (central differences, h = 1e-6: error ~h² + 1e-16/h
    ≈ 1e-10 relative, larger near the mirror ball's rim where the third derivative grows:
    1e-6 allowed).  Points where forward and backward differences disagree (folds, face
    edges, the rim) are skipped; at most 5 % may be."""
    proj = projections.get(name)
    uv = proj.dir_to_uv(random_dirs(4000, seed=7))
    uv = uv[(uv > 1e-3).all(-1) & (uv < 1 - 1e-3).all(-1)]
    h = 1e-6

    def jac(uv0, sign):
        e = [np.array([h, 0.0]), np.array([0.0, h])]
        cols = []
        for k in range(2):
            if sign == 0:
                cols.append(
                    (proj.uv_to_dir(uv0 + e[k])[0] - proj.uv_to_dir(uv0 - e[k])[0]) / (2 * h)
                )
            else:
                cols.append(
                    sign * (proj.uv_to_dir(uv0 + sign * e[k])[0] - proj.uv_to_dir(uv0)[0]) / h
                )
        return np.linalg.norm(np.cross(cols[0], cols[1]), axis=-1)

    jc, jf, jb = jac(uv, 0), jac(uv, 1), jac(uv, -1)
    smooth = (np.abs(jf - jb) < 1e-4 * jc) & proj.uv_to_dir(uv)[1]
    assert smooth.mean() > 0.95
    dens = proj.uv_density(uv[smooth])
    assert np.abs(dens / jc[smooth] - 1).max() < 1e-6


def test_latlong_row_formula():
    """§2.1: Ω_ij = (2π/W)(cos(πj/H) − cos(π(j+1)/H)), independent of i."""
    proj = projections.get("latlong")
    for h, w in [(8, 16), (7, 13), (5, 40)]:
        j = np.arange(h)[:, None]
        want = (2 * np.pi / w) * (np.cos(np.pi * j / h) - np.cos(np.pi * (j + 1) / h))
        assert np.abs(proj.texel_solid_angle((h, w)) - want).max() <= 1e-15


def test_cube_solid_angle_ratio():
    om = projections.get("cubemap").texel_solid_angle((6, 128, 128))
    assert abs(om.max() / om.min() - 5.114) <= 0.002  # §2.2
    assert abs(om.mean() - FOUR_PI / (6 * 128**2)) < 1e-15
    assert om.max() / om.min() < 3 * np.sqrt(3)  # the N → ∞ limit is approached from below


def test_mirror_ball_interior_texels_are_16_over_wh():
    """§2.3: dω = 16 du dv inside the disk; rim texels 4 · area(texel ∩ disk) ≤ 16/(WH)."""
    proj = projections.get("mirror_ball")
    for n in (8, 7, 64):
        om = proj.texel_solid_angle((n, n))
        _, A, B = _disk_grid(proj, (n, n))
        inside = (np.abs(A) + 1) ** 2 + (np.abs(B) + 1) ** 2 <= n * n  # farthest corner
        assert inside.sum() >= 0.4 * n * n
        assert np.abs(om[inside] / (16.0 / (n * n)) - 1).max() <= 1e-13
        assert (om[~inside] < 16.0 / (n * n)).all()


def test_octahedral_solid_angle_ratio():
    om = projections.get("octahedral").texel_solid_angle((256, 256))
    assert abs(om.max() / om.min() - 5.115) <= 0.002  # §2.6


def test_dual_paraboloid_density_ratio_and_angular_density():
    dp = projections.get("dual_paraboloid")
    # dω = 4/(1 + r²)² da db, da db = 8 du dv: 32 at the centres, 8 on the rim (ratio 4)
    assert np.allclose(dp.uv_density([[0.25, 0.5], [0.75, 0.5]]), 32.0, rtol=1e-15)
    assert np.allclose(dp.uv_density([[0.25, 0.0], [0.75, 1.0], [0.0, 0.5]]), 8.0, rtol=1e-15)
    ang = projections.get("angular")
    # dω = π² sinc(r) da db, da db = 4 du dv: 4π² at the centre, → 0 at the rim
    assert abs(ang.uv_density([0.5, 0.5]) - 4 * np.pi**2) < 1e-12
    assert ang.uv_density([1.0, 0.5]) < 1e-12
    mb = projections.get("mirror_ball")
    assert np.all(mb.uv_density([[0.5, 0.5], [0.9, 0.6], [1.0, 0.5]]) == 16.0)


# -- valid domain ----------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_valid_mask(name):
    """Full-sphere maps: every texel valid.  Disks: valid ⇔ centre has r ≤ 1 (per half),
    decided here in exact integer arithmetic: (a n)² + (b n)² ≤ n²."""
    proj = projections.get(name)
    for shape in allowed_shapes(proj, (8, 7, 32, 33)):
        valid = proj.valid_mask(shape)
        assert valid.shape == tuple(shape) and valid.dtype == bool
        assert proj.has_invalid_texels == (DISKS[name] is not None)
        if DISKS[name] is None:
            assert valid.all()
        else:
            n, A, B = _disk_grid(proj, shape)
            assert np.array_equal(valid, A * A + B * B <= n * n), shape


def _disk_r(name, uv):
    """Disk radius of uv in its disk square (§2 disk coordinates)."""
    squares = DISKS[name]
    r = np.full(uv.shape[:-1], np.inf)
    for k, (u0, u1) in enumerate(squares):
        last = k == len(squares) - 1
        m = (uv[..., 0] >= u0) & ((uv[..., 0] <= u1) if last else (uv[..., 0] < u1))
        a = 2 * (uv[..., 0] - u0) / (u1 - u0) - 1
        b = 1 - 2 * uv[..., 1]
        r = np.where(m, np.hypot(a, b), r)
    return r


def assert_lands_in_domain(name, d):
    """dir_to_uv is total on the sphere (§2, DESIGN §3): no NaN, uv in [0, 1]², and a
    valid location (disks: r ≤ 1 + 1e-12, i.e. up to rounding of the rim formula)."""
    proj = projections.get(name)
    uv = proj.dir_to_uv(d)
    assert np.isfinite(uv).all()
    assert (uv >= 0).all() and (uv <= 1).all()
    if DISKS[name] is None:
        assert proj.uv_to_dir(uv)[1].all()
    else:
        # float32 uv carries its own rounding (½ ulp ≈ 3e-8 per coordinate → r ± 1e-7)
        slack = 1e-12 if uv.dtype == np.float64 else 2e-7
        assert (_disk_r(name, uv.astype(np.float64)) <= 1 + slack).all()
    return uv


@pytest.mark.parametrize("name", NAMES)
def test_dir_to_uv_is_total(name):
    d = random_dirs(100_000, seed=8)
    # add points crowding the usual seams: axis planes and near −F, ±Y
    rng = np.random.default_rng(9)
    near = unit(np.array([0, 0, -1.0]) + 1e-7 * rng.normal(size=(2000, 3)))
    planes = random_dirs(3000, seed=10).reshape(3, 1000, 3)
    for k in range(3):
        planes[k, :, k] = 0.0
    for dd in (d, near, unit(planes.reshape(-1, 3))):
        assert_lands_in_domain(name, dd)
        assert_lands_in_domain(name, dd.astype(np.float32))


# -- bad inputs (docs/conventions.md §0) -----------------------------------------------------------
BAD_DIRS = [
    (0.0, 0.0, 0.0),
    (-0.0, 0.0, -0.0),
    (np.nan, 0.0, 1.0),
    (1.0, np.nan, 0.0),
    (0.0, 0.0, np.nan),
    (np.inf, 0.0, 0.0),
    (0.0, -np.inf, 0.0),
    (np.inf, np.inf, np.inf),
]


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_zero_and_non_finite_dirs_give_nan(name, dtype):
    proj = projections.get(name)
    bad = np.array(BAD_DIRS, dtype=dtype)
    with np.errstate(all="ignore"):
        uv = proj.dir_to_uv(bad)
        assert np.isnan(uv).all()
        d, valid = proj.uv_to_dir(uv)  # a NaN uv is never a valid texel
        assert not valid.any() and np.isnan(d).all()
        shape = proj.shape(8)
        assert np.isnan(proj.dir_to_atlas_xy(bad, shape, 2)).all()
        assert np.isnan(proj.uv_to_atlas_xy(uv, shape, 2)).all()
        # one bad row does not spoil its neighbours
        mixed = np.array([(0, 0, 1), (0, 0, 0), (1, 0, 0)], dtype=dtype)
        uv = proj.dir_to_uv(mixed)
        assert np.isnan(uv[1]).all() and np.isfinite(uv[[0, 2]]).all()


@pytest.mark.parametrize("name", NAMES)
def test_huge_and_tiny_finite_dirs_normalise(name):
    """§0: directions are normalised first; a finite non-zero vector is a direction even
    when its squared norm over- or underflows."""
    proj = projections.get(name)
    d = random_dirs(50, seed=11)
    ref = proj.dir_to_uv(d)
    for k in (1e300, 1e200, 1e-200, 1e-300):
        assert np.abs(proj.dir_to_uv(d * k) - ref).max() < 1e-12


# -- properties ------------------------------------------------------------------------------------
# components 0 or of magnitude in [1e-100, 1e30]: k·v (k ∈ [1e-20, 1e20]) stays a normal
# float, so the scaled input is exactly representable up to one rounding
magnitude = st.floats(min_value=1e-100, max_value=1e30)
component = st.one_of(st.just(0.0), st.just(-0.0), magnitude, magnitude.map(lambda x: -x))
vectors = st.tuples(component, component, component).filter(lambda v: max(map(abs, v)) > 0)


def _uv_distance(name, a, b):
    d = np.abs(a - b)
    if name == "latlong":
        d[..., 0] = np.minimum(d[..., 0], 1 - d[..., 0])  # u periodic
    return d.max()


@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=150, deadline=None)
@given(v=vectors)
def test_property_dir_uv_dir(name, v):
    """Any finite non-zero vector: dir_to_uv lands in the domain and maps back to the
    normalised vector (1e-12; within ε of −F the mirror ball's conditioning 4/ε times the
    uv rounding δr = 4.4e-16 of r, at most 2√(2δr), bounds it instead — §2.3)."""
    proj = projections.get(name)
    d = unit(np.array(v, dtype=np.float64) / max(map(abs, v)))
    uv = assert_lands_in_domain(name, d)
    back, _ = proj.uv_to_dir(uv)
    err = float(angle(back, d))
    bound = 1e-12
    if name == "mirror_ball":
        dr, eps = 4.4e-16, max(float(angle(d, (0, 0, -1.0))), 1e-300)
        bound = max(bound, min(4 * dr / eps, 2 * np.sqrt(2 * dr)))
    assert err <= bound, (d, err)


@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=150, deadline=None)
@given(v=vectors, k=st.floats(min_value=1e-20, max_value=1e20))
def test_property_normalisation_invariance(name, v, k):
    """dir_to_uv(k·d) = dir_to_uv(d) for k > 0 (up to the rounding of the normalisation:
    1e-12 in uv; lat-long u compared modulo 1)."""
    proj = projections.get(name)
    d = np.array(v, dtype=np.float64)
    a = proj.dir_to_uv(d)
    b = proj.dir_to_uv(d * k)
    assert _uv_distance(name, a, b) <= 1e-12, (d, k, a, b)
