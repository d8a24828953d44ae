"""Lookup error against distance to each projection's singular set.

A smooth analytic radiance (:func:`smooth_radiance`) is rendered as texel averages into
the projection (``probes_synth.render``), looked up with :func:`envmap.sample` at
directions a given angle ``δ`` away from the singular set, and compared with the
analytic value there.  Sets (docs/conventions.md §2): mirror-ball and angular rims (angle from
−F), lat-long poles and back seam, cube edges and corners, the dual paraboloid's seam
(z = 0), the octahedral map's folds (the equator y = 0, the lower half's fold lines
x = 0 and z = 0, the −Y pole at the image corners).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

F = NDArray[np.float64]

#: angles from the singular set (degrees); 0 = on it
DELTAS_DEG = (0.0, 1e-4, 1e-2, 0.1, 0.5, 1.0, 2.0, 5.0, 10.0, 30.0)
_PHI = np.linspace(0.0, 2.0 * np.pi, 24, endpoint=False) + 0.05
_T = np.linspace(-0.8, 0.8, 9)


def smooth_radiance(d: F) -> F:
    """A smooth, strictly positive RGB radiance of unit directions ``(..., 3)``:
    low-order polynomials (bands ≤ 2), so texel averages differ from point values only
    by the O(h²) curvature term."""
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    r = 2.0 + 0.6 * x + 0.3 * y - 0.4 * z + 0.5 * x * z
    g = 1.5 - 0.4 * x + 0.5 * y + 0.2 * z * y
    b = 1.8 + 0.2 * x - 0.3 * y + 0.6 * z + 0.3 * x * y
    return np.stack([r, g, b], axis=-1)


def _unit(v: F) -> F:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _cap(axis, delta: float) -> F:
    """Directions at angle ``delta`` from the unit ``axis`` (24 azimuths)."""
    a = _unit(np.asarray(axis, float))
    helper = np.array([1.0, 0, 0]) if abs(a[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = _unit(np.cross(a, helper))
    e2 = np.cross(a, e1)
    ring = np.cos(_PHI)[:, None] * e1 + np.sin(_PHI)[:, None] * e2
    return np.cos(delta) * a + np.sin(delta) * ring


def _both_sides(fn: Callable[[float], F], delta: float) -> F:
    return np.concatenate([fn(delta), fn(-delta)]) if delta else fn(0.0)


def _cube_edge(delta: float) -> F:
    e = _unit(np.stack([np.ones_like(_T), np.ones_like(_T), _T], axis=-1))
    a = np.array([1.0, -1.0, 0.0]) / np.sqrt(2.0)
    return np.cos(delta) * e + np.sin(delta) * a


def _latlong_seam(delta: float) -> F:
    # the back meridian (φ = ±π, −Z) at latitudes within ±60°, offset in azimuth
    lat = np.radians(np.linspace(-60, 60, 9))
    return np.stack([np.cos(lat) * np.sin(delta), np.sin(lat), -np.cos(lat) * np.cos(delta)], -1)


def _oct_fold(axis: int, delta: float) -> F:
    # lower hemisphere, at angle delta from the plane x = 0 (axis 0) or z = 0 (axis 2)
    psi = np.linspace(0.25, np.pi - 0.25, 9)
    other = 2 - axis
    d = np.zeros((psi.size, 3))
    d[:, axis] = np.sin(delta)
    d[:, 1] = -np.cos(delta) * np.sin(psi)
    d[:, other] = np.cos(delta) * np.cos(psi)
    return d


def _equator(delta: float) -> F:
    return np.stack(
        [
            np.cos(_PHI) * np.cos(delta),
            np.full_like(_PHI, np.sin(delta)),
            np.sin(_PHI) * np.cos(delta),
        ],
        -1,
    )


def _z_seam(delta: float) -> F:
    return np.stack(
        [
            np.cos(_PHI) * np.cos(delta),
            np.sin(_PHI) * np.cos(delta),
            np.full_like(_PHI, np.sin(delta)),
        ],
        -1,
    )


#: projection → singular set → directions(δ radians)
SINGULAR_SETS: dict[str, dict[str, Callable[[float], F]]] = {
    "mirror_ball": {"rim (angle from −F)": lambda e: _cap((0, 0, -1), e)},
    "angular": {"rim (angle from −F)": lambda e: _cap((0, 0, -1), e)},
    "latlong": {
        "north pole": lambda e: _cap((0, 1, 0), e),
        "south pole": lambda e: _cap((0, -1, 0), e),
        "back seam": lambda e: _both_sides(_latlong_seam, e),
    },
    "cubemap": {
        "edge": lambda e: _both_sides(_cube_edge, e),
        "corner": lambda e: _cap((1, 1, 1), e),
    },
    "dual_paraboloid": {"seam z=0": lambda e: _both_sides(_z_seam, e)},
    "octahedral": {
        "equator fold": lambda e: _both_sides(_equator, e),
        "fold x=0 (y<0)": lambda e: _both_sides(lambda s: _oct_fold(0, s), e),
        "fold z=0 (y<0)": lambda e: _both_sides(lambda s: _oct_fold(2, s), e),
        "−Y pole (corners)": lambda e: _cap((0, -1, 0), e),
    },
}


def render_smooth(projection: str, size: int, samples_per_axis: int = 4):
    """:func:`smooth_radiance` rendered into ``projection`` at ``size`` (texel averages)."""
    import probes_synth

    return probes_synth.render(smooth_radiance, projection, size, samples_per_axis=samples_per_axis)


def lookup_error(em, dirs: F, filt: str = "bilinear") -> tuple[float, bool]:
    """Largest relative error ``|lookup − L| / L`` at ``dirs`` and whether every
    looked-up value was finite."""
    from ..sampling import sample

    d = _unit(np.asarray(dirs, float))
    got = sample(em, d, filt).astype(np.float64)
    want = smooth_radiance(d)
    return float(np.max(np.abs(got - want) / want)), bool(np.isfinite(got).all())


def interior_error(em, filt: str = "bilinear", count: int = 2000) -> float:
    """The same error at random directions (the typical, away-from-singularity value)."""
    v = np.random.default_rng(0).normal(size=(count, 3))
    return lookup_error(em, v, filt)[0]


def singular_profile(
    projection: str, size: int, filt: str = "bilinear", deltas=DELTAS_DEG
) -> list[dict]:
    """One row per (singular set, δ): largest relative error, finiteness, and the
    error's ratio to the interior (random-direction) error of the same map."""
    em = render_smooth(projection, size)
    base = interior_error(em, filt)
    rows = []
    for name, fn in SINGULAR_SETS[projection].items():
        for deg in deltas:
            err, finite = lookup_error(em, fn(np.radians(deg)), filt)
            rows.append(
                {
                    "projection": projection,
                    "set": name,
                    "delta_deg": deg,
                    "size": size,
                    "filter": filt,
                    "error": err,
                    "finite": finite,
                    "interior_error": base,
                    "ratio_to_interior": err / base,
                }
            )
    return rows
