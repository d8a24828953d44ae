"""Flux of one-way conversions with the ``area`` filter (docs/projections.md, "Flux").

Scene: a black sky and a uniform sun disk of angular radius r = 3° and radiance L about
a fixed direction away from every disk rim (probes_synth).  Its flux is known from the
scene alone: ``Φ = L · 2π(1 − cos r)`` (the cap's solid angle).  The source lat-long
(64 rows, texels of 2.8°, so the sun is about two texels across) is rendered by
``probes_synth.render_probe``, which adds the disk exactly; it is then converted with
``area`` into every registered projection at the size that keeps the source's
resolution (``auto_size``) and at a quarter of it, and ``Σ Ω L`` of each result is
compared with Φ.  benchmarks/bench_flux.py measures all filters on larger maps.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import envmap
import probes_synth
from envmap import projections
from envmap.errors import UsageError
from envmap.metrics import flux
from envmap.sampling.resample import auto_size
from probes_synth.scene import ConstantSky, Scene, Sun

H = 64
SUN_DIR = (0.35, 0.6, 0.55)  # away from −Z (disk rims) and from z = 0 (paraboloid rims)
SUN_R_DEG = 3.0
SUN_L = 1000.0
#: the scene's flux, from the scene alone
PHI = SUN_L * 2 * math.pi * (1 - math.cos(math.radians(SUN_R_DEG)))

#: |Φ_area / Φ − 1| measured on this scene, per projection (same size / 4× down), %:
#: latlong 0 / 0.88, cubemap 0.09 / 0.73, mirror_ball 0.13 / 0.82, angular 0.16 / 0.27,
#: dual_paraboloid 0.18 / 0.27, octahedral 0.07 / 0.72.  Bounds: the largest of each
#: column with ≈ 35 % margin.  (Other sun positions give up to 1.2 % / 2.1 %; a sun
#: smaller than a texel up to 5 % / 11 % — `area` is not exactly flux-conserving for
#: compact sources, see docs/projections.md.)
BOUND = {1: 0.25e-2, 4: 1.2e-2}


@pytest.fixture(scope="module")
def source() -> envmap.EnvMap:
    sun = Sun.from_degrees(SUN_DIR, SUN_R_DEG, (SUN_L,) * 3)
    scene = Scene(sky=ConstantSky((0.0, 0.0, 0.0)), sun=sun)
    return probes_synth.render_probe(scene, "latlong", H, samples_per_axis=1, refine=1)


def valid_size(proj, size: int) -> int:
    size = max(int(size), 2)
    try:
        proj.check_shape(proj.shape(size))
    except UsageError:
        size += 1  # octahedral needs an even size
    return size


def test_the_source_holds_the_scenes_flux(source):
    """The renderer splats the disk exactly: measured |Φ_src/Φ − 1| = 3.7e-9; bound 1e-6
    (float32 storage)."""
    assert np.all(np.abs(flux(source) / PHI - 1) <= 1e-6)


@pytest.mark.parametrize("down", [1, 4], ids=["same", "4x-down"])
@pytest.mark.parametrize("target", projections.names())
def test_area_keeps_the_flux_of_a_sun(source, target, down):
    proj = projections.get(target)
    size = valid_size(proj, auto_size(source.projection, source.shape, proj) // down)
    out = envmap.convert(source, target, size, filter="area")
    err = np.abs(flux(out) / PHI - 1)
    assert np.all(err <= BOUND[down]), (target, size, err)


def test_point_filters_do_not(source):
    """Why ``area``: at 4× down the bilinear filter point-samples a sun that is smaller
    than the target texels, so most of the sun can vanish (measured on this scene:
    −99.4 % (angular) … +16.2 % (dual paraboloid); asserted: some target ≥ 50 % off)."""
    errs = []
    for target in projections.names():
        proj = projections.get(target)
        size = valid_size(proj, auto_size(source.projection, source.shape, proj) // 4)
        errs.append(float(flux(envmap.convert(source, target, size, "bilinear"))[0] / PHI - 1))
    assert max(abs(e) for e in errs) >= 0.5, errs
