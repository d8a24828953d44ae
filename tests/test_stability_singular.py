"""Stability near every projection's singular set (extends test_projection_singular.py):
lookups stay finite on and next to rims, poles, seams, edges, corners and folds; where
the grid is regular across the set there is no seam artefact; where it degenerates the
error still converges with resolution (measured orders in docs/stability.md).

Ground truth: a smooth analytic radiance (bands ≤ 2) rendered as texel averages, looked
up with ``envmap.sample`` and compared with its analytic value at the same direction.
"""

from __future__ import annotations

import numpy as np
import pytest

from envmap import projections
from envmap.bench.singular import (
    DELTAS_DEG,
    SINGULAR_SETS,
    lookup_error,
    render_smooth,
    singular_profile,
    smooth_radiance,
)


def test_every_projection_has_singular_sets():
    assert set(SINGULAR_SETS) == set(projections.names())


def test_smooth_radiance_is_positive():
    v = np.random.default_rng(0).normal(size=(20000, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    assert smooth_radiance(v).min() > 0.3  # relative errors are well defined


# worst relative lookup error on and next to every set of a 16-texel map (measured,
# deterministic: analytic texel averages, fixed directions); nearest / bilinear / bicubic
WORST_16 = {
    "angular": (0.1000, 0.0926, 0.0922),
    "cubemap": (0.0431, 0.0032, 0.0043),
    "dual_paraboloid": (0.0588, 0.0154, 0.0225),
    "latlong": (0.0672, 0.0139, 0.0189),
    "mirror_ball": (0.2987, 0.2822, 0.2848),
    "octahedral": (0.1225, 0.0389, 0.0229),
}
FILTERS = ("nearest", "bilinear", "bicubic")


@pytest.mark.parametrize("proj", sorted(SINGULAR_SETS))
@pytest.mark.parametrize("filt", FILTERS)
def test_finite_on_and_near_every_set(proj, filt):
    em = render_smooth(proj, 16)
    worst = 0.0
    for fn in SINGULAR_SETS[proj].values():
        for deg in DELTAS_DEG:
            err, finite = lookup_error(em, fn(np.radians(deg)), filt)
            assert finite
            worst = max(worst, err)
    # not black, not blown up, no worse than measured (WORST_16, 0.003 … 0.30): bound
    # 1.25× the measured worst case (+1e-3 for the near-exact cube bilinear)
    assert worst <= 1.25 * WORST_16[proj][FILTERS.index(filt)] + 1e-3


# sets across which the grid stays regular: the error there must not exceed the
# typical (random-direction) maximum of the same map — i.e. no visible seam
REGULAR = [
    ("latlong", "back seam"),
    ("cubemap", "edge"),
    ("octahedral", "−Y pole (corners)"),
]


@pytest.mark.parametrize(("proj", "name"), REGULAR)
def test_no_seam_artefact(proj, name):
    rows = [r for r in singular_profile(proj, 64) if r["set"] == name]
    # the interior maximum is itself a 2000-direction sample of the worst case; measured
    # set / interior = 0.14 (lat-long seam), 0.26 (cube edge), 0.15 (octahedral pole):
    # bound 0.35 — a seam artefact would exceed the interior, not a third of it
    assert max(r["error"] for r in rows) <= 0.35 * rows[0]["interior_error"]


# measured worst(32) / worst(128) per set
CONVERGENCE = {
    ("mirror_ball", "rim (angle from −F)"): 2.58,
    ("angular", "rim (angle from −F)"): 5.29,
    ("latlong", "north pole"): 3.42,
    ("latlong", "south pole"): 3.80,
    ("latlong", "back seam"): 15.95,
    ("cubemap", "edge"): 15.99,
    ("cubemap", "corner"): 4.21,
    ("dual_paraboloid", "seam z=0"): 7.44,
    ("octahedral", "equator fold"): 3.61,
    ("octahedral", "fold x=0 (y<0)"): 3.92,
    ("octahedral", "fold z=0 (y<0)"): 4.06,
    ("octahedral", "−Y pole (corners)"): 21.43,
}


@pytest.mark.parametrize(
    ("proj", "name"), [(p, s) for p, sets in SINGULAR_SETS.items() for s in sets]
)
def test_error_converges_on_every_set(proj, name):
    def worst(size):
        rows = [r for r in singular_profile(proj, size) if r["set"] == name]
        return max(r["error"] for r in rows)

    e32, e128 = worst(32), worst(128)
    # 4× the resolution must cut the worst error near the set by ≥ 0.8 × the measured
    # factor (CONVERGENCE: 2.58× for the mirror-ball rim, ~N^-0.7, … 21.4× for the
    # octahedral −Y pole; deterministic inputs)
    assert e128 <= e32 / (0.8 * CONVERGENCE[(proj, name)])


def test_mirror_ball_rim_is_the_worst_set():
    """The documented failure: at equal texel count the mirror ball's rim error is far
    above the angular map's (whose rim spacing is uniform in angle)."""
    ball = max(r["error"] for r in singular_profile("mirror_ball", 64))
    ang = max(r["error"] for r in singular_profile("angular", 64))
    assert ball > 5.0 * ang  # measured 6.04× (0.154 vs 0.0254)
