"""MipChain as one tiled, mip-mapped OpenEXR: bit-exact round trip and refusals."""

from __future__ import annotations

import json

import numpy as np
import OpenImageIO as oiio
import pytest

import envmap
from envmap.envmap import EnvMap
from envmap.errors import OutputFileError, UsageError
from envmap.prefilter.mipchain import MipChain, level_material_exponent
from envmap.prefilter.mipchain_exr import load_mipchain_exr, save_mipchain_exr


def _chain(
    proj: str, n0: int, levels: int, channels: int = 3, seed: int = 0, shapes=None
) -> MipChain:
    rng = np.random.default_rng(seed)
    p = envmap.projections.get(proj)
    lv = []
    for m in range(levels):
        shape = shapes[m] if shapes else p.shape(max(1, n0 >> m))
        px = rng.standard_normal(tuple(shape) + (channels,)).astype(np.float32) * 100.0
        meta = {"provenance": (f"level {m}",), "scale": 0.1 * (m + 1)}
        if m == 0:
            px.flat[0], px.flat[1] = np.float32(np.inf), np.float32(1e-42)  # inf, denormal
            meta["world_from_probe"] = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], float)
        lv.append(EnvMap(px, proj, meta))
    h = [level_material_exponent(m, levels, 10.0, 1.0) for m in range(levels)]
    n = [x / 4.0 + 1.0 / 3.0 for x in h]  # arbitrary non-round floats
    return MipChain(tuple(lv), "phong", tuple(n), tuple(h), gloss_scale=10.0, gloss_bias=1.0)


def _mip_info(path):
    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    try:
        spec = inp.spec()
        tiled = (spec.tile_width, spec.tile_height)
        sizes = []
        while inp.seek_subimage(0, len(sizes)):
            sizes.append((inp.spec().width, inp.spec().height))
            assert inp.read_image("float") is not None, inp.geterror()  # every level complete
        inp.seek_subimage(0, 0)
        attr = inp.spec().getattribute("envmap:mipchain")
        return tiled, sizes, attr, inp.spec().format
    finally:
        inp.close()


def _assert_same(a: MipChain, b: MipChain) -> None:
    assert b.num_levels == a.num_levels
    assert b.lobe == a.lobe
    assert b.lobe_exponents == a.lobe_exponents
    assert b.material_exponents == a.material_exponents
    assert (b.gloss_scale, b.gloss_bias) == (a.gloss_scale, a.gloss_bias)
    assert b.projection == a.projection
    for x, y in zip(a.levels, b.levels, strict=True):
        assert y.pixels.shape == x.pixels.shape
        assert y.pixels.tobytes() == x.pixels.tobytes()  # bit-exact
        assert dict(y.meta) == dict(x.meta)
        assert y == x


def test_cube_roundtrip_bit_exact(tmp_path):
    chain = _chain("cubemap", 16, 5)
    path = tmp_path / "chain.exr"
    assert save_mipchain_exr(chain, path) == [str(path)]
    back = load_mipchain_exr(path)
    _assert_same(chain, back)
    tiled, sizes, attr, fmt = _mip_info(path)
    assert tiled[0] > 0 and tiled[1] > 0
    assert fmt == oiio.TypeDesc("float")
    # the chain's levels are 96x16 … 6x1; OpenEXR's round-down chain goes on to 3x1, 1x1
    assert sizes[:5] == [(6 * (16 >> m), 16 >> m) for m in range(5)]
    assert sizes[5:] == [(3, 1), (1, 1)]
    info = json.loads(attr)
    assert info["layout"] == "hstrip" and len(info["levels"]) == 5
    # level 0 is also an ordinary envmap file
    lv0 = envmap.load(path, nonfinite="keep")  # level 0 holds an inf on purpose
    assert lv0.projection.name == "cubemap"
    assert np.array_equal(lv0.pixels, chain.levels[0].pixels)


def test_octahedral_roundtrip_nmiplevels(tmp_path):
    chain = _chain("octahedral", 16, 4, channels=4, seed=1)  # 16 … 2 (1x1 is not octahedral)
    path = tmp_path / "oct.exr"
    save_mipchain_exr(chain, path)
    _assert_same(chain, load_mipchain_exr(path))
    tiled, sizes, _, _ = _mip_info(path)
    assert tiled[0] > 0
    assert sizes == [(16, 16), (8, 8), (4, 4), (2, 2), (1, 1)]  # + 1x1 OpenEXR padding


def test_latlong_roundtrip_and_nmiplevels_equals_levels(tmp_path):
    chain = _chain("latlong", 8, 4, channels=1, seed=2)  # 16x8 … 2x1, then 1x1 padding
    path = tmp_path / "ll.exr"
    save_mipchain_exr(chain, path)
    _assert_same(chain, load_mipchain_exr(path))
    assert len(_mip_info(path)[1]) == 5
    # a chain that reaches 1x1 is exactly OpenEXR's chain: no padding levels
    shapes = [(8, 16), (4, 8), (2, 4), (1, 2), (1, 1)]
    full = _chain("latlong", 8, 5, channels=2, seed=3, shapes=shapes)
    p2 = tmp_path / "full.exr"
    save_mipchain_exr(full, p2)
    _assert_same(full, load_mipchain_exr(p2))
    _, sizes, _, _ = _mip_info(p2)
    assert sizes == [(w, h) for h, w in shapes]  # nmiplevels == chain levels
    # latlong sizes that stop halving are refused (level 4 would repeat 2x1)
    with pytest.raises(UsageError, match="halve"):
        save_mipchain_exr(_chain("latlong", 8, 5), tmp_path / "bad.exr")


def test_many_channels_and_cross_layout(tmp_path):
    chain = _chain("cubemap", 8, 4, channels=6, seed=4)
    path = tmp_path / "c6.exr"
    save_mipchain_exr(chain, path, layout="hcross")
    _assert_same(chain, load_mipchain_exr(path))
    _, sizes, attr, _ = _mip_info(path)
    assert sizes[:4] == [(4 * (8 >> m), 3 * (8 >> m)) for m in range(4)]
    assert json.loads(attr)["layout"] == "hcross"


def test_refuses_existing_without_force(tmp_path):
    chain = _chain("cubemap", 4, 3)
    path = tmp_path / "x.exr"
    path.write_bytes(b"keep")
    with pytest.raises(OutputFileError):
        save_mipchain_exr(chain, path)
    assert path.read_bytes() == b"keep"
    save_mipchain_exr(chain, path, force=True)
    _assert_same(chain, load_mipchain_exr(path))
    assert not [p for p in tmp_path.iterdir() if p.name != "x.exr"]  # no temp files left


@pytest.mark.parametrize("n0, levels", [(12, 4), (24, 5), (6, 3)])
def test_refuses_sizes_that_do_not_halve(tmp_path, n0, levels):
    chain = _chain("cubemap", n0, levels)
    path = tmp_path / "npot.exr"
    with pytest.raises(UsageError, match="halve"):
        save_mipchain_exr(chain, path)
    assert not list(tmp_path.iterdir())


def test_refuses_faces_layout_and_non_exr(tmp_path):
    chain = _chain("cubemap", 4, 2)
    with pytest.raises(UsageError):
        save_mipchain_exr(chain, tmp_path / "a.exr", layout="faces")
    with pytest.raises(UsageError):
        save_mipchain_exr(chain, tmp_path / "a.tif")
