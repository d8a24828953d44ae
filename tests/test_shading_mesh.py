"""Triangle meshes: BVH traversal vs brute force, smooth normals vs the analytic
sphere, OBJ/PLY loading through trimesh, the error without trimesh."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from envmap.errors import InputFileError, UsageError
from envmap.raytrace import build_bvh, intersect_brute, intersect_mesh
from envmap.shading import (
    Camera,
    DirectionalLight,
    Material,
    Mesh,
    ShadingScene,
    Sphere,
    render,
)

trimesh = pytest.importorskip("trimesh")


def _rays_at(center, n, seed):
    """Rays from a shell of radius 3 aimed at random points near ``center``."""
    rng = np.random.default_rng(seed)
    o = rng.normal(size=(n, 3))
    o = 3 * o / np.linalg.norm(o, axis=1, keepdims=True)
    d = center + rng.uniform(-0.9, 0.9, size=(n, 3)) - o
    return o, d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.mark.parametrize("leaf", [1, 4])
def test_bvh_matches_brute_force(leaf):
    m = trimesh.creation.torus(1.0, 0.35)  # non-convex: rays hit up to 4 times
    bvh = build_bvh(m.vertices, m.faces, leaf)
    o, d = _rays_at(np.zeros(3), 1200, 0)
    got = intersect_mesh(bvh, o, d)
    ref = intersect_brute(m.vertices, m.faces, o, d)
    assert np.mean(np.isfinite(ref.t)) > 0.3  # a real test: many rays hit
    np.testing.assert_array_equal(got.tri, ref.tri)
    hit = np.isfinite(ref.t)
    np.testing.assert_allclose(got.t[hit], ref.t[hit], rtol=1e-12)
    # any-hit with tmax: blocked iff the nearest hit is closer than tmax
    tmax = np.where(hit, ref.t * np.where(np.arange(1200) % 2 == 0, 0.99, 1.01), 1.0)
    anyh = intersect_mesh(bvh, o, d, tmax, any_hit=True)
    np.testing.assert_array_equal(anyh.tri >= 0, hit & (ref.t < tmax))


def test_bvh_shadow_rays_from_the_surface_match_brute_force():
    """Shadow rays as the renderer casts them: from hit points pushed 1e-6 off the
    surface, in random directions (half into the torus), any-hit before a random
    ``tmax``; blocked iff brute force's nearest hit is closer (exact: the same
    Möller–Trumbore arithmetic decides both)."""
    m = trimesh.creation.torus(1.0, 0.35)
    bvh = build_bvh(m.vertices, m.faces, 4)
    o, d = _rays_at(np.zeros(3), 1500, 1)
    first = intersect_brute(m.vertices, m.faces, o, d)
    hit = np.isfinite(first.t)
    rng = np.random.default_rng(2)
    lv = rng.normal(size=(int(hit.sum()), 3))
    lv /= np.linalg.norm(lv, axis=1, keepdims=True)
    p = o[hit] + first.t[hit, None] * d[hit] + 1e-6 * lv
    tmax = rng.uniform(0.05, 3.0, len(p))
    ref = intersect_brute(m.vertices, m.faces, p, lv)
    assert 0.2 < np.mean(ref.t < tmax) < 0.8  # both outcomes are well represented
    got = intersect_mesh(bvh, p, lv, tmax, any_hit=True, chunk=256)  # several chunks
    np.testing.assert_array_equal(got.tri >= 0, ref.t < tmax)
    near = intersect_mesh(bvh, p, lv, chunk=256)
    np.testing.assert_array_equal(near.tri, ref.tri)


def test_smooth_icosphere_shades_like_the_sphere():
    """A subdivided icosphere with interpolated vertex normals vs the exact sphere
    under a directional light: the normal error of 4-subdivision shading is ~1e-3."""
    ico = trimesh.creation.icosphere(subdivisions=4)
    cam = Camera((0, 0, -4), (0, 0, 0), (0, 1, 0), 32, 32, "orthographic", ortho_height=2.4)
    mat = {"m": Material("phong", (1, 1, 1), k_D=1.0, k_S=0.0)}
    light = (DirectionalLight((0.3, 0.5, -0.8), (1.0, 1.0, 1.0)),)
    a = render(ShadingScene(cam, (Mesh(vertices=ico.vertices, faces=ico.faces, material="m"),),
                            mat, light), background=False)  # fmt: skip
    b = render(ShadingScene(cam, (Sphere((0, 0, 0), 1.0, "m"),), mat, light), background=False)
    both = (a.layers["coverage"][..., 0] == 1) & (b.layers["coverage"][..., 0] == 1)
    # silhouette pixels differ (the polygon is inside the sphere), and so do pixels at
    # the terminator (flat facets shadow their neighbours: the "shadow terminator"
    # artefact of smooth normals on coarse meshes), so compare where the sphere's
    # diffuse is > 0.1; there the interpolated normal is within ~0.3° of the exact one
    # (measured max diff 0.007)
    both &= b.image[..., 0] > 0.1
    assert both.sum() > 400
    np.testing.assert_allclose(a.image[both], b.image[both], atol=0.01)


def test_obj_and_ply_load_through_trimesh(tmp_path):
    box = trimesh.creation.box((1.0, 1.0, 1.0))
    for ext in ("obj", "ply"):
        path = tmp_path / f"box.{ext}"
        box.export(path)
        m = Mesh(path=str(path), translate=(0.0, 0.5, 0.0))
        assert len(m.faces) == 12
        np.testing.assert_allclose(m.vertices.min(axis=0), [-0.5, 0.0, -0.5], atol=1e-9)
    bad = tmp_path / "bad.obj"
    bad.write_text("this is not an obj\n")
    with pytest.raises(InputFileError, match="bad.obj"):
        Mesh(path=str(bad))


def test_missing_trimesh_gives_a_clear_error(monkeypatch, tmp_path):
    from envmap.shading import shapes

    shapes._load_trimesh.cache_clear()
    monkeypatch.setitem(sys.modules, "trimesh", None)
    with pytest.raises(UsageError, match="mesh"):
        Mesh(path=str(tmp_path / "x.obj"))
    shapes._load_trimesh.cache_clear()
