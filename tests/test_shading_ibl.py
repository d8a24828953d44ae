"""IBL shading (docs/conventions.md §5.3) against closed forms and probes_synth.reference_shading.

Each test names the specular form it checks: "normalised" (envmap default,
``k_S C_S P_{n(h)}(R_E)``) or "literal" (the course sum, ``k_S C_S (2/(h+1)) P_h``).
"""

from __future__ import annotations

import numpy as np
import pytest
from sphere_view import orthographic_sphere

import envmap
import probes_synth as ps
from envmap.shading import Material, prepare_environment

N_PIX = 32  # orthographic view of a unit sphere: ~800 shaded pixels


def _sphere_view(env, mat, n=N_PIX):
    """Render a unit sphere orthographically along +Z; returns (the rendering, the hit
    mask, the hit pixels' analytic normals (m, 3), the view vector E)."""
    r, hit, nrm = orthographic_sphere(mat, n, env=env)
    return r, hit, nrm, np.array([0.0, 0.0, -1.0])


def _rel(a, b):
    return float(np.sqrt(np.sum((a - b) ** 2) / np.sum(b**2)))


@pytest.fixture(scope="module")
def constant_env():
    L = np.array([0.5, 1.0, 2.0], dtype=np.float32)
    em = envmap.EnvMap(np.broadcast_to(L, (32, 64, 3)).copy(), "latlong")
    return L.astype(float), prepare_environment(em, chain_size=16, chain_method="brute",
                                                split_sun=False)  # fmt: skip


@pytest.mark.parametrize("h", [1.0, 50.0, 1000.0])
@pytest.mark.parametrize("model", ["phong", "blinn_phong"])
def test_constant_environment_closed_forms(constant_env, model, h):
    """Constant L: IBL diffuse = k_D C_D L; normalised specular = k_S C_S L;
    literal Phong = k_S C_S (2/(h+1)) L."""
    L, env = constant_env
    cd, cs = np.array([0.8, 0.5, 0.25]), np.array([0.9, 1.0, 0.7])
    mat = Material(model, tuple(cd), tuple(cs), 0.0, 0.6, 0.3, h, normalized=True)
    r, hit, _, _ = _sphere_view(env, mat, 16)
    diff = r.layers["ibl_diffuse"].reshape(-1, 3)[hit]
    spec = r.layers["ibl_specular"].reshape(-1, 3)[hit]
    # L00 of a constant map is exact (Σ Ω = 4π), but on 32 lat-long rows the texel
    # quadrature of Y20 is not exactly 0: Ē is off by 4.1e-4 (measured, deterministic),
    # bound 6e-4 (1.5×: only that quadrature may move it)
    np.testing.assert_allclose(diff, np.broadcast_to(0.6 * cd * L, diff.shape), rtol=6e-4)
    # brute prefilter, analytic normalisation (§4.1): the kernel sum over the 32×64
    # lat-long source (every level filters the full-resolution input) differs from 1 by
    # its discretisation error — per level 0 (n = 2048: discrete fallback), 8.0e-3
    # (n = 362, lobe ≈ a texel; brute's auto rule keeps analytic below 1e-2), 4.0e-4,
    # 4.0e-4, 8.1e-4 — and the lookup blends two levels.  Measured max relative error
    # per (model, h); bound 1.3× (all below the 1e-2 contract)
    measured = {("phong", 1.0): 7.2e-4, ("phong", 50.0): 4.0e-4, ("phong", 1000.0): 1.67e-3,
                ("blinn_phong", 1.0): 7.2e-4, ("blinn_phong", 50.0): 4.0e-4,
                ("blinn_phong", 1000.0): 6.62e-3}  # fmt: skip
    np.testing.assert_allclose(spec, np.broadcast_to(0.3 * cs * L, spec.shape),
                               rtol=1.3 * measured[model, h])  # fmt: skip
    lit = Material(model, tuple(cd), tuple(cs), 0.0, 0.6, 0.3, h, normalized=False)
    r2, _, _, _ = _sphere_view(env, lit, 16)
    spec2 = r2.layers["ibl_specular"].reshape(-1, 3)[hit]
    # literal = normalised / S, S written out (docs/conventions.md §5.3): Phong (h+1)/2, Blinn
    # 1/((1/π)∫_{N·ω>0} cos^h(θ/2) dω) = (h+2)/(8(1 − 2^{−(h+2)/2})); both maps read the
    # same chain texels, so only float32 rounding separates them (measured ≤ 1.2e-7 =
    # 1 ulp; bound 1e-6, a few ulp — the code's S would have to be right to 1e-6)
    s_closed = (h + 1) / 2 if model == "phong" else (h + 2) / (8 * (1 - 2 ** (-(h + 2) / 2)))
    np.testing.assert_allclose(spec2, spec / s_closed, rtol=1e-6)
    # and against the oracle: probes_synth's literal lobe under the same constant L at
    # normal incidence (the lobe never crosses the horizon there; Blinn estimate with
    # 4096 stratified samples, its 1 σ ≤ 1e-3 of the value)
    ref = ps.reference_shading(lambda d: np.broadcast_to(L, d.shape[:-1] + (3,)),
                               [[0.0, 0.0, -1.0]], [[0.0, 0.0, -1.0]],
                               ps.Material(model, (0.0, 0.0, 0.0), tuple(cs), 0.0, 0.0, 0.3, h,
                                           normalized=False), samples=4096)  # fmt: skip
    centre = r2.layers["ibl_specular"][8, 8].astype(float)  # N·E = 0.998 at pixel (8, 8)
    # measured |rel. diff| ≤ 1.5e-3 (Phong h = 50: the prefilter's kernel sum, above;
    # Blinn ≤ 4e-4, its reference noise ≤ 2.3e-5 relative); bound 3e-3 (2×)
    np.testing.assert_allclose(centre, ref.specular[0], rtol=3e-3)


@pytest.fixture(scope="module")
def sky_sun():
    scene = ps.get_scene("sky_sun")
    em = ps.render_probe(scene, "cubemap", 64, samples_per_axis=2)
    return scene, prepare_environment(em, chain_size=64, chain_method="auto")


BINS = {"normal": (0.9, 1.01), "facing": (0.5, 0.9), "oblique": (0.2, 0.5), "grazing": (0, 0.2)}


def _errors(scene, env, model, h, k_d=0.0, k_s=1.0):
    mat = Material(model, (0.6, 0.6, 0.6), (1, 1, 1), 0.0, k_d, k_s, h, normalized=True)
    r, hit, nrm, e = _sphere_view(env, mat)
    a = r.image.reshape(-1, 3)[hit].astype(float)
    ref = ps.reference_shading(scene, nrm, e, mat, samples=256, batches=4)  # the same material
    cosv = nrm @ e
    out = {}
    for name, (lo, hi) in BINS.items():
        s = (cosv >= lo) & (cosv < hi)
        out[name] = _rel(a[s], ref.value[s])
    return out, float(np.sqrt(np.sum(ref.error**2) / np.sum(ref.value**2)))


def test_ibl_diffuse_matches_reference(sky_sun):
    """SH (order 2) diffuse of the residual + the extracted sun vs the Lambert reference."""
    scene, env = sky_sun
    err, ref_err = _errors(scene, env, "phong", 1.0, k_d=1.0, k_s=0.0)
    print("diffuse", err)
    # order-2 SH of the smooth residual sky + exact sun: measured ≤ 0.63 % in every
    # bin (reference noise ~0.2 %, deterministic seeds); bound 0.9 % (1.4×)
    assert max(err.values()) < 0.009


# measured rel. RMSE for cos θ_v ≥ 0.5 (64² cube probe, chain N0 = 64, auto):
# h = 1: 12.2 % (the lobe is clipped by the horizon in the reference), 10: 4.6 %,
# 50: 3.6 %, 200: 5.9 %, 1000: 1.8 %; bounds ≈ 1.25 × those (deterministic inputs and
# seeds: the margin only absorbs platform differences in OpenCV's remap weights)
PHONG_FACING_BOUND = {1.0: 0.15, 10.0: 0.058, 50.0: 0.045, 200.0: 0.074, 1000.0: 0.023}
# measured rel. RMSE in the "normal" bin (cos θ_v ≥ 0.9): 11.2 %, 6.4 %, 6.0 %
BLINN_NORMAL_BOUND = {10.0: 0.14, 200.0: 0.08, 1000.0: 0.075}


@pytest.mark.parametrize("h", [1.0, 10.0, 50.0, 200.0, 1000.0])
def test_ibl_phong_specular_vs_reference(sky_sun, h):
    """Normalised Phong specular (P_h at R_E from the chain, sun as a light) vs the
    reflectance integral; where the prefiltered approximation breaks."""
    scene, env = sky_sun
    err, ref_err = _errors(scene, env, "phong", h)
    print("phong", h, {k: round(v, 4) for k, v in err.items()}, ref_err)
    assert max(err["normal"], err["facing"]) < PHONG_FACING_BOUND[h]
    if h <= 50:
        # grazing: the lobe about R_E dips below the horizon (the reference clips it,
        # the map cannot): the error grows well beyond the facing one
        assert err["grazing"] > 2 * err["normal"]


@pytest.mark.parametrize("h", [10.0, 200.0, 1000.0])
def test_ibl_blinn_specular_breaks_at_oblique_views(sky_sun, h):
    """Normalised Blinn–Phong via P_{h/4}: §3.3's /4 rule holds only near V = N; the
    true Blinn lobe narrows and loses energy (∝ cos θ_v) at oblique views."""
    scene, env = sky_sun
    err, _ = _errors(scene, env, "blinn_phong", h)
    print("blinn", h, {k: round(v, 4) for k, v in err.items()})
    assert err["normal"] < BLINN_NORMAL_BOUND[h]
    # measured: grazing 95-590 % (h = 10 … 1000), 8-99 × the normal bin
    assert err["grazing"] > 0.5
    assert err["grazing"] > 5 * err["normal"]


def test_irradiance_map_diffuse_equals_sh_diffuse(sky_sun):
    """Diffuse from an Ē map (sh_irradiance_map of the same map) vs from the SH: the
    map is sampled bilinearly at 32² per face, Ē is smooth (order 2)."""
    from envmap.prefilter import sh_irradiance_map

    scene, env = sky_sun
    full = prepare_environment(env.radiance, chain=env.chain, split_sun=False)
    e_map = sh_irradiance_map(env.radiance, "cubemap", 32)
    irr = prepare_environment(env.radiance, chain=env.chain, irradiance=e_map)
    mat = Material("phong", (0.6, 0.6, 0.6), k_D=1.0, k_S=0.0)
    a = _sphere_view(full, mat, 16)[0].layers["ibl_diffuse"]
    b = _sphere_view(irr, mat, 16)[0].layers["ibl_diffuse"]
    # measured 3.6e-4 (bilinear reads of the 32² Ē map); bound 5e-4 (1.4×)
    assert _rel(b, a) < 5e-4
