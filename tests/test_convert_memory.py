"""Memory of one-shot conversions from large files (issue 18): the PFM reader holds
one copy of the image (read in place, rows flipped in place), checked here for the
numbers it reads against PFM bytes written independently in the test."""

from __future__ import annotations

import numpy as np
import pytest

import envmap
from envmap.hdr import codecs


@pytest.mark.parametrize("order", ["<", ">"])  # scale < 0: little-endian; > 0: big
@pytest.mark.parametrize(("h", "c"), [(7, 3), (8, 1)])  # odd: the middle row stays
@pytest.mark.parametrize("band_bytes", [1, 1 << 20])  # one row per band, one band
def test_pfm_read_in_place(tmp_path, monkeypatch, order, h, c, band_bytes):
    monkeypatch.setattr(codecs, "_FLIP_BAND_BYTES", band_bytes)
    w = 2 * h
    rng = np.random.default_rng(h)
    top_down = rng.standard_normal((h, w, c)).astype(np.float32)
    magic = b"PF" if c == 3 else b"Pf"
    scale = b"-1.0" if order == "<" else b"1.0"
    path = tmp_path / "x.pfm"
    # PFM stores rows bottom → top, in the byte order of the scale's sign
    body = top_down[::-1].astype(order + "f4").tobytes()
    path.write_bytes(magic + b"\n%d %d\n" % (w, h) + scale + b"\n" + body)
    px, _ = codecs._read_pfm(str(path), max_pixels=10**9)
    assert px.dtype == np.float32 and px.flags.c_contiguous
    assert np.array_equal(px, top_down)  # exact: bytes reinterpreted, never computed
    if c == 3:
        em = envmap.load(path, "latlong")
        assert np.array_equal(em.pixels, top_down)
