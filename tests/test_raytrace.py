"""envmap.raytrace contract: every registered primitive kind, packed with the others,
returns hits that lie on the surface (its implicit equation, written out here) with a
unit normal facing the ray, and no hit closer than brute force over every shape."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from envmap.raytrace import PRIMITIVES, intersect, nearest_hits, orthonormal_frame, pack_shapes


@dataclass(frozen=True)
class Shape:
    primitive: str
    params: tuple[Any, ...]
    window: bool = False

    def primitive_params(self) -> tuple[Any, ...]:
        return self.params


def _on_sphere(p, q):
    c, r = np.asarray(q[0]), q[1]
    return np.abs(np.linalg.norm(p - c, axis=1) - r)


def _on_plane(p, q):
    return np.abs((p - np.asarray(q[0])) @ np.asarray(q[1]))


def _on_box(p, q):
    lo, hi = np.asarray(q[0]), np.asarray(q[1])
    inside = np.max(np.maximum(lo - p, p - hi), axis=1)  # ≤ 0 inside or on the box
    face = np.min(np.minimum(np.abs(p - lo), np.abs(p - hi)), axis=1)  # 0 on some face
    return np.maximum(np.maximum(inside, 0.0), face)


def _on_rect(p, q):
    c, u, v = (np.asarray(x) for x in q)
    n = np.cross(u, v) / np.linalg.norm(np.cross(u, v))
    # coordinates along u and v (orthogonal half-axes here): |a|, |b| ≤ 1
    a = (p - c) @ u / (u @ u)
    b = (p - c) @ v / (v @ v)
    return np.abs((p - c) @ n) + np.maximum(np.maximum(np.abs(a), np.abs(b)) - 1.0, 0.0)


#: kind → (a shape of that kind in view of the origin, its implicit-surface residual)
CASES = {
    "sphere": (((0.0, 0.0, 4.0), 1.0), _on_sphere),
    "plane": (((0.0, -1.5, 0.0), (0.0, 1.0, 0.0)), _on_plane),
    "box": (((1.0, 0.5, 2.0), (2.0, 1.5, 3.0), False), _on_box),
    "rect": (((-1.5, 0.5, 3.0), (0.6, 0.0, 0.0), (0.0, 0.6, 0.0)), _on_rect),
}


def test_every_primitive_has_a_case():
    assert sorted(CASES) == sorted(PRIMITIVES.names())


def _rays(n, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d[:, 2] = np.abs(d[:, 2]) + 0.5  # mostly forward, towards the shapes
    return np.zeros((n, 3)), d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.mark.parametrize("kind", sorted(CASES))
def test_hits_lie_on_the_surface_and_face_the_ray(kind):
    shapes = [Shape(k, CASES[k][0]) for k in sorted(CASES)]
    o, d = _rays(4000)
    hit = intersect(pack_shapes(shapes), o, d)
    k = sorted(CASES).index(kind)
    mine = hit.obj == k
    assert mine.sum() > 50  # a real test: many rays hit this shape
    p = o[mine] + hit.t[mine, None] * d[mine]
    # residual of the implicit equation: measured ≤ 2.2e-15 (sphere; others ≤ 2.2e-16)
    # in a unit-sized scene; the bound 1e-12 leaves ~500× for other platforms
    assert np.max(CASES[kind][1](p, CASES[kind][0])) < 1e-12
    nrm = hit.normal[mine]
    assert np.allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-12)
    assert np.all(np.einsum("ij,ij->i", nrm, d[mine]) <= 0)  # faces the ray


def test_nearest_over_kinds_matches_per_shape_brute_force():
    """The packed nearest hit equals the minimum over each shape packed alone, and
    nearest_hits (threads, chunks) equals one intersect call."""
    shapes = [Shape(k, CASES[k][0]) for k in sorted(CASES)]
    o, d = _rays(3000, seed=1)
    hit = intersect(pack_shapes(shapes), o, d)
    alone = np.stack([intersect(pack_shapes([s]), o, d).t for s in shapes], axis=1)
    np.testing.assert_array_equal(hit.t, alone.min(axis=1))
    many = nearest_hits(pack_shapes(shapes), o, d, chunk=257, threads=2)
    np.testing.assert_array_equal(many.t, hit.t)
    np.testing.assert_array_equal(many.obj, hit.obj)


def test_window_cuts_an_inside_box():
    """A window rect on the wall of a room (inside box) lets rays through to infinity."""
    room = Shape("box", ((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0), True))
    win = Shape("rect", ((0.0, 0.0, 1.0), (0.5, 0.0, 0.0), (0.0, 0.5, 0.0)), window=True)
    o = np.zeros((2, 3))
    d = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    hit = intersect(pack_shapes([room, win]), o, d)
    assert np.isinf(hit.t[0]) and hit.obj[0] == -1  # through the window
    assert hit.t[1] == pytest.approx(1.0) and hit.obj[1] == 0  # the opposite wall


def test_orthonormal_frame():
    rng = np.random.default_rng(2)
    n = rng.normal(size=(500, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    t1, t2 = orthonormal_frame(n)
    m = np.stack([t1, t2, n], axis=1)  # rows t1, t2, n
    # orthonormal and right-handed: measured ≤ 4.5e-16 (a few ulp), bound 1e-13
    assert np.allclose(m @ m.transpose(0, 2, 1), np.eye(3), atol=1e-13)
    assert np.allclose(np.linalg.det(m), 1.0, atol=1e-13)
