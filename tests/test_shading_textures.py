"""Textures: mip pyramid, trilinear lookup, LOD from the screen footprint, procedural
reuse of probes_synth, bump mapping (Blinn 1978) against exact normals."""

from __future__ import annotations

import numpy as np
import pytest

from envmap.errors import UsageError
from envmap.shading import (
    Camera,
    DirectionalLight,
    HeightMap,
    ImageTexture,
    Material,
    Plane,
    ShadingScene,
    render,
)
from envmap.shading.textures import TEXTURES, SurfacePoints, bilinear


def _noise(n=64, seed=0):
    return np.random.default_rng(seed).random((n, n, 3)).astype(np.float32)


def test_pyramid_levels_are_box_averages():
    px = _noise(64)
    t = ImageTexture(px)
    assert [lv.shape[0] for lv in t.pyramid] == [64, 32, 16, 8, 4, 2, 1]
    want = px.reshape(16, 4, 16, 4, 3).mean(axis=(1, 3))
    np.testing.assert_allclose(t.pyramid[2], want, rtol=1e-5)  # float32 box means
    np.testing.assert_allclose(t.pyramid[-1][0, 0], px.mean(axis=(0, 1)), rtol=1e-5)


def test_trilinear_blends_levels_linearly():
    t = ImageTexture(_noise(32))
    uv = np.random.default_rng(1).random((50, 2))
    a = bilinear(t.pyramid[1], uv)
    b = bilinear(t.pyramid[2], uv)
    np.testing.assert_allclose(t.lookup(uv, np.full(50, 1.0)), a, rtol=1e-12)
    np.testing.assert_allclose(t.lookup(uv, np.full(50, 1.25)), 0.75 * a + 0.25 * b, rtol=1e-12)
    # footprint of 4 texels → λ = 2
    assert t.lod(np.array([4.0 / 32]))[0] == pytest.approx(2.0)


def _plane_scene(mat, n=16, light=None):
    """Plane z = 0 facing a camera on −Z; the view covers u, v ∈ [0, 1] exactly (its
    tangent frame spans the ±1 view, uv_scale = 2, origin at a corner)."""
    from envmap.raytrace import orthonormal_frame as _frame

    t1, t2 = _frame(np.array([[0.0, 0.0, -1.0]]))
    corner = -(t1[0] + t2[0])
    cam = Camera((0, 0, -5), (0, 0, 0), (0, 1, 0), n, n, "orthographic", ortho_height=2.0)
    shape = Plane(tuple(corner), (0, 0, -1), 2.0, "m")
    lights = () if light is None else (light,)
    return cam, shape, ShadingScene(cam, (shape,), {"m": mat}, lights)


def test_render_picks_the_level_of_the_pixel_footprint():
    """A 64² texture over 16 pixels: 4 texels per pixel → level 2, read at the pixel's
    (u, v); the rendered diffuse equals that level's bilinear lookup."""
    tex = ImageTexture(_noise(64))
    mat = Material("phong", k_A=1.0, k_D=0.0, k_S=0.0, texture=tex)
    from envmap.shading import AmbientLight

    cam, shape, _ = _plane_scene(mat)
    sc = ShadingScene(cam, (shape,), {"m": mat}, (AmbientLight((1.0, 1.0, 1.0)),))
    img = render(sc, background=False).image.reshape(-1, 3)
    o, d = cam.rays()
    p = o.reshape(-1, 3) * np.array([1, 1, 0])
    uv = shape.surface(p, None, None).uv
    want = bilinear(tex.pyramid[2], uv)
    np.testing.assert_allclose(img, want, rtol=1e-5)  # float32 pyramid and output
    # and a nearest-filtered copy differs (it aliases)
    near = ImageTexture(_noise(64), filter="nearest")
    sc2 = ShadingScene(cam, (shape,), {"m": Material("phong", k_A=1.0, k_D=0.0, k_S=0.0,
                       texture=near)}, (AmbientLight((1.0, 1.0, 1.0)),))  # fmt: skip
    img2 = render(sc2, background=False).image.reshape(-1, 3)
    # level-2 averages of uniform noise vary 4 × less than single texels
    assert np.std(img2) > 2.5 * np.std(img)


def test_procedural_textures_reuse_probes_synth():
    from envmap.shading.procedural import Checker, Noise

    pts = np.random.default_rng(2).normal(size=(100, 3))
    hits = SurfacePoints(pts, np.zeros((100, 2)), np.zeros(100))
    np.testing.assert_array_equal(TEXTURES.get("checker")(0.3)(hits), Checker(0.3)(pts))
    np.testing.assert_array_equal(TEXTURES.get("noise")(0.5)(hits), Noise(0.5)(pts))


def test_bump_map_of_a_linear_ramp_tilts_the_normal_exactly():
    """Height s·u on a plane: the displaced surface p + s·u·N has the normal
    (p_u + s N) × p_v exactly (central differences of a linear ramp are exact away
    from the clamped border); the diffuse term follows it."""
    w = 64
    ramp = np.broadcast_to(((np.arange(w) + 0.5) / w)[None, :, None], (w, w, 1)).copy()
    s = 0.8
    bump = HeightMap(ImageTexture(ramp, wrap="clamp"), s)
    ldir = np.array([0.3, 0.2, -0.9])
    ldir /= np.linalg.norm(ldir)
    mat = Material("phong", (1, 1, 1), k_D=1.0, k_S=0.0, bump=bump)
    cam, shape, sc = _plane_scene(mat, 16, DirectionalLight(tuple(ldir), (1.0, 1.0, 1.0)))
    img = render(sc, background=False).image.reshape(16, 16, 3)[..., 0]
    o, _ = cam.rays()
    surf = shape.surface(o.reshape(-1, 3) * np.array([1, 1, 0]), None, None)
    n0 = np.array([0.0, 0.0, -1.0])
    nb = np.cross(surf.dpdu[0] + s * n0, surf.dpdv[0])
    nb = nb / np.linalg.norm(nb) * np.sign(nb @ n0)
    inner = img[2:-2, 2:-2]  # away from the clamped border texels
    np.testing.assert_allclose(inner, max(nb @ ldir, 0.0), rtol=1e-5)
    assert abs(nb @ ldir - max(n0 @ ldir, 0.0)) > 0.05  # the bump visibly changes it


def test_texture_validation():
    with pytest.raises(UsageError):
        ImageTexture(np.zeros((4, 4, 3)), wrap="mirror")
    with pytest.raises(UsageError):
        ImageTexture()
