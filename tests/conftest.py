"""Shared fixtures: analytic probes rendered once per session.

The renders are texel averages built with the tests' own geometry oracle
(``oracle_projections.render``), not with envmap's projections: expected images of
conversion tests then cannot share a fault with the code under test."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from oracle_projections import render as oracle_render

import probes_synth as ps
from probes_synth import SkySunPatches

#: smooth sky only (no sun, no patches): bilinear resampling error is tiny here, so
#: any orientation or seam mistake shows up as a large error
SMOOTH = SkySunPatches(sun_rgb=(0.0, 0.0, 0.0), sun_radius_deg=0.0, patches=())


@functools.lru_cache(maxsize=64)
def rendered(which: str, projection: str, size: int, samples_per_axis: int = 8):
    fn = {"probe": ps.DEFAULT_PROBE, "smooth": SMOOTH}[which]
    return oracle_render(fn, projection, size, samples_per_axis=samples_per_axis)


@pytest.fixture(scope="session")
def render_cached():
    return rendered


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
