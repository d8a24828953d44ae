"""probes_synth.render_probe: texel averages of traced radiance, in every projection.

Tolerances: a spherical emitter's flux is its solid angle 2π(1 − √(1 − r²/d²)) to
≤ 1e-3 (the issue's bound; measured ≤ 2.7e-4 at these sizes thanks to the edge
refinement, ~5e-3 without it: also asserted at 3.6e-4); the furnace is exact up to
float32 storage (measured exactly 1, flux to 5.6e-15); orientation checks sample the
middle of each patch, where the colour is exact."""

from __future__ import annotations

import numpy as np
import pytest

import envmap
from probes_synth.analytic import SkySunPatches
from probes_synth.probe import render_probe
from probes_synth.scene import ConstantSky, Emissive, Scene, Sphere
from probes_synth.scenes import get_scene

SIZES = {
    "latlong": 96,
    "cubemap": 48,
    "mirror_ball": 128,
    "angular": 128,
    "dual_paraboloid": 64,
    "octahedral": 96,
}


@pytest.mark.parametrize("proj", envmap.projections.names())
def test_spherical_emitter_flux_is_its_solid_angle(proj):
    r, d = 1.0, 4.0
    scene = Scene(
        sky=ConstantSky((0.0, 0.0, 0.0)),
        objects=(Sphere((0.3, 0.5, d), r, Emissive((1.0, 1.0, 1.0))),),
    )
    exact = 2 * np.pi * (1 - np.sqrt(1 - r * r / (0.3**2 + 0.5**2 + d * d)))
    em = render_probe(scene, proj, SIZES[proj])
    err = em.flux()[0] / exact - 1
    print(f"\n{proj}: flux error {err:+.2e}")
    assert abs(err) <= 1e-3
    assert abs(err) <= 3.6e-4  # measured ≤ 2.74e-4 (dual paraboloid), deterministic


@pytest.mark.parametrize("proj", envmap.projections.names())
def test_furnace_integrates_to_4pi(proj):
    em = render_probe(get_scene("furnace"), proj, SIZES[proj] // 2, samples_per_axis=2)
    valid = em.valid
    assert np.allclose(em.pixels[valid], 1.0, rtol=0, atol=1.2e-7)
    # Σ Ω over valid texels: 4π for full-sphere maps; disks lose their partial rim texels
    om = np.sum(em.solid_angle * valid)
    assert np.allclose(em.flux(), om, rtol=2e-14, atol=0)  # float64 sums: 5.6e-15
    if not em.projection.has_invalid_texels:
        assert abs(om - 4 * np.pi) < 1e-14  # measured 1.8e-15


# the `axes` scene uses the patch colours of the analytic probe (+X red, −X green,
# +Y magenta, −Y cyan, +Z blue, −Z yellow)
AXES = {tuple(p.centre): np.array(p.rgb, float) for p in SkySunPatches().patches}


@pytest.mark.parametrize("proj", envmap.projections.names())
def test_axes_scene_lands_where_conventions_say(proj):
    em = render_probe(get_scene("axes"), proj, 32, samples_per_axis=2)
    p = em.projection
    for axis, want in AXES.items():
        d = np.array(axis, float)
        if p.name in ("mirror_ball", "angular") and axis == (0, 0, -1):
            if p.name == "mirror_ball":
                continue  # the whole 12° patch around −F is within ½ texel of the rim
            d = np.array([0.0, np.sin(np.radians(8)), -np.cos(np.radians(8))])  # 0.7 texel in
        got = envmap.sample(em, d, filter="nearest")
        assert np.allclose(got / got.max(), want / want.max(), atol=0.02), (p.name, axis, got)


def test_same_seed_same_image_and_seed_matters_for_area_lights():
    scene = get_scene("room")
    # 8×16 texels, 1 ray each (was 16×32 at 2² rays: 8× the work for the same check;
    # the room's area lights are sampled per ray: 98 % of the texels differ between seeds)
    a = render_probe(scene, "latlong", 8, samples_per_axis=1, seed=5)
    b = render_probe(scene, "latlong", 8, samples_per_axis=1, seed=5)
    c = render_probe(scene, "latlong", 8, samples_per_axis=1, seed=6)
    assert np.array_equal(a.pixels, b.pixels)
    assert not np.array_equal(a.pixels, c.pixels)


def test_sun_disk_flux_is_resolved():
    """The sun (0.27°, far below a texel at this size) is refined: its flux in the map
    is L_sun Ω_sun to ≤ 1e-3 of the sun's share (measured −1.07e-5, deterministic:
    also asserted at 1.5e-5)."""
    scene = get_scene("sky_sun")
    sun = scene.sun
    em = render_probe(scene, "latlong", 64)
    sky_only = render_probe(Scene(sky=scene.sky, sun=None, objects=scene.objects), "latlong", 64)
    sun_flux = (em.flux() - sky_only.flux()) / (np.array(sun.radiance) * sun.solid_angle)
    print(f"\nsun flux / exact: {sun_flux}")
    assert np.all(np.abs(sun_flux - 1) <= 1e-3)
    assert np.all(np.abs(sun_flux - 1) <= 1.5e-5)
