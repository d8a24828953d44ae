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


@pytest.mark.parametrize("proj", sorted(SINGULAR_SETS))
@pytest.mark.parametrize("filt", ["nearest", "bilinear", "bicubic"])
def test_finite_on_and_near_every_set(proj, filt):
    em = render_smooth(proj, 16)
    for fn in SINGULAR_SETS[proj].values():
        for deg in DELTAS_DEG:
            err, finite = lookup_error(em, fn(np.radians(deg)), filt)
            assert finite
            # not black, not blown up: nearest at 16 texels is at worst a few texels of
            # the smooth field away (the field varies by < 100 % over the sphere)
            assert err < 1.0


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
    # 1.1: the interior maximum is itself a 2000-direction sample of the worst case
    assert max(r["error"] for r in rows) <= 1.1 * rows[0]["interior_error"]


@pytest.mark.parametrize(
    ("proj", "name"), [(p, s) for p, sets in SINGULAR_SETS.items() for s in sets]
)
def test_error_converges_on_every_set(proj, name):
    def worst(size):
        rows = [r for r in singular_profile(proj, size) if r["set"] == name]
        return max(r["error"] for r in rows)

    e32, e128 = worst(32), worst(128)
    # 4× the resolution must cut the worst error near the set by ≥ 1.6× (N^-0.34);
    # measured 2.5× (mirror-ball rim, the slowest, ~N^-0.7) to 21× (octahedral −Y pole)
    assert e128 <= e32 / 1.6


def test_mirror_ball_rim_is_the_worst_set():
    """The documented failure: at equal texel count the mirror ball's rim error is far
    above the angular map's (whose rim spacing is uniform in angle)."""
    ball = max(r["error"] for r in singular_profile("mirror_ball", 64))
    ang = max(r["error"] for r in singular_profile("angular", 64))
    assert ball > 3.0 * ang  # measured 6× (0.15 vs 0.025)
