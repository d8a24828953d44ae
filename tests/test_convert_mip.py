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


def test_pyramid_solid_angles_from_child_sums():
    """Where the texel solid angles are a quadrature (angular map), the pyramid weighs
    each coarser level by the 2×2 sums of the finer level's (the same integrals):
    every level as with the quadrature of that level itself (downsample2 alone), and
    the sums themselves within float64 rounding of it."""
    from envmap import projections
    from envmap.sampling.mip import downsample2, mip_pyramid

    proj = projections.get("angular")
    assert not proj.closed_form_solid_angle
    pix = np.random.default_rng(3).random((64, 64, 3), dtype=np.float32)
    got = mip_pyramid(pix, proj, 5)
    want = [pix]
    for _ in range(4):
        want.append(downsample2(want[-1], proj))
    for g, w in zip(got, want, strict=True):
        # measured identical; 1e-6 relative allows the weights' 1e-13 to flip roundings
        np.testing.assert_allclose(g, w, rtol=1e-6, atol=0)
    om = proj.texel_solid_angle((64, 64))
    sums = om.reshape(32, 2, 32, 2).sum(axis=(1, 3))
    direct = proj.texel_solid_angle((32, 32))
    ok = direct > 0
    assert np.abs(sums[ok] / direct[ok] - 1).max() < 1e-12  # measured 1.8e-15 at 64 → 32
    assert np.array_equal(sums > 0, ok)
