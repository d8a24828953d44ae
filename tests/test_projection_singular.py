"""Singular-set probes (docs/conventions.md §2.x "Probes") and the wrap rule of every
registered projection (padded sampling atlases: seams, poles, folds, rims).

The per-projection tables (``PROBES``, ``EXTENDED``, ``WRAP_BOUND``, ``REGIONS``,
``NEAREST_BOUND``, ``TAPS_BOUND``) MUST have an entry for every registered name.

Distances on the sphere are measured in units of the *local texel spacing* of the source
texel: the largest angle from its centre to the centres of its (up to four) in-image
neighbours (cube: on the same face; disks: valid neighbours only).
"""

from __future__ import annotations

import numpy as np
import pytest
from projection_helpers import allowed_shapes, angle, unit

from envmap import projections

NAMES = projections.names()
EPSILONS = (1e-3, 1e-6, 1e-9)
PHIS = np.linspace(0.0, 2.0 * np.pi, 13)[:-1] + 0.1  # azimuths, off the axes


def sigma(t):
    """σ(t) = +1 if t ≥ 0 else −1 (σ(−0.0) = +1), docs/conventions.md §0."""
    return np.where(np.asarray(t) >= 0, 1.0, -1.0)


def nearest_texel(u, n):
    """§1.2: i = min(⌊u n⌋, n − 1)."""
    return np.minimum(np.floor(np.asarray(u) * n), n - 1).astype(int)


def around(axis, eps, phis=PHIS):
    """Unit directions at angle ``eps`` from the unit vector ``axis`` (several azimuths)."""
    axis = unit(axis)
    helper = np.array([1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = unit(np.cross(axis, helper))
    e2 = np.cross(axis, e1)
    ring = np.cos(phis)[:, None] * e1 + np.sin(phis)[:, None] * e2
    return np.cos(eps) * axis + np.sin(eps) * ring


# -- probe directions per projection (§2.x "Probes") ----------------------------------------
def _latlong_probes():
    out = [(0, 1, 0), (0, -1, 0), (-0.0, 1, 0.0), (0.0, -1, -0.0), (0, 0, -1), (-0.0, 0, -1)]
    for e in EPSILONS:
        s = np.sqrt(1 - e * e)
        out += [(e, s, 0), (e, -s, 0), (-e, s, 0), (0, s, -e), (e, 0, -1), (-e, 0, -1)]
    return out


def _cube_probes():
    out = [(a, b, c) for a in (1, -1) for b in (1, -1) for c in (1, -1)]  # corners
    for e in EPSILONS:
        out += [(1, 1 + e, 0), (1, 1 - e, 0), (1, 0, 1 - e), (1, 0, 1 + e), (-1, 1 - e, 1)]
    # exact ties: every edge midpoint, both signs
    for i, j in ((0, 1), (0, 2), (1, 2)):
        for si in (1, -1):
            for sj in (1, -1):
                v = [0.0, 0.0, 0.0]
                v[i], v[j] = si, sj
                out.append(tuple(v))
    return out


def _disk_probes():
    out = [(0, 0, -1), (-0.0, 0.0, -1), (0.0, -0.0, -1), (0, 0, 1)]
    for e in EPSILONS:
        out += [tuple(d) for d in around((0, 0, -1), e)]
    return out


def _paraboloid_probes():
    out = [(0, 0, 1), (0, 0, -1), (1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)]
    for z in (0.0, -0.0, 1e-12, -1e-12):
        out += [(np.cos(p), np.sin(p), z) for p in PHIS]
    return out


def _octahedral_probes():
    out = [(0, -1, 0), (-0.0, -1, -0.0), (0, 1, 0)]
    for y in (1e-12, -1e-12, 0.0, -0.0):
        out += [(np.cos(p), y, np.sin(p)) for p in PHIS]
    for zero in (0.0, -0.0):
        for s in (0.3, -0.3, 2.0, -2.0):
            out += [(zero, -1, s), (s, -1, zero)]
    return out


PROBES = {
    "latlong": _latlong_probes(),
    "cubemap": _cube_probes(),
    "mirror_ball": _disk_probes(),
    "angular": _disk_probes() + [(1e-300, 0, 1), (0, 1e-300, 1)],
    "dual_paraboloid": _paraboloid_probes(),
    "octahedral": _octahedral_probes(),
}

DISK_SQUARES = {
    "mirror_ball": [(0.0, 1.0)],
    "angular": [(0.0, 1.0)],
    "dual_paraboloid": [(0.0, 0.5), (0.5, 1.0)],
}


def test_every_projection_has_table_entries():
    for table_name, table in {
        "PROBES": PROBES,
        "EXTENDED": EXTENDED,
        "WRAP_BOUND": WRAP_BOUND,
        "NEAREST_BOUND": NEAREST_BOUND,
        "REGIONS": REGIONS,
        "TAPS_BOUND": TAPS_BOUND,
    }.items():
        missing = [n for n in NAMES if n not in table]
        assert not missing, f"{table_name} has no entry for {missing}"


def _disk_r(name, uv):
    r = np.full(uv.shape[:-1], np.inf)
    squares = DISK_SQUARES[name]
    for k, (u0, u1) in enumerate(squares):
        hi = (uv[..., 0] <= u1) if k == len(squares) - 1 else (uv[..., 0] < u1)
        m = (uv[..., 0] >= u0) & hi
        a = 2 * (uv[..., 0] - u0) / (u1 - u0) - 1
        r = np.where(m, np.hypot(a, 1 - 2 * uv[..., 1]), r)
    return r


@pytest.mark.parametrize("name", NAMES)
def test_probes_land_in_the_domain_and_round_trip(name):
    """Every probe: finite uv in [0, 1]² at a valid location (disks: r ≤ 1 + 1e-12), and
    uv → dir returns the probe (1e-12).  Near −F the mirror ball's conditioning
    dθ/dr = 2/sin(ε/2) ≈ 4/ε multiplies the rounding δr ≈ 4.4e-16 of r in uv, and a uv
    rounded to within δr of the rim is 2√(2δr) ≈ 6e-8 from −F: the bound there is
    min(4δr/ε, 2√(2δr)) (ε = angle from −F)."""
    proj = projections.get(name)
    d = unit(PROBES[name])
    uv = proj.dir_to_uv(d)
    assert np.isfinite(uv).all() and (uv >= 0).all() and (uv <= 1).all()
    back, valid = proj.uv_to_dir(uv)
    if name in DISK_SQUARES:
        assert (_disk_r(name, uv) <= 1 + 1e-12).all()
    else:
        assert valid.all()
    err = angle(back, d)
    bound = np.full(len(d), 1e-12)
    if name == "mirror_ball":
        dr = 4.4e-16
        eps = np.maximum(angle(d, (0, 0, -1)), 1e-300)
        bound = np.maximum(bound, np.minimum(4 * dr / eps, 2 * np.sqrt(2 * dr)))
    assert (err <= bound).all(), (d[err > bound], err[err > bound])


# -- lat-long (§2.1) ------------------------------------------------------------------------
def test_latlong_poles():
    proj = projections.get("latlong")
    for d, v in [((0, 1, 0), 0.0), ((-0.0, 1, -0.0), 0.0), ((0, -1, 0), 1.0), ((0, -1, -0.0), 1.0)]:
        uv = proj.dir_to_uv(np.array(d, dtype=float))
        assert uv[0] == 0.5 and uv[1] == v  # u set to 0.5 explicitly at the poles
        uv32 = proj.dir_to_uv(np.array(d, dtype=np.float32))
        assert uv32[0] == 0.5 and uv32[1] == v


@pytest.mark.parametrize("eps", EPSILONS)
def test_latlong_near_poles(eps):
    proj = projections.get("latlong")
    s = np.sqrt(1 - eps * eps)
    for d, u in [
        ((eps, s, 0), 0.25),
        ((-eps, s, 0), 0.75),
        ((0, s, eps), 0.5),
        ((0, s, -eps), 0.0),
    ]:
        for sy in (1, -1):
            dd = np.array([d[0], sy * d[1], d[2]])
            uv = proj.dir_to_uv(dd)
            assert abs(uv[0] - u) <= 1e-15
            v_want = np.arcsin(eps) / np.pi if sy > 0 else 1 - np.arcsin(eps) / np.pi
            assert abs(uv[1] - v_want) <= 2e-16  # atan2 form keeps full precision at the pole
            assert angle(proj.uv_to_dir(uv)[0], dd) <= 1e-15
            assert nearest_texel(uv[1], 512) == (0 if sy > 0 else 511)


@pytest.mark.parametrize("eps", EPSILONS)
def test_latlong_seam_near_minus_z(eps):
    """(±ε, 0, −1): u ≈ 0 or ≈ 1 (a distance ε/2π from the seam), never mid-image."""
    proj = projections.get("latlong")
    for sx in (1, -1):
        d = unit([sx * eps, 0, -1])
        u, v = proj.dir_to_uv(d)
        assert 0 <= u < 1 and v == 0.5
        # u = ½ − atan2/2π cancels: ε/2π plus 1e-16 absolute
        assert min(u, 1 - u) <= np.arctan(eps) / (2 * np.pi) + 1e-16
        if sx > 0:
            assert u < 0.5  # x > 0 lies left of the seam's wrap point u = 0 ≡ 1
        for w in (16, 513, 4096):
            assert nearest_texel(u, w) in (0, w - 1)


def test_latlong_signed_zero_at_the_seam():
    """x = ±0 at d = (∓0, y, −1): both give u = 0 after the wrap, so the same texel."""
    proj = projections.get("latlong")
    for y in (0.0, 0.6, -0.6):
        a = proj.dir_to_uv(unit([0.0, y, -1]))
        b = proj.dir_to_uv(unit([-0.0, y, -1]))
        assert a[0] == 0.0 and b[0] == 0.0 and a[1] == b[1]
        assert proj.dir_to_uv(np.array([-0.0, y, -1], dtype=np.float32))[0] == 0.0


# -- cube (§2.2) ----------------------------------------------------------------------------
CUBE_SC_TC = [
    lambda x, y, z: (-z, -y),
    lambda x, y, z: (z, -y),
    lambda x, y, z: (x, z),
    lambda x, y, z: (x, -z),
    lambda x, y, z: (x, -y),
    lambda x, y, z: (-x, -y),
]


def spec_face_st(d):
    """§2.2 in full: major axis, ties X before Y before Z, ≥ 0 → positive face."""
    x, y, z = d
    ax, ay, az = abs(x), abs(y), abs(z)
    axis = 0 if (ax >= ay and ax >= az) else (1 if ay >= az else 2)
    f = 2 * axis + (0 if d[axis] >= 0 else 1)
    sc, tc = CUBE_SC_TC[f](x, y, z)
    ma = abs(d[axis])
    return f, (sc / ma + 1) / 2, (tc / ma + 1) / 2


def test_cube_probes_faces_and_face_coordinates():
    proj = projections.get("cubemap")
    for p in PROBES["cubemap"]:
        d = unit(p)
        f, s, t = spec_face_st(d)
        f2, s2, t2 = proj.dir_to_face_st(d)
        assert int(f2) == f, (p, f2, f)
        assert abs(s2 - s) <= 1e-15 and abs(t2 - t) <= 1e-15, p
        uv = proj.dir_to_uv(d)
        for dt in (np.float64, np.float32):
            dd = d.astype(dt)
            uvd = proj.dir_to_uv(dd)
            # the hstrip u must stay on face f even for s = 1 (uv_to_dir reads ⌊6u⌋);
            # float32 rounding may turn a near-tie into a tie: face of the rounded vector
            fd = spec_face_st(dd.astype(np.float64))[0]
            assert np.floor(uvd[0] * dt(6)) == fd, (p, dt, uvd)
            back = proj.uv_to_dir(uvd)[0]
            assert angle(back, unit(dd.astype(np.float64))) <= (1e-12 if dt == np.float64 else 1e-6)
        assert abs(uv[0] * 6 - f - min(s, 1 - 1e-15)) <= 1e-14 and abs(uv[1] - t) <= 1e-15


def test_cube_exact_ties():
    proj = projections.get("cubemap")
    f, s, t = proj.dir_to_face_st(np.array([1, 1, 0]) / np.sqrt(2))
    assert f == 0 and s == 0.5 and t == 0.0  # +X by the tie rule
    f, s, t = proj.dir_to_face_st(unit([1, 1, 1]))
    assert f == 0 and s == 0.0 and t == 0.0
    f, s, t = proj.dir_to_face_st(unit([0, -1, 1]))
    assert f == 3 and s == 0.5 and t == 0.0  # −Y before +Z
    f, s, t = proj.dir_to_face_st(unit([-1, 0, 1]))
    assert f == 1 and s == 1.0 and t == 0.5  # −X before +Z, s = 1 on the −X face
    u, v = proj.dir_to_uv(unit([-1, 0, 1]))
    assert 1 / 6 < u < 2 / 6 and v == 0.5


@pytest.mark.parametrize("eps", EPSILONS)
def test_cube_edges_are_continuous(eps):
    """normalize(1, 1 ± ε, 0) (and (1, 0, 1 ± ε)) straddle a cube edge: each lands on the
    face its major axis picks, within ε of that face's shared edge (s or t near 0 or 1),
    and maps back to itself — no jump in direction across the edge."""
    proj = projections.get("cubemap")
    for a, b, fa, fb in [
        ((1, 1 + eps, 0), (1, 1 - eps, 0), 2, 0),
        ((1, 0, 1 + eps), (1, 0, 1 - eps), 4, 0),
    ]:
        da, db = unit(a), unit(b)
        fs = proj.dir_to_face_st(np.stack([da, db]))
        assert list(fs[0]) == [fa, fb]
        for k in range(2):
            edge = min(fs[1][k], 1 - fs[1][k], fs[2][k], 1 - fs[2][k])
            assert edge <= eps  # next to the edge of its face
        back = proj.uv_to_dir(proj.dir_to_uv(np.stack([da, db])))[0]
        assert angle(back, np.stack([da, db])).max() <= 1e-12


# -- mirror ball and angular map (§2.3, §2.4) -------------------------------------------------
RIM_RADIUS = {  # r of a direction at angle ε from −F
    "mirror_ball": lambda eps: np.cos(eps / 2),  # r = sin(θ/2), θ = π − ε
    "angular": lambda eps: 1 - eps / np.pi,  # r = θ/π
}


@pytest.mark.parametrize("name", ["mirror_ball", "angular"])
@pytest.mark.parametrize("eps", EPSILONS)
def test_disk_near_minus_f_lands_near_the_rim(name, eps):
    proj = projections.get(name)
    d = around((0, 0, -1), eps)
    uv = proj.dir_to_uv(d)
    a, b = 2 * uv[:, 0] - 1, 1 - 2 * uv[:, 1]
    r = np.hypot(a, b)
    assert np.abs(r - RIM_RADIUS[name](eps)).max() <= 4e-16  # uv rounding only
    # azimuth of (a, b) = azimuth of (x, y) (image right = +X, up = +Y)
    if eps > 1e-9 or name == "angular":
        dphi = np.angle(np.exp(1j * (np.arctan2(b, a) - np.arctan2(d[:, 1], d[:, 0]))))
        assert np.abs(dphi).max() <= 1e-6


@pytest.mark.parametrize("name", ["mirror_ball", "angular"])
def test_disk_just_inside_the_rim(name):
    """uv at r = 1 − 1e−12 is valid and lies at the formula's angle from −F:
    mirror ball 2·acos(r) ≈ 2.8e-6 rad, angular π(1 − r); back to uv: same r."""
    proj = projections.get(name)
    r = 1 - 1e-12
    uv = np.stack([(1 + r * np.cos(PHIS)) / 2, (1 - r * np.sin(PHIS)) / 2], -1)
    r_uv = np.hypot(2 * uv[:, 0] - 1, 1 - 2 * uv[:, 1])  # r after rounding to uv
    d, valid = proj.uv_to_dir(uv)
    assert valid.all()
    want = 2 * np.arccos(r_uv) if name == "mirror_ball" else np.pi * (1 - r_uv)
    # the angle from −F is a difference of O(1) quantities: 1e-3 relative (mirror ball:
    # √(1 − r²) of a uv-rounded r, 2e-16/1e-12 relative, halved by the square root)
    assert np.abs(angle(d, (0, 0, -1)) / want - 1).max() <= 1e-3
    uv2 = proj.dir_to_uv(d)
    assert np.abs(np.hypot(2 * uv2[:, 0] - 1, 1 - 2 * uv2[:, 1]) - r_uv).max() <= 1e-15


@pytest.mark.parametrize("name", ["mirror_ball", "angular"])
def test_disk_minus_f_and_centre(name):
    proj = projections.get(name)
    for d in [(0, 0, -1), (-0.0, 0, -1), (0, -0.0, -1), (-0.0, -0.0, -5)]:
        for dt in (np.float64, np.float32):
            uv = proj.dir_to_uv(np.array(d, dtype=dt))
            assert uv[0] == 1.0 and uv[1] == 0.5  # azimuth 0 by atan2(0, 0) = 0
    for dt in (np.float64, np.float32):
        with np.errstate(all="raise"):  # r = 0 must not divide by zero
            d, valid = proj.uv_to_dir(np.array([0.5, 0.5], dtype=dt))
        assert valid and d.tolist() == [0.0, 0.0, 1.0]  # F exactly
    # the whole rim is −F
    rim = np.stack([(1 + np.cos(PHIS)) / 2, (1 - np.sin(PHIS)) / 2], -1)
    d, valid = proj.uv_to_dir(rim)
    assert angle(d, (0, 0, -1)).max() <= 1e-7  # r of a rounded rim point is 1 ± 1e-16:
    # mirror ball √(1 − r²) ≤ 2e-8 ⇒ ≤ 4e-8 rad; angular π·1e-16


# -- dual paraboloid (§2.5) --------------------------------------------------------------------
def _halves(uv):
    """(front?, a, b) of dual-paraboloid uv (§2.5 local coordinates)."""
    back = uv[..., 0] >= 0.5
    up = np.where(back, 2 * uv[..., 0] - 1, 2 * uv[..., 0])
    return ~back, 2 * up - 1, 1 - 2 * uv[..., 1]


def test_paraboloid_horizon_probes():
    proj = projections.get("dual_paraboloid")
    ring = np.stack([np.cos(PHIS), np.sin(PHIS)], -1)
    res = {}
    for z in (0.0, -0.0, 1e-12, -1e-12):
        d = unit(np.concatenate([ring, np.full((len(PHIS), 1), z)], -1))
        front, a, b = _halves(proj.dir_to_uv(d))
        assert (front == (z >= 0)).all()  # z = 0 (and −0) belongs to the front half
        assert np.abs(np.hypot(a, b) - 1).max() <= 1e-11  # on the rim, per half
        res[z] = (a, b)
    # across the seam: front (a, b) ≡ back (−a, b)
    assert np.abs(res[1e-12][0] + res[-1e-12][0]).max() <= 1e-11
    assert np.abs(res[1e-12][1] - res[-1e-12][1]).max() <= 1e-11


def test_paraboloid_rim_identification():
    """Equator points: uv_to_dir(front (a, b)) = uv_to_dir(back (−a, b)) = d."""
    proj = projections.get("dual_paraboloid")
    phi = np.concatenate([PHIS, [0, np.pi / 2, np.pi, 3 * np.pi / 2]])  # incl. ±X, ±Y
    a, b = np.cos(phi), np.sin(phi)
    front = np.stack([(1 + a) / 4, (1 - b) / 2], -1)
    back = np.stack([(1 - a) / 4 + 0.5, (1 - b) / 2], -1)
    want = np.stack([a, b, 0 * a], -1)
    for uv in (front, back):
        d, valid = proj.uv_to_dir(uv)
        assert angle(d, want).max() <= 1e-15
        assert valid[-4:].all()  # ±X, ±Y: r = 1 exactly (others: r = 1 ± 1 ulp)
    assert proj.dir_to_uv([0, 0, 1]).tolist() == [0.25, 0.5]
    assert proj.dir_to_uv([0, 0, -1]).tolist() == [0.75, 0.5]


# -- octahedral (§2.6) -------------------------------------------------------------------------
def spec_octahedral_uv(d):
    x, y, z = unit(d).T
    ell = np.abs(x) + np.abs(y) + np.abs(z)
    p, q = x / ell, z / ell
    lower = y < 0
    p, q = (
        np.where(lower, (1 - np.abs(q)) * sigma(p), p),
        np.where(lower, (1 - np.abs(p)) * sigma(q), q),
    )
    return np.stack([(p + 1) / 2, (q + 1) / 2], -1)


def test_octahedral_minus_y_and_corners():
    proj = projections.get("octahedral")
    for d in [(0, -1, 0), (-0.0, -1, -0.0), (0.0, -3, -0.0)]:
        uv = proj.dir_to_uv(np.array(d))
        assert uv.tolist() == [1.0, 1.0]  # σ(0) = +1 on both axes: the (1, 1) corner
    d, valid = proj.uv_to_dir(np.array([[0, 0], [1, 0], [0, 1], [1, 1.0]]))
    assert valid.all() and angle(d, (0, -1, 0)).max() <= 1e-15


def test_octahedral_horizon_both_sides():
    proj = projections.get("octahedral")
    ring = np.stack([np.cos(PHIS), 0 * PHIS, np.sin(PHIS)], -1)
    uvs = {}
    for y in (1e-12, -1e-12, 0.0, -0.0):
        d = unit(ring + np.array([0, y, 0]))
        uv = proj.dir_to_uv(d)
        p, q = 2 * uv[:, 0] - 1, 2 * uv[:, 1] - 1
        assert np.abs(np.abs(p) + np.abs(q) - 1).max() <= 1e-11  # on the diamond
        assert np.abs(uv - spec_octahedral_uv(d)).max() <= 1e-15
        uvs[y] = uv
    assert np.abs(uvs[1e-12] - uvs[-1e-12]).max() <= 1e-11  # continuous across it


def test_octahedral_sigma_zero_decides():
    """Lower-hemisphere directions with x = 0 or z = 0 (either sign of zero): σ(0) = +1."""
    proj = projections.get("octahedral")
    n = 8
    for zero in (0.0, -0.0):
        for s in (0.3, -0.3, 2.0, -2.0):
            for d in ((zero, -1.0, s), (s, -1.0, zero)):
                uv = proj.dir_to_uv(np.array(d))
                want = spec_octahedral_uv(np.array([d]))[0]
                assert np.abs(uv - want).max() <= 1e-15, (d, uv, want)
                if d[0] == 0:  # x = ±0: p = 1 − |q'| > 0, the right half
                    assert uv[0] > 0.5 and uv[1] in (0.0, 1.0)
                else:  # z = ±0: q = 1 − |p'| > 0, the lower half of the image
                    assert uv[1] > 0.5 and uv[0] in (0.0, 1.0)
                # the texel σ(0) = +1 picks (§1.2 nearest texel) lies on the chosen side
                # and within one local spacing of d (nearest-texel rounding ≤ √2/2)
                i, j = nearest_texel(uv[0], n), nearest_texel(uv[1], n)
                assert (i >= n // 2) if d[0] == 0 else (j >= n // 2)
                back = proj.uv_to_dir((np.array([i, j]) + 0.5) / n)[0]
                assert angle(back, unit(d)) <= spacing(proj, (n, n))[j, i]
    # identical uv for both signs of zero
    for s in (0.3, -2.0):
        assert proj.dir_to_uv([0.0, -1, s]).tolist() == proj.dir_to_uv([-0.0, -1, s]).tolist()
        assert proj.dir_to_uv([s, -1, 0.0]).tolist() == proj.dir_to_uv([s, -1, -0.0]).tolist()


def test_octahedral_outer_edge_identification():
    """(0, v) ≡ (0, 1 − v), (1, v) ≡ (1, 1 − v), (u, 0) ≡ (1 − u, 0), (u, 1) ≡ (1 − u, 1)."""
    proj = projections.get("octahedral")
    t = np.linspace(0, 1, 41)
    for side in (0.0, 1.0):
        for a, b in [
            (np.stack([0 * t + side, t], -1), np.stack([0 * t + side, 1 - t], -1)),
            (np.stack([t, 0 * t + side], -1), np.stack([1 - t, 0 * t + side], -1)),
        ]:
            assert angle(proj.uv_to_dir(a)[0], proj.uv_to_dir(b)[0]).max() <= 1e-15
    # texel centres next to the outer edges round-trip to themselves
    n = 16
    c = (np.arange(n) + 0.5) / n
    edge = np.concatenate(
        [
            np.stack([0 * c + c[0], c], -1),
            np.stack([0 * c + c[-1], c], -1),
            np.stack([c, 0 * c + c[0]], -1),
            np.stack([c, 0 * c + c[-1]], -1),
        ]
    )
    uv2 = proj.dir_to_uv(proj.uv_to_dir(edge)[0])
    assert np.abs(uv2 - edge).max() * n <= 1e-9


# -- wrap rule: padded atlases ------------------------------------------------------------------
PAD = 2


def spacing(proj, shape):
    """Local texel spacing (rad): max angle to the in-image neighbours (same face)."""
    d, valid = proj.texel_dirs(shape)
    sp = np.zeros(shape)
    nd = len(shape)
    for ax in (nd - 2, nd - 1):
        m = shape[ax]
        lo = [slice(None)] * nd
        hi = [slice(None)] * nd
        lo[ax], hi[ax] = slice(0, m - 1), slice(1, m)
        lo, hi = tuple(lo), tuple(hi)
        ang = np.where(valid[lo] & valid[hi], angle(d[lo], d[hi]), 0.0)
        sp[lo] = np.maximum(sp[lo], ang)
        sp[hi] = np.maximum(sp[hi], ang)
    return sp


CUBE_FROM_AB = [
    lambda a, b: (1 + 0 * a, -b, -a),
    lambda a, b: (-1 + 0 * a, -b, a),
    lambda a, b: (a, 1 + 0 * a, b),
    lambda a, b: (a, -1 + 0 * a, -b),
    lambda a, b: (a, -b, 1 + 0 * a),
    lambda a, b: (-a, -b, -1 + 0 * a),
]


def _ext_image(proj, shape, src, ii, jj):
    """Single images whose uv_to_dir extends naturally beyond [0, 1]²: lat-long (θ < 0 or
    > π continues across the pole at λ + π; λ periodic), dual paraboloid (each half's
    stereographic formula continues past its rim onto the other hemisphere)."""
    h, w = shape
    return proj.uv_to_dir(np.stack([(ii + 0.5) / w, (jj + 0.5) / h], -1))[0]


def _ext_octahedral(proj, shape, src, ii, jj):
    """The §2.6 mirrored fold applied to the continuous position: p > 1 → (2 − p, −q) …"""
    n = shape[0]
    p, q = 2 * (ii + 0.5) / n - 1, 2 * (jj + 0.5) / n - 1
    for _ in range(2):
        p, q = np.where(p > 1, 2 - p, np.where(p < -1, -2 - p, p)), np.where(np.abs(p) > 1, -q, q)
        q, p = np.where(q > 1, 2 - q, np.where(q < -1, -2 - q, q)), np.where(np.abs(q) > 1, -p, p)
    return proj.uv_to_dir(np.stack([(p + 1) / 2, (q + 1) / 2], -1))[0]


def _ext_cube(proj, shape, src, ii, jj):
    """The face's own plane extended past its edges (§2.2 (f, s, t) → dir table)."""
    f, n = src[0], shape[1]
    a, b = 2 * (ii + 0.5) / n - 1, 2 * (jj + 0.5) / n - 1
    return unit(np.stack(CUBE_FROM_AB[f](a, b), -1))


# Atlas position → direction it stands for (None: no filtering across the rim, §2.3/2.4)
EXTENDED = {
    "latlong": _ext_image,
    "cubemap": _ext_cube,
    "mirror_ball": None,
    "angular": None,
    "dual_paraboloid": _ext_image,
    "octahedral": _ext_octahedral,
}
# Bound on angle(extended position, source texel) in local spacings:
#  lat-long, octahedral: the rules map texel centres onto texel centres — exact (1e-9);
#  cube: the neighbour face's texel in the same row/column (as ARB_seamless_cube_map) vs
#        the extended plane differ along the edge by β·δ/2 (δ = pad depth ≤ 3/N), i.e. up
#        to 1.5 texels at depth 2 next to a cube corner, plus the corner pads' nearest-texel
#        rounding: 2 (measured 1.48 at N = 256);
#  dual paraboloid: nearest texel of the other half (≤ √2/2) plus, where that centre is
#        just outside its disk, the nearest valid texel: 1.5 (measured 0.99).
WRAP_BOUND = {
    "latlong": 1e-9,
    "cubemap": 2.0,
    "mirror_ball": None,
    "angular": None,
    "dual_paraboloid": 1.5,
    "octahedral": 1e-9,
}


def _cube_region(d):
    """§2.2 face of directions (ties X before Y before Z, ≥ 0 → positive)."""
    ax = np.abs(d)
    axis = np.where(
        (ax[..., 0] >= ax[..., 1]) & (ax[..., 0] >= ax[..., 2]),
        0,
        np.where(ax[..., 1] >= ax[..., 2], 1, 2),
    )
    comp = np.take_along_axis(d, axis[..., None], -1)[..., 0]
    return 2 * axis + (comp < 0)


# Which part of the image a direction belongs to by the spec, and which part a source
# texel (flat index) lies in: a pad/outside texel must read from the part its extended
# position belongs to (cube: the adjacent face, not a clamped copy of its own edge;
# paraboloid: the other half).  Clamping would pass the distance bounds above at depth 1
# (a clamped copy is only one texel off), so this is tested separately.
REGIONS = {
    "latlong": None,
    "cubemap": (_cube_region, lambda shape, idx: idx // (shape[1] * shape[2])),
    "mirror_ball": None,
    "angular": None,
    "dual_paraboloid": (
        lambda d: (d[..., 2] < 0).astype(int),  # z ≥ 0: front (left) half
        lambda shape, idx: (idx % shape[1] >= shape[0]).astype(int),
    ),
    "octahedral": None,
}


@pytest.mark.parametrize("name", NAMES)
def test_wrap_reads_the_right_region(name):
    proj = projections.get(name)
    if REGIONS[name] is None:
        pytest.skip(f"{name} is one image region (no faces or halves): not applicable")
    region_of_dir, region_of_texel = REGIONS[name]
    for shape in _wrap_shapes(proj):
        rd = _readable(proj, shape)
        for src, idx, ii, jj in _tiles(proj, shape):
            ext = EXTENDED[name](proj, shape, src, ii, jj)
            read = _tile_of(proj, shape, src, rd)
            got, want = region_of_texel(shape, idx), region_of_dir(ext)
            assert np.array_equal(got[read], want[read]), shape  # (texels never read: none)


def _tiles(proj, shape):
    """Atlas tiles: each verbatim block plus its ``PAD`` margin, with the source-texel
    indices (ii, jj) relative to the block's source image (may be outside it)."""
    idx = proj.atlas_index(shape, PAD)
    for src, (rs, cs) in proj.atlas_blocks(shape, PAD):
        r0, r1 = rs.start - PAD, rs.stop + PAD
        c0, c1 = cs.start - PAD, cs.stop + PAD
        jj, ii = np.meshgrid(np.arange(r1 - r0) - PAD, np.arange(c1 - c0) - PAD, indexing="ij")
        yield src, idx[r0:r1, c0:c1], ii, jj


def _tile_of(proj, shape, src, atlas_array):
    """The part of an atlas-shaped array under the tile of block ``src``
    (:func:`_tiles`)."""
    rs, cs = next(dst for s_, dst in proj.atlas_blocks(shape, PAD) if s_ == src)
    return atlas_array[rs.start - PAD : rs.stop + PAD, cs.start - PAD : cs.stop + PAD]


def _wrap_shapes(proj):
    return allowed_shapes(proj, (4, 8, 16, 33))


def _readable(proj, shape):
    """Atlas texels a kernel of radius PAD around a point of the valid domain can touch:
    all of them, except for the disk maps, whose atlas is only filled out to PAD + 1
    texels beyond the rim (farther texels are never read): the mirror ball / angular
    map's disk, and either half's disk of the dual paraboloid."""
    ash = tuple(proj.atlas_shape(shape, PAD))
    if proj.name == "dual_paraboloid":
        n = shape[0]
        aj, ai = np.meshgrid(np.arange(ash[0]) - PAD, np.arange(ash[1]) - PAD, indexing="ij")
        c, r = (n - 1) / 2, n / 2 + PAD + 1
        return (np.hypot(ai - c, aj - c) <= r) | (np.hypot(ai - n - c, aj - c) <= r)
    if proj.name not in ("mirror_ball", "angular"):
        return np.ones(ash, dtype=bool)
    n = shape[0]
    aj, ai = np.meshgrid(np.arange(ash[0]) - PAD, np.arange(ash[1]) - PAD, indexing="ij")
    return np.hypot(ai - (n - 1) / 2, aj - (n - 1) / 2) <= n / 2 + PAD + 1


@pytest.mark.parametrize("name", NAMES)
def test_atlas_index_reads_valid_texels(name):
    proj = projections.get(name)
    for shape in _wrap_shapes(proj):
        idx = proj.atlas_index(shape, PAD)
        rd = _readable(proj, shape)
        assert idx.shape == tuple(proj.atlas_shape(shape, PAD)) and idx.dtype == np.int64
        assert (idx[rd] >= 0).all() and (idx < np.prod(shape)).all()  # every pad has data
        assert proj.valid_mask(shape).ravel()[idx[rd]].all()


@pytest.mark.parametrize("name", NAMES)
def test_atlas_blocks_match_atlas_index(name):
    """Verbatim blocks sit inside the atlas, do not overlap, cover every texel once, and
    agree with atlas_index at every valid texel (which reads itself)."""
    proj = projections.get(name)
    for shape in _wrap_shapes(proj):
        idx = proj.atlas_index(shape, PAD)
        own = np.arange(int(np.prod(shape))).reshape(shape)
        valid = proj.valid_mask(shape)
        hits = np.zeros(idx.shape, dtype=int)
        covered = np.zeros(shape, dtype=int)
        for src, dst in proj.atlas_blocks(shape, PAD):
            hits[dst] += 1
            covered[src] += 1
            ok = valid[src]
            assert np.array_equal(idx[dst][ok], own[src][ok])
        assert hits.max() == 1 and (covered == 1).all()


@pytest.mark.parametrize("name", NAMES)
def test_texel_centres_map_to_their_own_atlas_texel(name):
    proj = projections.get(name)
    for shape in _wrap_shapes(proj):
        idx = proj.atlas_index(shape, PAD)
        uv = proj.texel_uv(shape)
        valid = proj.valid_mask(shape)
        xy = proj.uv_to_atlas_xy(uv, shape, PAD)
        assert np.abs(xy - np.round(xy)).max() <= 1e-9  # integer = texel centre (cv2)
        ij = np.round(xy).astype(int)
        own = np.arange(int(np.prod(shape))).reshape(shape)
        assert np.array_equal(idx[ij[..., 1], ij[..., 0]][valid], own[valid])


@pytest.mark.parametrize("name", NAMES)
def test_wrap_extended_positions(name):
    """Each atlas texel reads a source texel at the direction its extended position
    stands for (no jump across any seam); bound in local spacings (WRAP_BOUND)."""
    proj = projections.get(name)
    if EXTENDED[name] is None:
        pytest.skip("disk map: no filtering across the rim, not applicable (see the disk tests)")
    for shape in _wrap_shapes(proj):
        if name == "latlong" and shape[1] % 2:
            continue  # odd W: rows clamp (test_latlong_odd_width_clamps_rows)
        d, _ = proj.texel_dirs(shape)
        d = d.reshape(-1, 3)
        sp = spacing(proj, shape).ravel()
        rd = _readable(proj, shape)
        for src, idx, ii, jj in _tiles(proj, shape):
            ext = EXTENDED[name](proj, shape, src, ii, jj)
            read = _tile_of(proj, shape, src, rd)  # (texels never read: no data)
            ratio = angle(ext[read], d[idx[read]]) / sp[idx[read]]
            assert ratio.max() <= WRAP_BOUND[name], (shape, ratio.max())


@pytest.mark.parametrize("name", NAMES)
def test_wrap_seam_neighbours_are_one_texel_apart(name):
    """Adjacent atlas texels where one is a valid image texel and the other is not (the
    step across a seam a bilinear footprint takes) read source texels ≤ 1.5 local
    spacings apart: 1 across an edge (§2.2.1: cross edges are one texel apart), √2 where
    the other side's nearest texel is diagonal (paraboloid rim)."""
    proj = projections.get(name)
    if EXTENDED[name] is None:
        pytest.skip("disk map: no filtering across the rim, so no seam neighbours (not applicable)")
    for shape in _wrap_shapes(proj):
        d, valid = proj.texel_dirs(shape)
        d, valid = d.reshape(-1, 3), valid.ravel()
        sp = spacing(proj, shape).ravel()
        n_pairs = 0
        rd = _readable(proj, shape)
        for src, idx, ii, jj in _tiles(proj, shape):
            read = _tile_of(proj, shape, src, rd)  # pairs with a texel never read: none
            h, w = ii.shape
            inside = (ii >= 0) & (jj >= 0) & (ii < w - 2 * PAD) & (jj < h - 2 * PAD)
            inside &= valid[idx]
            for ax in (0, 1):
                lo = [slice(None)] * 2
                hi = [slice(None)] * 2
                lo[ax], hi[ax] = slice(0, -1), slice(1, None)
                lo, hi = tuple(lo), tuple(hi)
                cross = (inside[lo] ^ inside[hi]) & read[lo] & read[hi]
                a, b = idx[lo][cross], idx[hi][cross]
                ratio = angle(d[a], d[b]) / np.maximum(sp[a], sp[b])
                assert ratio.max() <= 1.5, (shape, ratio.max())
                n_pairs += cross.sum()
        assert n_pairs > 0


def test_latlong_pole_and_column_wrap_indices():
    """§2.1: columns periodic; across the pole row −1 continues as row 0 at i + W/2."""
    proj = projections.get("latlong")
    h, w = 8, 16
    idx = proj.atlas_index((h, w), PAD)
    at = lambda j, i: idx[j + PAD, i + PAD]  # noqa: E731 — image (j, i) → atlas entry
    for i in range(-PAD, w + PAD):
        assert at(4, i) == 4 * w + i % w
        assert at(-1, i) == 0 * w + (i + w // 2) % w
        assert at(-2, i) == 1 * w + (i + w // 2) % w
        assert at(h, i) == (h - 1) * w + (i + w // 2) % w


def test_latlong_odd_width_clamps_rows():
    """W odd has no texel at i + W/2: rows clamp (the OIIO/Mitsuba rule), columns wrap."""
    proj = projections.get("latlong")
    h, w = 5, 9
    idx = proj.atlas_index((h, w), PAD)
    for j in range(-PAD, h + PAD):
        for i in range(-PAD, w + PAD):
            assert idx[j + PAD, i + PAD] == min(max(j, 0), h - 1) * w + i % w
    clamp = type(proj)(pole_aware=False)
    idx = clamp.atlas_index((8, 16), PAD)
    assert idx[0, PAD + 3] == 0 * 16 + 3 and idx[-1, PAD + 3] == 7 * 16 + 3


@pytest.mark.parametrize("name", ["mirror_ball", "angular"])
def test_disk_outside_texels_read_the_nearest_valid_texel(name):
    """No filtering across the rim: texels outside the disk (and pads) that a kernel of
    radius PAD around any point of the disk can touch — those within PAD + 1 texels of
    the rim — read the valid texel nearest in the image (brute force; ties allowed).
    Texels farther out are never read by a sampler; they must not read anything."""
    proj = projections.get(name)
    for n in (8, 9, 16, 64):
        idx, wt = proj.atlas_taps((n, n), PAD)
        heavy = np.take_along_axis(idx, wt.argmax(-1)[..., None], -1)[..., 0]
        valid = proj.valid_mask((n, n))
        vj, vi = np.nonzero(valid)
        m = n + 2 * PAD
        aj, ai = np.meshgrid(np.arange(m) - PAD, np.arange(m) - PAD, indexing="ij")
        d2 = (aj[..., None] - vj) ** 2 + (ai[..., None] - vi) ** 2
        best = d2.min(-1)
        c = (n - 1) / 2
        band = np.hypot(ai - c, aj - c) <= n / 2 + PAD + 1
        rj, ri = np.divmod(heavy, n)
        assert valid[rj, ri][band].all()
        assert np.array_equal(((aj - rj) ** 2 + (ai - ri) ** 2)[band], best[band])
        # beyond the band: no weight (reads 0), or a verbatim copy of the image texel
        far = ~band & (wt.max(-1) > 0)
        inside = (ai >= 0) & (ai < n) & (aj >= 0) & (aj < n)
        assert np.all(inside[far])


# Nearest atlas texel of a direction → the source texel it reads, in local spacings.
# Rounding to the nearest centre is ≤ √2/2 of a texel; with the map's distortion across a
# texel and across seams 1.25 (measured ≤ 1.03).  Paraboloid: the other half's texel
# read across the rim (measured ≤ 1.54 at N = 64): 2.  Mirror ball / angular: outside the
# disk the nearest valid texel is read by design, so only valid atlas texels are checked;
# the mirror ball's rim texel reaches to −F, 2√(2/N) away, against an inner neighbour
# 2(√(6/N) − √(2/N)) away (ratio 1.37, diagonally ~2): 2.5.
NEAREST_BOUND = {
    "latlong": (1.25, False),
    "cubemap": (1.25, False),
    "mirror_ball": (2.5, True),
    "angular": (1.25, True),
    "dual_paraboloid": (2.0, False),
    "octahedral": (1.25, False),
}


@pytest.mark.parametrize("name", NAMES)
def test_dir_to_atlas_xy(name):
    proj = projections.get(name)
    rng = np.random.default_rng(12)
    dirs = unit(np.concatenate([rng.normal(size=(20_000, 3)), unit(PROBES[name])]))
    bound, only_valid = NEAREST_BOUND[name]
    for shape in allowed_shapes(proj, (8, 16, 64)):
        idx = proj.atlas_index(shape, PAD)
        ha, wa = idx.shape
        ref = proj.uv_to_atlas_xy(proj.dir_to_uv(dirs), shape, PAD)
        for trusted in (False, True):
            xy = proj.dir_to_atlas_xy(dirs, shape, PAD, trusted=trusted)
            diff = np.abs(xy - ref)
            if name == "latlong":  # u = 0 ≡ 1 may land on either end
                diff[:, 0] = np.minimum(diff[:, 0], np.abs(diff[:, 0] - shape[1]))
            assert diff.max() <= 1e-9, (shape, trusted)
            # float32 directions: float32 arithmetic on xy (≤ 1e-6 of the atlas size),
            # against float64 on the same (rounded) directions: a rounded near-tie may
            # change the cube face, which is not an arithmetic error
            d32in = dirs.astype(np.float32)
            ref32 = proj.uv_to_atlas_xy(proj.dir_to_uv(d32in.astype(np.float64)), shape, PAD)
            xy32 = proj.dir_to_atlas_xy(d32in, shape, PAD, trusted=trusted)
            d32 = np.abs(xy32 - ref32)
            if name == "latlong":
                d32[:, 0] = np.minimum(d32[:, 0], np.abs(d32[:, 0] - shape[1]))
            assert d32.max() <= 1e-6 * max(ha, wa) + 1e-5, (shape, trusted, d32.max())
        ij = np.round(ref).astype(int)
        assert (ij >= 0).all() and (ij[:, 0] < wa).all() and (ij[:, 1] < ha).all()
        src = idx[ij[:, 1], ij[:, 0]]
        tex, valid = proj.texel_dirs(shape)
        tex, valid = tex.reshape(-1, 3), valid.ravel()
        assert valid[src].all()
        keep = np.ones(len(dirs), dtype=bool)
        if only_valid:
            own = proj.uv_to_atlas_xy(proj.texel_uv(shape), shape, PAD)
            own_ij = np.round(own).astype(int)[valid.reshape(shape)]
            ok = np.zeros((ha, wa), dtype=bool)
            ok[own_ij[:, 1], own_ij[:, 0]] = True
            keep = ok[ij[:, 1], ij[:, 0]]
        sp = spacing(proj, shape).ravel()
        ratio = angle(dirs[keep], tex[src[keep]]) / sp[src[keep]]
        assert ratio.max() <= bound, (shape, ratio.max())


# Refined wrap rule (atlas_taps): pads interpolate the far side at the exact extended
# position.  Bound on angle(extended position, normalised Σ w·d) in local spacings of
# the heaviest tap: single-tap rules (lat-long, octahedral) exact; cube: bilinear on the
# neighbour face, clamped to that face's grid next to a cube corner (≤ ½ texel; measured
# 0.49 at N = 128): 0.75; paraboloid: bilinear over the other half's valid texels only,
# renormalised where its footprint straddles that disk's rim (measured 0.76 at N = 128): 1.
TAPS_BOUND = {
    "latlong": 1e-9,
    "cubemap": 0.75,
    "mirror_ball": None,
    "angular": None,
    "dual_paraboloid": 1.0,
    "octahedral": 1e-9,
}


@pytest.mark.parametrize("name", NAMES)
def test_atlas_taps(name):
    proj = projections.get(name)
    if not hasattr(proj, "atlas_taps"):
        pytest.skip("no atlas_taps")
    assert name in TAPS_BOUND
    for shape in _wrap_shapes(proj):
        idx, wt = proj.atlas_taps(shape, PAD)
        ash = tuple(proj.atlas_shape(shape, PAD))
        assert idx.shape[:2] == ash and wt.shape == idx.shape
        d, valid = proj.texel_dirs(shape)
        d, valid = d.reshape(-1, 3), valid.ravel()
        rd = _readable(proj, shape)
        assert (idx[rd] >= 0).all() and (idx < valid.size).all()
        assert (wt >= 0).all() and np.abs(wt[rd].sum(-1) - 1).max() <= 1e-6  # float32 weights
        idx = np.where(rd[..., None], idx, np.maximum(idx, 0))  # unread texels: any index
        assert valid[idx[(wt > 0) & rd[..., None]]].all()  # only valid texels carry weight
        # verbatim part: a valid image texel is its own single tap
        own = np.arange(valid.size).reshape(shape)
        for src, dst in proj.atlas_blocks(shape, PAD):
            ok = proj.valid_mask(shape)[src]
            heavy = np.take_along_axis(idx[dst], wt[dst].argmax(-1)[..., None], -1)[..., 0]
            assert np.array_equal(heavy[ok], own[src][ok])
            assert np.all(wt[dst].max(-1)[ok] == 1.0)
        if TAPS_BOUND[name] is None:
            continue
        sp = spacing(proj, shape).ravel()
        for src, _, ii, jj in _tiles(proj, shape):
            sl = next(dst for s_, dst in proj.atlas_blocks(shape, PAD) if s_ == src)
            rs = slice(sl[0].start - PAD, sl[0].stop + PAD)
            cs = slice(sl[1].start - PAD, sl[1].stop + PAD)
            read = rd[rs, cs]  # (texels never read carry no taps)
            ti, tw = idx[rs, cs][read], wt[rs, cs][read]
            mean = unit((tw[..., None] * d[ti]).sum(-2))
            heavy = np.take_along_axis(ti, tw.argmax(-1)[..., None], -1)[..., 0]
            ext = EXTENDED[name](proj, shape, src, ii, jj)[read]
            ratio = angle(ext, mean) / sp[heavy]
            assert ratio.max() <= TAPS_BOUND[name], (shape, ratio.max())
