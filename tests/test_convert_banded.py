"""A one-shot ``area`` conversion reads large source levels from row bands of their
atlas (:class:`envmap.sampling.atlas.BandedAtlas`, issue 18: the 8192×4096 chain's
working cube held the input and its padded copy together): the same numbers as the
whole atlas, for every projection's wrap rule."""

from __future__ import annotations

import numpy as np
import pytest

import envmap
from envmap import projections
from envmap.sampling import MAP_CACHE, atlas, footprint
from envmap.sampling.atlas import BandedAtlas, atlas_rows, build_atlas, remap_points

SIZES = {"latlong": 32, "cubemap": 16, "mirror_ball": 32, "angular": 32,
         "dual_paraboloid": 16, "octahedral": 32}  # fmt: skip


@pytest.mark.parametrize("name", list(SIZES))
def test_atlas_rows_are_rows_of_the_atlas(name):
    proj = projections.get(name)
    shape = proj.shape(SIZES[name])
    pix = np.random.default_rng(1).random(shape + (3,), dtype=np.float32)
    whole = build_atlas(pix, proj, 2)
    for r0, r1 in [(0, 5), (3, 11), (whole.shape[0] - 4, whole.shape[0])]:
        assert np.array_equal(atlas_rows(pix, proj, 2, r0, r1), whole[r0:r1])


@pytest.mark.parametrize("name", list(SIZES))
@pytest.mark.parametrize("interp", [0, 1, 2])  # nearest, bilinear, bicubic (widest)
def test_banded_lookup_equals_whole_atlas(name, interp, monkeypatch):
    proj = projections.get(name)
    shape = proj.shape(SIZES[name])
    pix = np.random.default_rng(2).random(shape + (3,), dtype=np.float32)
    whole = build_atlas(pix, proj, 3)
    rng = np.random.default_rng(3)
    ha, wa = whole.shape[:2]
    # points anywhere in the atlas, on band edges, outside it (read 0) and NaN
    xy = np.stack([rng.uniform(-1, wa, 4000), rng.uniform(-1, ha, 4000)], -1)
    xy[:50, 1] = np.arange(50) % 12 + 0.999  # straddling the 8-row band boundaries
    xy[50:60] = -10.0
    xy = xy.astype(np.float32)
    monkeypatch.setattr(atlas, "_BAND_BYTES", 8 * wa * 3 * 4)  # 8-row bands
    got = BandedAtlas(pix, proj, 3).lookup(xy, interp)
    want = remap_points(whole, xy, interp)
    assert np.array_equal(got, want)  # bit-identical: rows shift by whole numbers


#: atlas blocks a banded lookup reads straight from the pixels: the image of the
#: lat-long and the octahedral map, the cube's six faces; none where fix-ups lie inside
#: the image (the disks' and the dual paraboloid's texels outside their disks)
DIRECT = {"latlong": 1, "cubemap": 6, "mirror_ball": 0, "angular": 0,
          "dual_paraboloid": 0, "octahedral": 1}  # fmt: skip


@pytest.mark.parametrize("name", list(SIZES))
@pytest.mark.parametrize("interp", [0, 1, 2])  # nearest, bilinear, bicubic
def test_weighted_lookup_equals_whole_atlas(name, interp, monkeypatch):
    """The lookup of a plan's term (weightless points moved outside the atlas, as
    ``footprint`` stores them): straight from the pixels where the footprint allows,
    from the bands elsewhere — the whole atlas's numbers at the weighted points, 0 at
    the others; and the blocks it reads directly are the verbatim ones."""
    proj = projections.get(name)
    shape = proj.shape(SIZES[name])
    pix = np.random.default_rng(6).random(shape + (3,), dtype=np.float32)
    whole = build_atlas(pix, proj, 3)
    ha, wa = whole.shape[:2]
    rng = np.random.default_rng(7)
    xy = np.stack([rng.uniform(-1, wa, 5000), rng.uniform(-1, ha, 5000)], -1)
    xy[:40, 0] = np.arange(40) % 8 + 2.7  # (near the image's left edge and its pad)
    xy[40:80, 1] = ha - 1 - np.arange(40) % 8 * 0.4  # (near the bottom)
    wt = rng.random(5000).astype(np.float32)
    wt[rng.random(5000) < 0.3] = 0
    xy[wt == 0] = -10.0
    xy = xy.astype(np.float32)
    monkeypatch.setattr(atlas, "_BAND_BYTES", 8 * wa * 3 * 4)  # 8-row bands
    banded = BandedAtlas(pix, proj, 3)
    assert len(banded._direct_blocks()) == DIRECT[name]
    want = remap_points(whole, xy, interp)
    want[wt == 0] = 0
    got = banded.weighted_lookup(xy, wt, interp)
    if DIRECT[name] != 1:  # (one block only; the others are read with lookup)
        assert got is None
        return
    assert np.array_equal(got, want)


@pytest.mark.parametrize("name", ["latlong", "angular", "dual_paraboloid"])
def test_one_shot_area_convert_is_unchanged(name, monkeypatch):
    proj = projections.get(name)
    pix = np.random.default_rng(4).random(proj.shape(64) + (3,), dtype=np.float32)
    em = envmap.EnvMap(pix, name)
    want = envmap.convert(em, "cubemap", 12, filter="area").pixels
    calls = []
    real = BandedAtlas.lookup

    def spy(self, xy, interp):
        calls.append(self.pixels.shape)
        return real(self, xy, interp)

    monkeypatch.setattr(footprint, "BANDED_ATLAS_BYTES", 0)  # band every level
    monkeypatch.setattr(atlas, "_BAND_BYTES", 4096)
    monkeypatch.setattr(BandedAtlas, "lookup", spy)
    with MAP_CACHE.bypass():
        got = envmap.convert(envmap.EnvMap(pix, name), "cubemap", 12, filter="area").pixels
    assert calls  # the banded path ran
    assert np.array_equal(got, want)


def test_plan_too_large_for_the_cache_is_streamed(monkeypatch):
    """A plan the cache would refuse is applied term by term (never held whole) and
    reads large levels from bands: the same numbers as the cached plan."""
    pix = np.random.default_rng(5).random((64, 128, 3), dtype=np.float32)
    want = envmap.convert(envmap.EnvMap(pix, "latlong"), "cubemap", 12, filter="area").pixels
    MAP_CACHE.clear()
    monkeypatch.setattr(MAP_CACHE, "max_bytes", 1024)  # every plan is too large
    monkeypatch.setattr(footprint, "BANDED_ATLAS_BYTES", 0)
    monkeypatch.setattr(atlas, "_BAND_BYTES", 4096)
    seen = []
    real = footprint._plan_terms

    def spy(*a, **k):
        seen.append(1)
        return real(*a, **k)

    monkeypatch.setattr(footprint, "_plan_terms", spy)
    monkeypatch.setattr(footprint, "footprint_plan", None)  # the whole-plan path is not taken
    got = envmap.convert(envmap.EnvMap(pix, "latlong"), "cubemap", 12, filter="area").pixels
    assert seen
    assert np.array_equal(got, want)


@pytest.mark.parametrize("name", ["latlong", "cubemap", "mirror_ball"])
def test_plan_in_chunks_is_unchanged(name, monkeypatch):
    """The plan built over chunks of target rows / faces gives the same numbers as one
    pass over the whole target (each texel's terms in the same order)."""
    pix = np.random.default_rng(6).random((64, 128, 3), dtype=np.float32)
    size = {"latlong": 24, "cubemap": 12, "mirror_ball": 40}[name]
    want = envmap.convert(envmap.EnvMap(pix, "latlong"), name, size, filter="area").pixels
    MAP_CACHE.clear()
    monkeypatch.setattr(footprint, "_PLAN_CHUNK", 100)  # a few rows / one face per chunk
    got = envmap.convert(envmap.EnvMap(pix, "latlong"), name, size, filter="area").pixels
    assert np.array_equal(got, want)
