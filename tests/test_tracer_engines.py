"""The compiled tracer engine (probes_synth.kernels, numba) against the numpy engine.

Ground truth: the numpy engine, the tracer as it was before the compiled kernels
(array passes over envmap.raytrace, a separately written implementation: (n, m)
distance matrices per primitive kind instead of one ray at a time).  Both draw the same
random numbers, so they must agree per ray to rounding, not just within Monte Carlo
noise: a flipped shadow decision or a wrong tie between coincident surfaces changes a
ray's radiance by O(1).
"""

from __future__ import annotations

import numpy as np
import pytest

from probes_synth import get_scene, scene_names
from probes_synth import scene as S
from probes_synth import tracer as T

#: measured max relative difference 8e-13 (ten-object scene), 6e-14 (room), 0 elsewhere:
#: different summation orders of 3-term dot products; 1e-9 leaves a 1000× margin and is
#: still 1e8× below one flipped shadow or tie decision
REL = 1e-9


def _coincident_scene() -> S.Scene:
    """Every primitive kind, both light kinds, a window, a texture, Blinn and Phong,
    and ties: a plane on the room's floor and a rect on its wall (of the room's
    material: which of two coincident surfaces a ray hits is decided by the rounding of
    two different distance formulas, so a reflected ray, whose origin carries the
    previous hit's rounding, may pick either; the radiance must not depend on it)."""
    d, e = S.Diffuse((0.6, 0.6, 0.6)), S.Emissive((5.0, 5.0, 5.0))
    tex = S.Diffuse(texture=S.Checker(0.25, ((0.9, 0.9, 0.9), (0.1, 0.1, 0.1))))
    return S.Scene(
        sky=S.GradientSky(),
        sun=S.Sun.from_degrees((0.3, 0.8, 0.5), 0.27),
        ambient=(0.05, 0.05, 0.05),
        objects=(
            S.Sphere((0, 0, 4), 1.0, S.Material("blinn_phong", (0.2, 0.4, 0.8))),
            S.Sphere((2, 0.5, 3), 0.5, S.Mirror()),
            S.Sphere((1, 2, -2), 0.3, e),
            S.Sphere((-2, 0, -3), 0.8, tex),
            S.Plane((0, -1, 0), (0, 1, 0), d),
            S.Box((-8, -1, -8), (8, 6, 8), True, d),
            S.Rect((0, 3, 8), (2, 0, 0), (0, 1.5, 0), window=True),
            S.Box((-3, -1, 1), (-2, 0, 2), False, S.Material("phong", (0.8, 0.3, 0.2))),
            S.Rect((0, 5.9, 0), (1, 0, 0), (0, 0, 1), e),
            S.Rect((8, 1, 0), (0, 1, 0), (0, 0, 1), d),
        ),
    )


def _rays(n: int) -> np.ndarray:
    """Random unit directions plus the six axis directions and the axis planes' diagonals
    (zero direction components: the slab test's 0·inf = NaN path)."""
    d = S.normalize(np.random.default_rng(7).normal(size=(n, 3)))
    axes = np.concatenate([np.eye(3), -np.eye(3)])
    diag = S.normalize(np.array([[1, 1, 0], [1, 0, -1], [0, -1, 1], [-1, 1, 0.0]]))
    return np.concatenate([d, axes, diag])


SCENES = {name: get_scene for name in scene_names()} | {"coincident": None}


@pytest.mark.parametrize("name", sorted(SCENES))
def test_numba_engine_matches_numpy_engine(name: str) -> None:
    sc = _coincident_scene() if name == "coincident" else get_scene(name)
    d = _rays(6000)
    o = np.array([0.1, 0.5, -0.2])
    # chunk below the ray count: the random stream continues across chunks; threads=2
    # with chunks above the split threshold runs the kernels on two threads
    kw = {"rng": 11, "chunk": 5000, "area_samples": 4}
    want = T.trace(sc, o, d, engine="numpy", **kw)
    got = T.trace(sc, o, d, engine="numba", threads=2, **kw)
    assert np.all(np.isfinite(got))
    err = np.abs(got - want) / np.maximum(np.abs(want), 1e-12)
    assert err.max() <= REL, (name, err.max(), int(np.argmax(err.max(axis=1))))
    # the scene is not trivially dark: something was shaded
    assert np.count_nonzero(want) > 0


def test_primary_hits_of_the_kernels_match_intersect() -> None:
    """Nearest hits (distance, facing normal, object id) of the compiled kernel against
    envmap.raytrace.intersect, ties between coincident surfaces included."""
    sc = _coincident_scene()
    packed = T.pack(sc)
    d = _rays(4000)
    o = np.broadcast_to(np.array([0.1, 0.5, -0.2]), d.shape).copy()
    want = T.intersect(packed.geometry, o, d)
    got = T.ENGINES.get("numba")(sc, packed, 1).hits(o, d)
    assert np.array_equal(got.obj, want.obj)
    hit = want.obj >= 0
    assert hit.mean() > 0.9  # inside the room: nearly every ray hits something
    # distances and normals: rounding of the dot products only (measured 2e-15)
    assert np.allclose(got.t[hit], want.t[hit], rtol=1e-12, atol=0)
    assert np.allclose(got.normal, want.normal, rtol=0, atol=1e-12)
    assert np.all(np.isinf(got.t[~hit]))


def test_unknown_engine_is_refused() -> None:
    with pytest.raises(ValueError, match="tracer engine"):
        T.trace(get_scene("furnace"), np.zeros(3), [[0.0, 0.0, 1.0]], engine="cuda")
