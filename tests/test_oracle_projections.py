"""The geometry oracle (tests/oracle_projections.py) and envmap.projections check each
other: labelled axes (values written here from the conventions' axis lists), random
directions and uv, densities, valid masks and texel solid angles agree to ~1e-12; the
oracle's render equals probes_synth's (which uses envmap's geometry) to float32 rounding.
"""

from __future__ import annotations

import numpy as np
import pytest
from oracle_projections import ORACLES, rect_disk_area, rect_disk_integral
from oracle_projections import render as oracle_render

import envmap
import probes_synth as ps

NAMES = ["latlong", "cubemap", "mirror_ball", "angular", "dual_paraboloid", "octahedral"]
# every agreement below measured ≤ 3.2e-13 (the mirror ball's rim solid angles; all
# else ≤ 4e-15, a few ulps); 1e-12 leaves 3× margin and still catches any formula slip
TOL = 1e-12

R = np.sqrt(0.5)  # sin 45°: the mirror ball's radius of the horizon directions

# (direction, uv) written from the axis lists of the conventions (§2.1 … §2.6)
AXES = {
    "latlong": [
        ((0, 0, 1), (0.5, 0.5)),
        ((1, 0, 0), (0.25, 0.5)),
        ((-1, 0, 0), (0.75, 0.5)),
        ((0, 0, -1), (0.0, 0.5)),  # the seam: u = 0 ≡ 1
        ((0, 1, 0), (0.5, 0.0)),  # poles: u = 0.5 explicitly
        ((0, -1, 0), (0.5, 1.0)),
        ((1, 1, 0), (0.25, 0.25)),
    ],
    "mirror_ball": [
        ((0, 0, 1), (0.5, 0.5)),
        ((1, 0, 0), ((1 + R) / 2, 0.5)),
        ((-1, 0, 0), ((1 - R) / 2, 0.5)),
        ((0, 1, 0), (0.5, (1 - R) / 2)),
        ((0, -1, 0), (0.5, (1 + R) / 2)),
        ((0, 0, -1), (1.0, 0.5)),  # −F: the rim, azimuth 0 by convention
    ],
    "angular": [
        ((0, 0, 1), (0.5, 0.5)),
        ((1, 0, 0), (0.75, 0.5)),
        ((-1, 0, 0), (0.25, 0.5)),
        ((0, 1, 0), (0.5, 0.25)),
        ((0, -1, 0), (0.5, 0.75)),
        ((0, 0, -1), (1.0, 0.5)),
    ],
    "dual_paraboloid": [
        ((0, 0, 1), (0.25, 0.5)),
        ((0, 0, -1), (0.75, 0.5)),
        ((1, 0, 0), (0.5, 0.5)),  # the shared edge of both disks
        ((-1, 0, 0), (0.0, 0.5)),  # z = 0 belongs to the front half
        ((0, 1, 0), (0.25, 0.0)),
        ((0, -1, 0), (0.25, 1.0)),
    ],
    "octahedral": [
        ((0, 1, 0), (0.5, 0.5)),
        ((1, 0, 0), (1.0, 0.5)),
        ((-1, 0, 0), (0.0, 0.5)),
        ((0, 0, 1), (0.5, 1.0)),
        ((0, 0, -1), (0.5, 0.0)),
        ((0, -1, 0), (1.0, 1.0)),  # all four corners; σ(0) = +1 picks (1, 1)
        ((1, 1, 1), (2 / 3, 2 / 3)),  # (p, q) = (1/3, 1/3) in the upper diamond
    ],
}
# cube faces in the order +X −X +Y −Y +Z −Z: (major axis, s-increasing, t-increasing)
# directions, read off the OpenGL selection table (§2.2)
CUBE_FACES = [
    ((1, 0, 0), (0, 0, -1), (0, -1, 0)),
    ((-1, 0, 0), (0, 0, 1), (0, -1, 0)),
    ((0, 1, 0), (1, 0, 0), (0, 0, 1)),
    ((0, -1, 0), (1, 0, 0), (0, 0, -1)),
    ((0, 0, 1), (1, 0, 0), (0, -1, 0)),
    ((0, 0, -1), (-1, 0, 0), (0, -1, 0)),
]
AXES["cubemap"] = [
    pair
    for f, (m, s, t) in enumerate(CUBE_FACES)
    for pair in (
        (m, ((f + 0.5) / 6, 0.5)),  # face centre
        (tuple(np.add(m, np.multiply(0.5, s))), ((f + 0.75) / 6, 0.5)),  # s = 3/4
        (tuple(np.add(m, np.multiply(0.5, t))), ((f + 0.5) / 6, 0.75)),  # t = 3/4
    )
]


def _unit(d):
    d = np.asarray(d, dtype=np.float64)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def _wrap_du(name, du):
    """u differences modulo the lat-long's period (the seam −F is u = 0 ≡ 1)."""
    return (du + 0.5) % 1.0 - 0.5 if name == "latlong" else du


@pytest.mark.parametrize("name", NAMES)
def test_labelled_axes(name):
    o, p = ORACLES[name], envmap.projections.get(name)
    d = _unit([a for a, _ in AXES[name]])
    want = np.array([uv for _, uv in AXES[name]], dtype=np.float64)
    for side in (o.dir_to_uv(d), p.dir_to_uv(d)):
        err = np.abs(side - want)
        err[:, 0] = np.abs(_wrap_du(name, side[:, 0] - want[:, 0]))
        assert err.max() <= TOL, (name, side, want)
    # and back: uv → dir at the labelled uv (disk rims: −F from every rim point)
    for side in (o.uv_to_dir(want), p.uv_to_dir(want)):
        got = _unit(side[0])
        assert side[1].all() and np.abs(got - d).max() <= 1e-12, (name, got, d)


@pytest.mark.parametrize("name", NAMES)
def test_random_directions_and_uv_agree(name):
    o, p = ORACLES[name], envmap.projections.get(name)
    rng = np.random.default_rng(7)
    d = _unit(rng.normal(size=(20_000, 3)))
    uo, ue = o.dir_to_uv(d), p.dir_to_uv(d)
    assert np.abs(uo - ue).max() <= TOL
    # the oracle's own round trip dir → uv → dir (§2: ≤ 1e-12)
    assert np.abs(_unit(o.uv_to_dir(uo)[0]) - d).max() <= TOL
    uv = rng.random((20_000, 2))
    (do, vo), (de, ve) = o.uv_to_dir(uv), p.uv_to_dir(uv)
    assert np.array_equal(vo, ve)
    assert vo.mean() > 0.39  # the dual paraboloid's disks cover π/4 of the image
    assert np.abs(_unit(do) - de)[vo].max() <= TOL
    dens_o, dens_e = o.density(uv), p.uv_density(uv)
    assert np.abs(dens_o - dens_e).max() <= TOL * dens_e.max()
    assert np.all(dens_o[~vo] == 0)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("size", [8, 64])
def test_texel_solid_angles_agree(name, size):
    o, p = ORACLES[name], envmap.projections.get(name)
    shape = p.shape(size)
    om_o, om_e = o.solid_angle(shape), p.texel_solid_angle(shape)
    assert om_o.shape == om_e.shape
    assert abs(om_o.sum() - 4 * np.pi) <= TOL  # measured ≤ 3.6e-15
    assert np.abs(om_o - om_e).max() <= TOL * om_e.max()
    assert np.array_equal(o.valid(shape), p.valid_mask(shape))


@pytest.mark.parametrize("name", NAMES)
def test_oracle_solid_angles_are_the_integral_of_its_density(name):
    """Brute force inside the oracle: a 32 × 32 midpoint rule of its density over each
    texel of an 8-texel-high map gives its exact texel solid angles.  Relative error
    (to the largest texel), measured: mirror ball 1.4e-3 and dual paraboloid 3.8e-4 (rim
    texels: the density jumps to 0 at the rim, an O(1/32) error there), octahedral
    1.2e-4 (the folds' kinks), the others ≤ 1.7e-5; bounds ≈ 1.4× those.  A wrong
    closed form (a texel off, a factor, a sign) is off by far more."""
    o = ORACLES[name]
    shape = o.shape(8)
    k = 32
    offs = (np.arange(k) + 0.5) / k - 0.5
    acc = np.zeros(shape)
    for oy in offs:
        for ox in offs:
            acc += o.samples(shape, ox, oy)[1]
    # the samples' density is per unit texel area in the projection's own coordinates:
    # scale by the texel's area in them (cube: per face, (s, t) in [0, 1]²)
    area = 1.0 / (shape[-1] * shape[-2])
    brute = acc / k**2 * area
    exact = o.solid_angle(shape)
    err = np.abs(brute - exact).max() / exact.max()
    print(f"\n{name}: brute vs exact texel solid angles {err:.2e}")
    assert err <= {"mirror_ball": 2e-3, "dual_paraboloid": 5.5e-4, "octahedral": 1.7e-4}.get(
        name, 2.5e-5
    )


def test_disk_clipping_against_closed_forms():
    """Area of a square ∩ disk and an integral over it, against shapes whose answer is
    known: the whole disk (π), a quadrant of it (π/4), a lens left of x = 0.5
    (π/2 + asin(0.5) + 0.5·sqrt(0.75)) and ∫∫ r² over the disk (π/2)."""
    assert rect_disk_area(-2, 2, -2, 2) == pytest.approx(np.pi, abs=1e-14)
    assert rect_disk_area(0, 1, 0, 1) == pytest.approx(np.pi / 4, abs=1e-14)
    lens = np.pi / 2 + np.arcsin(0.5) + 0.5 * np.sqrt(0.75)
    assert rect_disk_area(-1, 0.5, -1, 1) == pytest.approx(lens, abs=1e-14)
    assert rect_disk_integral(lambda a, b: np.ones_like(a), -1, 0.5, -1, 1) == pytest.approx(
        lens, abs=1e-12
    )
    r2 = rect_disk_integral(lambda a, b: a * a + b * b, -1, 1, -1, 1)
    assert r2 == pytest.approx(np.pi / 2, abs=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_render_matches_probes_synth(name):
    """Same sample positions, two geometries: the oracle's render and probes_synth's
    (envmap's geometry) agree to float32 rounding (measured ≤ 1.2e-7 relative)."""
    fn = ps.DEFAULT_PROBE
    size = 16
    a = oracle_render(fn, name, size, samples_per_axis=3)
    b = ps.render(fn, name, size, samples_per_axis=3)
    assert a.shape == b.shape and a.projection == b.projection
    scale = np.abs(b.pixels).max()
    assert np.abs(a.pixels - b.pixels).max() <= 1e-6 * scale
    # and the render is a radiance average: a constant renders to itself
    c = oracle_render(lambda d: np.full(d.shape[:-1] + (1,), 2.5), name, 8, samples_per_axis=2)
    valid = ORACLES[name].valid(c.shape)
    assert np.allclose(c.pixels[valid], 2.5, rtol=1e-7) and np.all(c.pixels[~valid] == 0)


def test_render_rotation_is_the_content_rotation():
    """rotation=Q holds fn(Q⁻¹ d): R_y(90°) moves the content seen at +Z to +X, i.e. a
    lat-long column roll by a quarter turn (u = 0.5 → 0.25)."""
    q = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])  # R_y(90°): +Z → +X
    fn = ps.DEFAULT_PROBE
    a = oracle_render(fn, "latlong", 16, samples_per_axis=2, rotation=q).pixels
    b = oracle_render(fn, "latlong", 16, samples_per_axis=2).pixels
    assert np.allclose(a, np.roll(b, -8, axis=1), atol=1e-6)
