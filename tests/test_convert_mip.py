"""The ``area`` filter's solid-angle weighted mip levels (envmap.sampling.mip,
issue 18: four strided taps instead of a reduction over interleaved axes) against a
float64 brute force written here: each coarse texel is the Ω·valid weighted mean of
its 2×2 block."""

from __future__ import annotations

import numpy as np
import pytest

from envmap import projections
from envmap.sampling import mip


@pytest.mark.parametrize(
    ("name", "size"),
    [("latlong", 64), ("cubemap", 16), ("mirror_ball", 32), ("angular", 32),
     ("dual_paraboloid", 16), ("octahedral", 32)],
)  # fmt: skip
def test_downsample2_is_weighted_block_mean(name, size, monkeypatch):
    monkeypatch.setattr(mip, "_BAND_ELEMS", 512)  # several bands of coarse rows
    proj = projections.get(name)
    shape = proj.shape(size)
    px = np.random.default_rng(0).random(shape + (3,), dtype=np.float32)
    got = mip.downsample2(px, proj)
    w = np.broadcast_to(proj.texel_solid_angle(shape), shape).astype(np.float64)
    if proj.has_invalid_texels:
        w = w * proj.valid_mask(shape)
    lead, (h, wd) = shape[:-2], shape[-2:]
    want = np.zeros(lead + (h // 2, wd // 2, 3))
    for idx in np.ndindex(*lead, h // 2, wd // 2):
        *f, r, c = idx
        blk = (*f, slice(2 * r, 2 * r + 2), slice(2 * c, 2 * c + 2))
        ww = w[blk]
        if ww.sum() > 0:
            want[idx] = (px[blk].astype(np.float64) * ww[..., None]).sum((0, 1)) / ww.sum()
    # float64 sums rounded once to float32: ≤ half an ulp of values < 1 (6e-8)
    assert got.dtype == np.float32
    assert np.abs(got - want).max() <= 6e-8
