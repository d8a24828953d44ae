"""Mip chains with analytic suns (``sun=`` of envmap.prefilter, issue 13 part 1).

References, all written here independently of the code under test:

* the cap quadrature (:func:`envmap.prefilter.sun.sun_lobe_integral`) against a fine 2-D
  midpoint rule in the cap's own polar coordinates (smooth there: the cap's rim is a
  coordinate line);
* lookups against the full-resolution integral over the source texels,
  ``((n+1)/2π) Σ Ω L max(R·d, 0)^n``;
* shading against ``probes_synth.reference_shading`` (sky by lobe sampling, the sun
  disk integrated over its cap).

Relative error of a lookup: ``|got − ref| / max(ref, 1e-3 × mean radiance)`` per channel
(the mean radiance ``Σ Ω L / 4π`` of the source), the largest channel per direction; the
floor keeps near-black values from inflating it without hiding the dark side of a
terminator (1e-3 of the mean sky is far below any sky value here).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from full_res_reference import cap_midpoint, mean_radiance, phong_reference, rel_error
from sphere_view import orthographic_sphere

import envmap
import probes_synth as ps
from envmap.cli import main
from envmap.errors import UsageError
from envmap.prefilter import load_mipchain, load_mipchain_exr, save_mipchain, save_mipchain_exr
from envmap.prefilter.sun import extract_suns, sun_lobe_integral
from envmap.shading import Camera, Material, ShadingScene, Sphere, prepare_environment, render
from probes_synth.scene import DaylightSky, Scene, Sun

SUN_DIR = np.array([0.35, 0.6, 0.55]) / np.linalg.norm([0.35, 0.6, 0.55])
MAX_OMEGA = 0.02  # extract_sun's default max_solid_angle: the largest cap accepted


# ---- independent references ------------------------------------------------------------
def _cap_brute(axes, s, omega, kernel, n_t=600):
    """∫_cap kernel(R·ω) dω by the midpoint rule in the cap's polar coordinates
    (:func:`full_res_reference.cap_midpoint`, ``n_t × 2n_t`` points), for each axis R."""
    pts, w = cap_midpoint(s, omega, n_t)
    return np.array([float(np.sum(kernel(pts @ r) * w)) for r in axes])


# ---- the cap quadrature -----------------------------------------------------------------
def _axes_about(s, betas):
    a = np.cross(s, [0.0, 0.0, 1.0])
    a /= np.linalg.norm(a)
    return np.array([math.cos(b) * s + math.sin(b) * a for b in betas])


@pytest.mark.parametrize("n", [1.0, 8.0, 64.0, 512.0, 2048.0])
@pytest.mark.parametrize("omega", [MAX_OMEGA, 1e-3])
def test_phong_cap_quadrature_vs_brute(n, omega):
    """64-node rule vs a 600 × 1200 midpoint rule over the cap, at axes inside the cap,
    on its rim (the terminator) and outside; ≤ 1e-4 of the value (or of 1e-6 of the
    sun's flux where the value is below that)."""
    rho = math.acos(1.0 - omega / (2.0 * math.pi))
    betas = [0.0, 0.3 * rho, 0.9 * rho, 0.999 * rho, rho, 1.001 * rho, 1.1 * rho, 1.5 * rho,
             2.0 * rho, 3.0 * rho]  # fmt: skip
    axes = _axes_about(SUN_DIR, betas)
    got = sun_lobe_integral(axes, SUN_DIR, omega, n, "phong")
    ref = _cap_brute(axes, SUN_DIR, omega,
                     lambda c: (n + 1) / (2 * math.pi) * np.maximum(c, 0.0) ** n)  # fmt: skip
    err = np.abs(got - ref) / np.maximum(ref, 1e-6)
    print(f"\nphong n={n:g} Ω={omega}: max rel {err.max():.2e}")
    # measured ≤ 2.3e-5 (n = 2048, Ω = 0.02; 6.2e-6 at n = 512, ≤ 3e-7 for Ω = 1e-3);
    # the stated bound of the quadrature is 1e-4
    assert err.max() <= 1e-4


@pytest.mark.parametrize("alpha", [0.005, 0.05, 0.5, 1.0])
def test_ggx_cap_quadrature_vs_brute(alpha):
    """GGX kernel K_α (Karis' split-sum kernel, written out here: D(h)·max(c, 0)/4 with
    (n·h)² = (1 + c)/2, normalised numerically over the hemisphere) over the largest cap."""
    a2 = alpha * alpha

    def k_raw(c):
        x = 0.5 * (1.0 + c)
        return a2 / (math.pi * (x * (a2 - 1.0) + 1.0) ** 2) * np.maximum(c, 0.0) / 4.0

    # normalisation: ∫ K dω = 2π ∫_0^1 K(c) dc, midpoint rule in θ (fine near c = 1)
    th = (np.arange(400000) + 0.5) / 400000 * (math.pi / 2)
    total = 2 * math.pi * np.sum(k_raw(np.cos(th)) * np.sin(th)) * (math.pi / 2) / 400000
    rho = math.acos(1.0 - MAX_OMEGA / (2.0 * math.pi))
    axes = _axes_about(SUN_DIR, [0.0, 0.5 * rho, 0.999 * rho, rho, 1.001 * rho, 1.5 * rho,
                                 3.0 * rho])  # fmt: skip
    got = sun_lobe_integral(axes, SUN_DIR, MAX_OMEGA, alpha, "ggx")
    ref = _cap_brute(axes, SUN_DIR, MAX_OMEGA, lambda c: k_raw(c) / total, n_t=800)
    err = np.abs(got - ref) / np.maximum(ref, 1e-6)
    print(f"\nggx α={alpha}: max rel {err.max():.2e}")
    # measured ≤ 8.4e-6 (α = 0.005); bound 1e-4 as for Phong
    assert err.max() <= 1e-4


# ---- lookups ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def sky_sun_cube():
    """probes_synth's sky_sun (a 0.27° sun at 1e5 × the zenith) as a 6 × 32² cube."""
    return ps.render_probe(ps.get_scene("sky_sun"), "cubemap", 32, samples_per_axis=2)


@pytest.fixture(scope="module")
def sun1000_latlong():
    """A 3° sun at 1000 × the sky's mean radiance, 64 × 128 lat-long."""
    sky = DaylightSky(tuple(SUN_DIR))
    mean = mean_radiance(ps.render_probe(Scene(sky=sky), "latlong", 32, samples_per_axis=2))
    scene = Scene(sky=sky, sun=Sun.from_degrees(tuple(SUN_DIR), 3.0, tuple(1000.0 * mean)))
    return ps.render_probe(scene, "latlong", 64, samples_per_axis=2)


def _samples(rng, count, level_h, near):
    """``count`` directions (uniform on the sphere, or within 12° of the sun) and
    exponents log-uniform in [1, 2048], 30 % of them snapped to the level exponents."""
    if near:
        t = rng.uniform(0.0, math.radians(12.0), count)
        a = np.cross(SUN_DIR, rng.normal(size=(count, 3)))
        a /= np.linalg.norm(a, axis=1)[:, None]
        d = np.cos(t)[:, None] * SUN_DIR + np.sin(t)[:, None] * a
    else:
        d = rng.normal(size=(count, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    h = np.exp(rng.uniform(0.0, math.log(2048.0), count))
    snap = rng.random(count) < 0.3
    h[snap] = rng.choice(level_h, int(snap.sum()))
    return d, h


def _lookup_errors(em):
    """{(sun, set): rel errors (2000,)} for chains of 6 levels at N0 = 32 whose level
    exponents span [1, 2048] (s = 11, b = 0: h = 2048, 445.7, 97.0, 21.1, 4.6, 1)."""
    floor = 1e-3 * mean_radiance(em)
    out = {}
    for sun in ("off", "on"):
        chain = envmap.prefilter(em, "phong", levels=6, size=32, gloss_scale=11.0,
                                 gloss_bias=0.0, sun=sun)  # fmt: skip
        for near in (False, True):
            d, h = _samples(np.random.default_rng(7), 2000, np.array(chain.material_exponents),
                            near)  # fmt: skip
            ref = phong_reference(em, d, h)
            got = chain.lookup(d, h).astype(np.float64)
            out[sun, "near sun" if near else "uniform"] = rel_error(got, ref, floor)
    for k, e in out.items():
        print(f"  sun={k[0]:<3} {k[1]:<8} max {e.max():.3e}  median {np.median(e):.3e}")
    return out


# measured (uniform / within 12° of the sun; max, median):
#   sky_sun 6×32²:   off 2.28 / 9.93, 3.6e-2 / 0.207;  on 0.386 / 0.939, 2.4e-2 / 1.6e-2
#   3° sun ×1000:    off 4.94 / 7.77, 3.6e-2 / 0.212;  on 0.384 / 0.726, 2.4e-2 / 1.4e-2
# (with the spread-matched level blend, test_chain_blend.py: the "on" maxima unchanged,
# medians 1.97e-2 / 1.41e-2 and 2.06e-2 / 1.28e-2; "off" max 2.09 / 7.37 and 4.94 / 7.69)
# What remains with the sun on is the residual's coarse levels (faces of 2² and 1² for
# h ≤ 4.6, the linear blend across 2.2 octaves per level) and, at n ≳ 500, a lobe
# narrower than a source texel, where the texel sum itself is a poor quadrature.  Bounds:
# ≈ 1.3 × the measured "on" values; and "on" at least 5× better near the sun.
LOOKUP_BOUNDS = {
    "sky_sun": {"uniform": (0.5, 0.032), "near sun": (1.25, 0.021)},
    "sun1000": {"uniform": (0.5, 0.032), "near sun": (0.95, 0.019)},
}


@pytest.mark.parametrize("name", ["sky_sun", "sun1000"])
def test_lookup_sun_on_vs_off(name, sky_sun_cube, sun1000_latlong):
    em = sky_sun_cube if name == "sky_sun" else sun1000_latlong
    print(f"\n{name}")
    err = _lookup_errors(em)
    for which, (mx, med) in LOOKUP_BOUNDS[name].items():
        on = err["on", which]
        assert on.max() <= mx and np.median(on) <= med
    near_off, near_on = err["off", "near sun"], err["on", "near sun"]
    assert near_off.max() >= 5 * near_on.max()
    assert np.median(near_off) >= 5 * np.median(near_on)


def test_lookup_at_a_level_exponent_near_the_terminator(sun1000_latlong):
    """At level 3's own exponent (h = 21.1, faces of 4²: the terminator falls between its
    texels), at the texel centres of a 6 × 32² cube within 30° of the sun: no blend
    between levels, so what is left is the level's bilinear read across the terminator
    (off) or the residual's and the disk model's error (on)."""
    em = sun1000_latlong
    floor = 1e-3 * mean_radiance(em)
    d = envmap.EnvMap(np.zeros((6, 32, 32, 1), np.float32), "cubemap").directions()
    d = d.reshape(-1, 3)
    d = d[d @ SUN_DIR > math.cos(math.radians(30.0))]
    res = {}
    for sun in ("off", "on"):
        chain = envmap.prefilter(em, "phong", levels=6, size=32, gloss_scale=11.0,
                                 gloss_bias=0.0, sun=sun)  # fmt: skip
        assert chain.levels[3].size == 4
        h = np.full(len(d), chain.material_exponents[3])
        res[sun] = rel_error(chain.lookup(d, h).astype(float), phong_reference(em, d, h), floor)
    print(
        f"\nh = 21.1 within 30° of the sun ({len(d)} directions): off max "
        f"{res['off'].max():.3e}, on max {res['on'].max():.3e}"
    )
    # measured: off 0.999, on 3.12e-2; bounds 1.3 × on, and off ≥ 10 × on
    assert res["on"].max() <= 0.04
    assert res["off"].max() >= 10 * res["on"].max()


# ---- k suns, modes, files ------------------------------------------------------------------
def _two_sun_map(third_share=0.0):
    """Constant sky 1 on 64 × 128 lat-long plus uniform disks: sun A (flux 3× the sky's),
    sun B (1.5×), and optionally a faint third."""
    em = envmap.EnvMap(np.ones((64, 128, 3), np.float32), "latlong")
    d = em.directions()
    om = em.solid_angle
    sky = float(np.sum(om))
    px = em.pixels.copy()
    for axis, share in (((0.3, 0.8, 0.5), 3.0), ((-0.7, 0.2, -0.6), 1.5),
                        ((0.1, -0.5, 0.85), third_share)):  # fmt: skip
        if share <= 0:
            continue
        a = np.asarray(axis) / np.linalg.norm(axis)
        disk = d @ a >= math.cos(math.radians(4.0))
        px[disk] += share * sky / float(np.sum(om[disk]))
    return em.with_pixels(px)


def test_k_suns_rule_and_flux():
    """extract_suns (10 % rule): two suns above 10 % of the flux are split out, brightest
    first, a third at 3.5 % is not; the flux is conserved: Σ E⊥ + residual = original
    (float32 storage).  A chain's rule (≥ 1 %, SUN_MIN_FLUX_SHARE) takes all three."""
    em = _two_sun_map(third_share=0.2)
    suns, res = extract_suns(em)
    assert len(suns) == 2
    dirs = np.array([s.direction for s in suns])
    want = np.array([(0.3, 0.8, 0.5), (-0.7, 0.2, -0.6)])
    want /= np.linalg.norm(want, axis=1)[:, None]
    # centroids of the texelised disks: within half a texel (1.4°) of the axes
    assert np.all(np.degrees(np.arccos(np.sum(dirs * want, axis=1))) < 1.4)

    def flux(m):
        return np.tensordot(m.solid_angle, m.pixels.astype(np.float64), axes=2)

    total = sum(s.irradiance() for s in suns) + flux(res)
    np.testing.assert_allclose(total, flux(em), rtol=1e-6)  # measured 2e-8 (float32 fill)
    chain = envmap.prefilter(em, "phong", levels=3, size=8, sun="auto")
    assert len(chain.suns) == 3
    third = np.array([0.1, -0.5, 0.85]) / np.linalg.norm([0.1, -0.5, 0.85])
    assert math.degrees(math.acos(min(1.0, float(np.dot(chain.suns[2].direction, third))))) < 1.4


def test_sun_modes(sky_sun_cube):
    plain = envmap.EnvMap(np.ones((16, 32, 3), np.float32), "latlong")
    with pytest.raises(UsageError, match="no compact sun"):
        envmap.prefilter(plain, levels=2, size=4, sun="on")
    with pytest.raises(UsageError, match="sun mode"):
        envmap.prefilter(plain, levels=2, size=4, sun="sometimes")
    a = envmap.prefilter(plain, levels=2, size=4, sun="auto")
    b = envmap.prefilter(plain, levels=2, size=4, sun="off")
    assert a.suns == () and all(np.array_equal(x.pixels, y.pixels)
                                for x, y in zip(a.levels, b.levels, strict=True))  # fmt: skip
    assert envmap.prefilter(sky_sun_cube, levels=2, size=4).suns == ()  # default off
    on = envmap.prefilter(sky_sun_cube, levels=2, size=4, sun="on")
    assert len(on.suns) == 1

    # the levels hold the residual: the sun's flux E⊥ is missing from their flux
    def flux(m):
        return np.tensordot(m.solid_angle, m.pixels.astype(np.float64), axes=3)

    off = envmap.prefilter(sky_sun_cube, levels=2, size=4, sun="off")
    np.testing.assert_allclose(flux(on.levels[1]) + on.suns[0].irradiance(),
                               flux(off.levels[1]), rtol=2e-3)  # fmt: skip


def test_ggx_chain_sun(sun1000_latlong):
    """A ggx chain with a sun: lookups by roughness add the GGX cap integral; at the
    brightest point a mirror level (r = 0) returns the sun's radiance + the residual."""
    chain = envmap.prefilter(sun1000_latlong, "ggx", levels=5, size=16, sun="on")
    s = np.asarray(chain.suns[0].direction)
    v0 = chain.lookup(s[None], roughness=0.0)[0]
    no = chain.lookup(s[None], roughness=0.0, suns=False)[0]
    np.testing.assert_allclose(v0 - no, chain.suns[0].radiance, rtol=1e-6)
    # roughness 1: the kernel is wide, the sun term is ∫_cap K/∫K ≈ Ω K(1)/∫K (cap tiny)
    v1 = chain.lookup(s[None], roughness=1.0)[0] - chain.lookup(s[None], roughness=1.0,
                                                                suns=False)[0]  # fmt: skip
    k1 = 1.0 / (math.pi * 4.0)  # α = 1: D = 1/π, K(1) = D/4
    i1 = 0.25  # ∫ K dω at α = 1 (ggx module notes: I(1) = 1/4)
    want = chain.suns[0].irradiance() * k1 / i1
    np.testing.assert_allclose(v1, want, rtol=2e-3)  # measured 6e-4: K varies over the cap


@pytest.mark.parametrize("form", ["folder", "exr"])
def test_files_carry_the_suns(sky_sun_cube, tmp_path, form):
    chain = envmap.prefilter(sky_sun_cube, levels=6, size=32, sun="on")
    if form == "folder":
        save_mipchain(chain, tmp_path / "c")
        back = load_mipchain(tmp_path / "c")
    else:
        save_mipchain_exr(chain, tmp_path / "c.exr")
        back = load_mipchain_exr(tmp_path / "c.exr")
    assert back.suns == chain.suns  # exact: float reprs
    d = np.random.default_rng(1).normal(size=(200, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    np.testing.assert_array_equal(back.lookup(d, 37.0), chain.lookup(d, 37.0))


def test_cli_sun_flag_and_info(sky_sun_cube, tmp_path, capsys):
    src = tmp_path / "sky.exr"
    envmap.save(sky_sun_cube, src, layout="hstrip")
    assert main(["prefilter", str(src), str(tmp_path / "c.exr"), "--size", "32",
                 "--levels", "6", "--sun", "on"]) == 0  # fmt: skip
    assert main(["prefilter", str(src), str(tmp_path / "c"), "--sun", "maybe"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "sun mode" in err
    plain = tmp_path / "plain.exr"
    envmap.save(envmap.EnvMap(np.ones((16, 32, 3), np.float32), "latlong"), plain)
    assert main(["prefilter", str(plain), str(tmp_path / "p"), "--sun", "on"]) == 2
    capsys.readouterr()
    assert main(["info", str(tmp_path / "c.exr")]) == 0
    out = capsys.readouterr().out
    assert "6 levels" in out and "h 2048" in out and "sun 0: direction" in out
    assert main(["prefilter", str(src), str(tmp_path / "f"), "--size", "32", "--levels",
                 "3", "--sun", "auto"]) == 0  # fmt: skip
    capsys.readouterr()
    assert main(["info", str(tmp_path / "f"), "--json"]) == 0
    import json

    info = json.loads(capsys.readouterr().out)
    assert [e["size"] for e in info["levels"]] == [32, 16, 8]
    (sun,) = info["suns"]
    # the scene's sun direction, within a texel of the 6 × 32² source (2.8°)
    ang = math.degrees(math.acos(min(1.0, float(np.dot(sun["direction"], SUN_DIR)))))
    assert ang < 2.8
    assert 0.0 < sun["flux_share"] < 1.0


# ---- shading: the sun is counted once -------------------------------------------------------
def _sphere(env, mat, n=24):
    r, hit, nrm = orthographic_sphere(mat, n, env=env)
    return r.image.reshape(-1, 3)[hit].astype(float), nrm


@pytest.fixture(scope="module")
def big_sun_scene():
    """A 2° sun at 1000 × the sky, facing the viewer (so the sphere reflects it); 2°
    so that its region in the 6 × 32² cube (the disk and the texels its rim touches)
    stays under the 0.02 sr of a compact sun."""
    sun_dir = np.array([0.2, 0.3, -0.93]) / np.linalg.norm([0.2, 0.3, -0.93])
    sky = DaylightSky(tuple(SUN_DIR))
    mean = mean_radiance(ps.render_probe(Scene(sky=sky), "latlong", 32, samples_per_axis=2))
    scene = Scene(sky=sky, sun=Sun.from_degrees(tuple(sun_dir), 2.0, tuple(1000.0 * mean)))
    em = ps.render_probe(scene, "cubemap", 32, samples_per_axis=2)
    return scene, prepare_environment(em, chain_size=32)


def _rms(x, ref, sel):
    return float(np.sqrt(np.sum((x[sel] - ref[sel]) ** 2) / np.sum(ref[sel] ** 2)))


# measured relative RMS error over the sphere's pixels whose reference is ≥ 1 % of the
# brightest (24² orthographic view, Phong, normalised, k_S = 1, k_D = 0):
#   h        chain's sun   light's sun (point)   both (counted twice)
#   10       6.07e-2       6.06e-2               0.601
#   200      1.67e-2       2.91e-2               0.938
#   2048     0.260         0.582                 0.421
# At h = 10 the residual's chain dominates (the sun's lobe is wide, point ≈ disk); at
# 2048 the 24² image samples a highlight narrower than a pixel.  Bounds ≈ 1.25 × the
# chain's value; counting the sun twice is ≥ 1.5 × worse at every h.
SHADING_BOUNDS = {10.0: 0.076, 200.0: 0.021, 2048.0: 0.33}


@pytest.mark.parametrize("h", [10.0, 200.0, 2048.0])
def test_shading_counts_the_sun_once(big_sun_scene, h):
    """prepare_environment puts the sun in the chain (its specular: the cap integral)
    and the light adds only its diffuse term: vs reference_shading, better than the
    light's point specular and than both at once."""
    from dataclasses import replace

    scene, env = big_sun_scene
    assert env.sun_in_chain and env.sun is not None
    light_only = replace(env, chain=replace(env.chain, suns=()))  # the light's specular
    no_sun = replace(light_only, sun=None)
    mat = Material("phong", (0.6, 0.6, 0.6), (1, 1, 1), 0.0, 0.0, 1.0, h, normalized=True)
    got, nrm = _sphere(env, mat)
    light, _ = _sphere(light_only, mat)
    none, _ = _sphere(no_sun, mat)
    both = got + light - none
    ref = ps.reference_shading(scene, nrm, np.array([0.0, 0.0, -1.0]), mat, samples=256,
                               batches=4).value  # fmt: skip
    lum = ref.sum(axis=1)
    sel = lum >= 0.01 * lum.max()
    e = {k: _rms(v, ref, sel) for k, v in (("chain", got), ("light", light), ("both", both))}
    print(f"\nh={h:g}: " + "  ".join(f"{k} {v:.3e}" for k, v in e.items()))
    assert e["chain"] <= SHADING_BOUNDS[h]
    assert e["both"] >= 1.5 * e["chain"]
    if h >= 200:
        assert e["light"] >= 1.5 * e["chain"]


def test_chain_sun_highlight_is_shadowed(big_sun_scene):
    """An occluder far along the sun's direction (outside the view, 8° seen from the
    sphere > the sun's 2°) shadows the whole sphere: with shadows its IBL specular and
    diffuse equal those of the environment without the sun, exactly; without shadows
    the highlight is there."""
    from dataclasses import replace

    _, env = big_sun_scene
    s = np.asarray(env.sun.direction)
    mat = Material("phong", (0.6, 0.6, 0.6), (1, 1, 1), 0.0, 0.5, 0.5, 200.0, normalized=True)
    cam = Camera((0, 0, -5), (0, 0, 0), (0, 1, 0), 16, 16, "orthographic", ortho_height=2.0)
    shapes = (Sphere((0, 0, 0), 1, "m"), Sphere(tuple(20.0 * s), 3.0, "m"))
    no_sun = replace(env, chain=replace(env.chain, suns=()), sun=None)

    def img(e, shadows):
        r = render(ShadingScene(cam, shapes, {"m": mat}, (), e), background=False,
                   shadows=shadows)  # fmt: skip
        return r.image.astype(np.float64)

    shadowed, bare = img(env, True), img(no_sun, True)
    np.testing.assert_array_equal(shadowed, bare)
    lit = img(env, False)
    print(f"\nunshadowed max {lit.max():.4g}, shadowed max {bare.max():.4g}")
    assert lit.max() > 5 * bare.max()  # measured 9.14 vs 0.82 (11×): the sun's highlight
