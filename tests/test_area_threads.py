"""The ``area`` filter on envmap's threads (plan chunks, supersample tables made one
ahead, the mip pyramid made while the plan is) must give the one-thread result bit for
bit: each texel's terms are summed in the same order."""

from __future__ import annotations

import numpy as np
import pytest

import envmap
from envmap import threads as _threads
from envmap.bench.core import clear_caches
from envmap.sampling import atlas, footprint
from envmap.sampling.maps import MAP_CACHE


def _source() -> envmap.EnvMap:
    # 1024×512 (≥ 4 × 2^17 texels: large enough for the pool and the pyramid ahead)
    # noise plus a bright compact sun, so every mip level carries weight
    rng = np.random.default_rng(11)
    px = rng.random((512, 1024, 3), dtype=np.float32)
    px[40:44, 300:304] = 5e3
    return envmap.EnvMap(px, "latlong")


@pytest.mark.parametrize(("target", "size"), [("cubemap", 128), ("angular", 256)])
@pytest.mark.parametrize("one_shot", [False, True, "banded"])
def test_area_threads_equal_one_thread(target, size, one_shot, monkeypatch):
    # ("banded": every level read from row bands and straight from the pixels, as a
    # large one-shot source is — its sums on the pool too, the bands built under a lock)
    src = _source()
    if one_shot == "banded":
        monkeypatch.setattr(footprint, "BANDED_ATLAS_BYTES", 0)
        monkeypatch.setattr(atlas, "_BAND_BYTES", 64 * 1032 * 3 * 4)  # 64-row bands
    results = []
    for n in (1, 2):
        clear_caches()
        em = envmap.EnvMap(src.pixels.copy(), src.projection)  # (no derived pyramid)
        with _threads.limit_threads(n):
            if one_shot:
                with MAP_CACHE.bypass():
                    out = envmap.convert(em, target, size)
            else:
                out = envmap.convert(em, target, size)
        results.append(out.pixels)
    step = out.meta["provenance"][-1]
    assert "samples=" in step and "samples=1x1" not in step  # (supersampled)
    assert np.array_equal(results[0], results[1])
