"""probes_synth scenes and tracer: loading, intersections, radiometry, determinism."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from probes_synth import loading as L
from probes_synth import scene as S
from probes_synth import tracer as T
from probes_synth.scenes import get_scene, scene_names

SCENE_DICT = {
    "sky": {"kind": "gradient"},
    "sun": {"direction": [0, 2, 0], "radius_deg": 0.5, "radiance": [1000, 1000, 1000]},
    "objects": [
        {"shape": "sphere", "center": [0, 1, 5], "radius": 1,
         "material": {"kind": "phong", "C_D": [0.5, 0.5, 0.5], "k_S": 0.2, "exponent": 10}},
        {"shape": "plane", "point": [0, -1, 0], "normal": [0, 3, 0],
         "material": {"kind": "diffuse", "texture": {"kind": "noise", "scale": 0.5}}},
        {"shape": "box", "min": [-1, -1, -1], "max": [1, 1, 1], "inside": True},
        {"shape": "rect", "center": [0, 0, 1], "u": [0.2, 0, 0], "v": [0, 0.2, 0],
         "window": True},
    ],
}  # fmt: skip


def test_load_dict_and_json() -> None:
    sc = L.scene_from_dict(SCENE_DICT)
    assert sc.sun.direction == (0.0, 1.0, 0.0)
    assert sc.objects[1].normal == (0.0, 1.0, 0.0)
    assert isinstance(sc.objects[0].material, S.Material)
    assert isinstance(sc.objects[1].material.texture, S.Noise)
    assert L.scene_from_json(json.dumps(SCENE_DICT)) == sc


def test_sun_radius_degrees_in_files_radians_inside() -> None:
    sc = L.scene_from_dict(SCENE_DICT)  # radius_deg = 0.5
    # 0.5° = π/360 rad: equal up to the rounding of the conversion (measured 0 ulp)
    assert sc.sun.radius == pytest.approx(math.pi / 360, rel=1e-15)
    assert sc.sun.solid_angle == pytest.approx(2 * math.pi * (1 - math.cos(math.pi / 360)))
    assert S.Sun.from_degrees((0, 1, 0), 0.5) == S.Sun((0, 1, 0), math.pi / 360)
    with pytest.raises(S.SceneError, match="radius"):
        L.scene_from_dict({"sun": {"radius": 0.01}})  # the file key is radius_deg
    with pytest.raises(S.SceneError, match="sun radius"):
        S.Sun((0, 1, 0), math.radians(95.0))


@pytest.mark.parametrize("normalized", [False, True])
def test_phong_specular_under_the_sun(normalized) -> None:
    """A specular-only Phong plane (envmap's Material) seen along the sun's mirror
    direction: ``k_S C_S S C_L`` with ``C_L = L_sun Ω/π`` and ``S = (h+1)/2`` when
    normalised, 1 otherwise (docs/conventions.md §5.1, §5.3)."""
    h, l_sun, r = 20.0, 1e4, math.radians(0.27)
    mat = S.Material("phong", (0.0, 0.0, 0.0), (0.5, 1.0, 0.25), k_A=0.0, k_D=0.0, k_S=0.8,
                     exponent=h, normalized=normalized)  # fmt: skip
    sc = S.Scene(sky=S.ConstantSky((0.0, 0.0, 0.0)), sun=S.Sun((0, 1, 0), r, (l_sun,) * 3),
                 objects=(S.Plane((0, 0, 0), (0, 1, 0), mat),))  # fmt: skip
    out = T.trace(sc, [0.0, 1.0, 0.0], [[0.0, -1.0, 0.0]])
    c_l = l_sun * 2 * math.pi * (1 - math.cos(r)) / math.pi
    s = (h + 1) / 2 if normalized else 1.0
    expect = 0.8 * np.array([0.5, 1.0, 0.25]) * s * c_l
    assert np.allclose(out[0], expect, rtol=1e-12)  # closed form; measured ≤ 2e-16


def test_load_toml(tmp_path) -> None:
    text = """
[sky]
kind = "daylight"
[sun]
direction = [0.3, 0.8, 0.5]
[[objects]]
shape = "sphere"
center = [0, 0, 3]
radius = 0.5
material = { kind = "mirror", reflectance = [0.9, 0.9, 0.9] }
"""
    p = tmp_path / "s.toml"
    p.write_text(text)
    sc = L.load_scene(p)
    assert isinstance(sc.sky, S.DaylightSky)
    assert np.allclose(sc.sky.sun_direction, sc.sun.direction)  # filled from the sun
    assert sc.sun.radius == math.radians(0.27) and sc.sun.radiance[0] > 1e4


@pytest.mark.parametrize(
    ("patch", "msg"),
    [
        ({"sky": {"kind": "purple"}}, "unknown sky kind"),
        ({"objects": [{"shape": "torus"}]}, "unknown shape"),
        ({"objects": [{"shape": "sphere", "radius": -1}]}, "radius must be > 0"),
        ({"objects": [{"shape": "sphere", "centre": [0, 0, 0]}]}, "unknown key"),
        ({"objects": [{"shape": "sphere", "center": [0, 0]}]}, "3 finite numbers"),
        ({"sun": {"direction": [0, 0, 0]}}, "non-zero"),
        ({"objects": [{"shape": "plane", "material": {"kind": "phong", "k_D": 2}}]}, "k_D"),
        ({"bogus": 1}, "unknown key"),
    ],
)
def test_invalid_scene(patch, msg) -> None:
    with pytest.raises(S.SceneError, match=msg):
        L.scene_from_dict(patch)


def test_invalid_json_and_suffix(tmp_path) -> None:
    with pytest.raises(S.SceneError, match="invalid JSON"):
        L.scene_from_json("{nope")
    with pytest.raises(S.SceneError, match="unknown scene file type"):
        L.load_scene(tmp_path / "a.yaml")


# ------------------------------------------------------------------------------------
# intersections against closed forms
# ------------------------------------------------------------------------------------
def test_ray_sphere() -> None:
    rng = np.random.default_rng(1)
    o = rng.normal(size=(500, 3)) * 0.3
    d = S.normalize(rng.normal(size=(500, 3)))
    c, r = np.array([[0.2, -0.1, 0.3]]), np.array([2.0])
    t, n, k = T.intersect_spheres(o, d, c, r)
    # from inside: t solves |o + t d − c| = r, positive root
    oc = o - c
    b = np.sum(oc * d, 1)
    t_ref = -b + np.sqrt(b * b - (np.sum(oc * oc, 1) - 4.0))
    assert np.max(np.abs(t - t_ref)) < 1e-12 and np.all(k == 0)
    assert np.allclose(np.linalg.norm(o + t[:, None] * d - c, axis=1), 2.0)
    assert np.all(np.sum(n * d, 1) < 0)  # facing the ray
    t, _, k = T.intersect_spheres(np.array([[0.0, 0, -5]]), np.array([[0.0, 0, 1]]), c * 0, r)
    assert t[0] == pytest.approx(3.0) and k[0] == 0
    t, _, k = T.intersect_spheres(np.array([[0.0, 3, -5]]), np.array([[0.0, 0, 1]]), c * 0, r)
    assert np.isinf(t[0]) and k[0] == -1


def test_ray_box_outside_inside() -> None:
    bmin, bmax = np.array([[-1.0, -2, -3]]), np.array([[1.0, 2, 3]])
    o = np.array([[-5.0, 0, 0], [0, 0, 0], [0, 5, 0], [0.5, 0.5, 0.5]])
    d = S.normalize(np.array([[1.0, 0, 0], [0, 0, 1], [0, 1, 0], [1, 1, 1]]))
    t, n, k = T.intersect_boxes(o, d, bmin, bmax, [False])
    assert t[0] == pytest.approx(4.0) and np.allclose(n[0], (-1, 0, 0))
    assert t[1] == pytest.approx(3.0)  # origin inside an outside box: its far face
    assert np.isinf(t[2]) and k[2] == -1  # pointing away
    assert t[3] == pytest.approx(0.5 * math.sqrt(3))  # exits through x = 1 first
    t, n, k = T.intersect_boxes(o, d, bmin, bmax, [True])
    assert t[0] == pytest.approx(6.0) and np.allclose(n[0], (-1, 0, 0))  # inner far wall
    assert t[1] == pytest.approx(3.0) and np.allclose(n[1], (0, 0, -1))


def test_ray_rect_inside_outside() -> None:
    c, u, v = np.array([[0.0, 0, 2]]), np.array([[1.0, 0, 0]]), np.array([[0.5, 0.5, 0]])
    o = np.zeros((4, 3))
    # parallelogram points a u + b v: (a, b) = (0.9, 0.9) inside, (1.1, 0) and (0, −1.05) out
    targets = np.array([[0.9 * 1 + 0.9 * 0.5, 0.9 * 0.5, 2], [1.1, 0, 2], [-0.525, -0.525, 2],
                        [0.2, -0.3, 2]])  # fmt: skip
    d = S.normalize(targets)
    t, n, k = T.intersect_rects(o, d, c, u, v)
    assert list(k) == [0, -1, -1, 0]
    assert t[0] == pytest.approx(np.linalg.norm(targets[0]))
    assert np.allclose(n[0], (0, 0, -1))
    t2, _, _ = T.intersect_rects(o + [0, 0, 4], -d * [1, 1, 1], c, u, v)  # from behind
    assert np.isfinite(t2[0]) and np.isfinite(t2[3])


# ------------------------------------------------------------------------------------
# radiometry
# ------------------------------------------------------------------------------------
def test_sphere_emitter_solid_angle() -> None:
    r, dist, n = 1.0, 3.0, 400_000
    sc = S.Scene(objects=(S.Sphere((0, 0, dist), r, S.Emissive((1.0, 1.0, 1.0))),),
                 sky=S.ConstantSky((0.0, 0.0, 0.0)))  # fmt: skip
    d = S.normalize(np.random.default_rng(7).normal(size=(n, 3)))
    frac = T.trace(sc, np.zeros(3), d)[:, 0].mean()
    expect = (1 - math.sqrt(1 - r * r / dist**2)) / 2  # Ω/4π = 0.02860
    # binomial std sqrt(p(1−p)/n) = 2.6e-4; 4 sigma
    assert abs(frac - expect) < 4 * math.sqrt(expect * (1 - expect) / n)


def test_mirror_sphere_reflects_sky_behind_camera() -> None:
    sky = S.GradientSky()
    sc = S.Scene(sky=sky, objects=(S.Sphere((0, 0, 5), 1.0, S.Mirror((0.5, 0.5, 0.5))),))
    dirs = np.array([[0.0, 0, 1], [0, 0.1, 1]])
    out = T.trace(sc, np.zeros(3), dirs)
    assert np.allclose(out[0], 0.5 * sky(np.array([0.0, 0, -1])), rtol=1e-12)
    # off-axis: reflect about the normal at the hit point
    t, n, _ = T.intersect_spheres(np.zeros((1, 3)), S.normalize(dirs[1:]), np.array([[0, 0, 5.0]]),
                                  np.array([1.0]))  # fmt: skip
    dd = S.normalize(dirs[1])
    rr = dd - 2 * np.dot(dd, n[0]) * n[0]
    assert np.allclose(out[1], 0.5 * sky(rr), rtol=1e-9)


@pytest.mark.parametrize("theta_deg", [0.0, 40.0])
def test_diffuse_plane_under_sun(theta_deg) -> None:
    # convention: E⊥ = L_sun·Ω (Ω = 2π(1 − cos r)); radiance = albedo·E⊥·cos θ/π
    th = math.radians(theta_deg)
    sun = S.Sun.from_degrees((math.sin(th), math.cos(th), 0.0), 0.27, (1e5, 2e5, 3e5))
    alb = np.array([0.5, 0.25, 0.8])
    sc = S.Scene(sky=S.ConstantSky((0.0, 0.0, 0.0)), sun=sun,
                 objects=(S.Plane((0, 0, 0), (0, 1, 0), S.Diffuse(tuple(alb))),))  # fmt: skip
    out = T.trace(sc, [0, 1, 0], [[0.3, -1, 0.2]])
    expect = alb * sun.irradiance() * math.cos(th) / math.pi
    assert np.allclose(out[0], expect, rtol=1e-12)


def test_shadow_under_occluder() -> None:
    sun = S.Sun.from_degrees((0.0, 1.0, 0.0), 0.27, (1e5, 1e5, 1e5))
    mat = S.Diffuse((0.5, 0.5, 0.5))
    objs = (S.Plane((0, 0, 0), (0, 1, 0), mat), S.Sphere((0, 2, 0), 0.5, mat))
    sc = S.Scene(sky=S.ConstantSky((0.0, 0.0, 0.0)), sun=sun, objects=objs)
    out = T.trace(sc, [[0, 1, -3], [2, 1, -3]], S.normalize(np.array([[0.0, -1, 3], [0, -1, 3]])))
    assert np.all(out[0] == 0) and out[1, 0] > 1


def test_window_lets_sun_in() -> None:
    sc = get_scene("room")
    # floor point lit through the window: trace from it toward the sun
    sun = np.asarray(sc.sun.direction)
    t = 3.0 / sun[2]  # reach the z = 3 wall
    floor = np.array([0.0, 0.7, 3.0]) - t * sun
    if floor[1] > -1:  # move to the floor along the sun ray
        floor = floor - ((floor[1] + 1) / sun[1]) * sun
    assert np.allclose(T.trace(sc, floor + 1e-6 * sun, sun[None]), sc.sun.radiance)
    assert np.all(T.trace(sc, [0, 0, 0], [[0, 0, -1]]) < 1e3)  # a wall, not the sky


def test_area_light_diffuse_irradiance() -> None:
    # small emissive sphere straight above a plane: E = L·π·sin²α (exact for a sphere)
    r, h, le, alb = 0.5, 2.0, 3.0, 0.6
    sc = S.Scene(sky=S.ConstantSky((0.0, 0.0, 0.0)), objects=(
        S.Plane((0, 0, 0), (0, 1, 0), S.Diffuse((alb,) * 3)),
        S.Sphere((0, h, 0), r, S.Emissive((le,) * 3))))  # fmt: skip
    out = T.trace(sc, [0.01, 1, -1], S.normalize(np.array([[-0.01, -1, 1.0]])), area_samples=256)
    expect = alb * le * (r / h) ** 2
    # 256 area samples (fixed seed): measured −7.8e-5 relative; bound 2e-4
    assert out[0, 0] == pytest.approx(expect, rel=2e-4)


def test_determinism_and_builtin_scenes() -> None:
    d = S.normalize(np.random.default_rng(3).normal(size=(4000, 3)))
    for name in scene_names():
        sc = get_scene(name)
        a = T.trace(sc, [0, 0, 0], d, rng=5)
        assert a.shape == (4000, 3) and np.all(np.isfinite(a)) and np.all(a >= 0), name
        assert np.array_equal(a, T.trace(sc, [0, 0, 0], d, rng=5)), name
    assert np.allclose(T.trace(get_scene("furnace"), [0, 0, 0], d), 1.0)


def test_axes_orientation() -> None:
    sc = get_scene("axes")
    axes = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]])
    out = T.trace(sc, [0, 0, 0], axes)
    ref = [(1, 0.1, 0.1), (0.1, 1, 0.1), (1, 0.1, 1), (0.1, 1, 1), (0.1, 0.1, 1), (1, 1, 0.1)]
    assert np.allclose(out, ref)


def test_probe_radiance_render() -> None:
    from probes_synth.analytic import render

    em = render(T.probe_radiance(get_scene("axes")), "latlong", 16, samples_per_axis=2)
    assert np.all(np.isfinite(em.pixels)) and em.pixels.max() > 0.5


def test_primary_hits_threads_match_intersect() -> None:
    sc = get_scene("room")
    d = S.normalize(np.random.default_rng(4).normal(size=(5000, 3)))
    h = T.primary_hits(sc, [0, 0, 0], d, chunk=1000, threads=2)
    ref = T.intersect(T.pack(sc).geometry, np.zeros_like(d), d)
    assert np.array_equal(h.obj, ref.obj) and np.array_equal(h.t, ref.t)
