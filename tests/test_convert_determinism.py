"""A conversion's result must not depend on what an earlier call left in a cache.

Regression: ``point_maps`` used the full float32 direction table of the target grid when
some other code had already built it (``EnvMap.directions()`` of a map of that shape) and
the separable block generator otherwise; the two round differently in the last bit, so
``envmap convert`` in a process that had looked at a cube's directions wrote different
bytes from a fresh process (found by ``tests/test_batch.py``'s byte comparison after
``tests/test_chain_fullres.py`` in one session)."""

from __future__ import annotations

import numpy as np
import pytest

import envmap
from envmap.projections import get
from envmap.projections.base import _texel_dirs_cached


@pytest.mark.parametrize("to", ["cubemap", "latlong", "octahedral", "mirror_ball"])
@pytest.mark.parametrize("filt", ["nearest", "bilinear", "bicubic", "area"])
@pytest.mark.parametrize("size", [7, 8, 16])
def test_same_result_with_and_without_the_direction_table_cached(to, filt, size):
    if to == "octahedral" and size % 2:
        size += 1  # octahedral maps are N × N with N even
    rng = np.random.default_rng(3)
    src = envmap.EnvMap(rng.random((12, 24, 3), dtype=np.float32) * 4.0, "latlong")
    dst = get(to)
    _texel_dirs_cached.cache_clear()  # as in a fresh process
    envmap.sampling.MAP_CACHE.clear()
    fresh = envmap.convert(src, to, size=size, filter=filt)
    dst.texel_dirs(dst.shape(size), np.float32)  # what EnvMap.directions() builds
    envmap.sampling.MAP_CACHE.clear()
    again = envmap.convert(src, to, size=size, filter=filt)
    assert np.array_equal(fresh.pixels, again.pixels)  # bit for bit, not approximately
