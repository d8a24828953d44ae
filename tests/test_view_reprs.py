"""``envmap view``'s float16 blob format and the notebook reprs (``EnvMap._repr_png_``,
``MipChain._repr_html_``); the server and the page are tested in test_view.py."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np

import envmap
from envmap.view.payloads import pack


def test_pack_is_float16_after_json():
    px = np.array([[[1.0, -2.5, 1e5], [np.nan, 0.1, 3.0]]], dtype=np.float32)
    blob = pack({"a": 1}, px)
    n = int.from_bytes(blob[:4], "little")
    meta = json.loads(blob[4 : 4 + n])
    off = 4 + n + (-(4 + n)) % 4
    assert off % 4 == 0 and meta["a"] == 1 and meta["shape"] == [1, 2, 3]
    got = np.frombuffer(blob[off:], dtype="<f2").reshape(1, 2, 3)
    # float16 of the values; 1e5 clips to the largest half (65504), NaN reads 0
    want = np.array([[[1.0, -2.5, 65504.0], [0.0, 0.1, 3.0]]], dtype=np.float16)
    assert np.array_equal(got, want) and meta["clipped"] == 1


def _aces_srgb8(x: float) -> int:
    """Narkowicz's ACES fit (``filmic``), then the sRGB curve, as 8 bits (written out)."""
    y = min(max(x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14), 0.0), 1.0)
    s = 12.92 * y if y <= 0.0031308 else 1.055 * y ** (1 / 2.4) - 0.055
    return round(255 * s)


def test_repr_png_constant_map():
    c = 0.75
    em = envmap.EnvMap(np.full((64, 128, 3), c, np.float32), "latlong")
    png, meta = em._repr_png_()
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    # a constant map previews as one colour, the 8-bit filmic code of c (exact)
    assert img.shape[:2] == (64, 128) and np.all(img == _aces_srgb8(c))
    alt = meta["alt"]
    assert alt.startswith("latlong 64x128, 3 channels")
    # mean luminance c and flux 4πc (Σ Ω = 4π), printed to 4 significant digits
    assert f"mean {c:.4g}" in alt and f"flux {4 * math.pi * c:.4g}" in alt


def test_mipchain_repr_html_has_each_level():
    from envmap.prefilter import build_mipchain

    em = envmap.EnvMap(np.full((8, 16, 3), 1.0, np.float32), "latlong")
    ch = build_mipchain(em, "phong", size=4, levels=3)
    html = ch._repr_html_()
    assert html.count("<img ") == 3 and html.count("data:image/png;base64,") == 3
    for m, e in enumerate(ch.material_exponents):
        assert f"level {m}: exponent {e:.4g}" in html


def test_repr_alt_skips_nonfinite_texels():
    # constant 2 with one NaN and one +inf texel: mean and max over the finite ones are 2
    px = np.full((16, 32, 3), 2.0, np.float32)
    px[3, 5], px[9, 20] = np.nan, np.inf
    alt = envmap.EnvMap(px, "latlong")._repr_png_()[1]["alt"]
    assert "mean 2, max 2," in alt, alt


def test_an_exported_ktx2_is_viewed_as_a_chain(tmp_path):
    """`envmap view chain.ktx2`: the file's every level, as the chain it was exported
    from (rgba32f: bit-exact), not its level 0 as a probe."""
    from envmap.view.items import load_item

    em = envmap.EnvMap(np.random.default_rng(2).random((6, 8, 8, 3)).astype(np.float32), "cubemap")
    chain = envmap.prefilter(em, "phong", levels=4, size=8)
    out = tmp_path / "ibl.ktx2"
    envmap.export(chain, out, format="ktx2", encoding="rgba32f")
    item = load_item(str(out))
    assert item.kind == "chain" and item.value.num_levels == 4
    for a, b in zip(item.value.levels, chain.levels, strict=True):
        np.testing.assert_array_equal(a.pixels, b.pixels)
