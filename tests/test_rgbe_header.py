"""The RGBE header read without OpenImageIO (envmap.batch.footprint._rgbe_header)
must report what OpenImageIO reports, or defer to it."""

from __future__ import annotations

import cv2
import numpy as np
import OpenImageIO as oiio
import pytest

import envmap
from envmap.batch.footprint import _rgbe_header, read_header


def _oiio_size(path) -> tuple[int, int, int, int]:
    inp = oiio.ImageInput.open(str(path))
    try:
        s = inp.spec()
        return s.width, s.height, s.nchannels, s.format.size()
    finally:
        inp.close()


@pytest.mark.parametrize(("h", "w"), [(1, 1), (3, 7), (64, 128), (100, 37)])
def test_rgbe_header_matches_openimageio(tmp_path, h, w):
    rng = np.random.default_rng(h * w)
    px = (rng.random((h, w, 3)) * 10).astype(np.float32)
    a, b = tmp_path / "cv2.hdr", tmp_path / "envmap.hdr"
    assert cv2.imwrite(str(a), px[..., ::-1])  # an independent writer (OpenCV's)
    envmap.hdr.io.write_image(b, px)
    for path in (a, b):
        got = _rgbe_header(str(path))
        assert got is not None
        assert (got.width, got.height, got.channels, got.bytes_per_sample) == _oiio_size(path)
        assert read_header(str(path)) == got


def test_other_orientations_and_bad_headers_defer_to_openimageio(tmp_path):
    body = b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n"
    cases = {
        "flipped.hdr": body + b"+Y 4 +X 8\n",  # another orientation: not parsed here
        "swapped.hdr": body + b"+X 8 -Y 4\n",
        "noblank.hdr": b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n-Y 4 +X 8\n",
        "garbage.hdr": body + b"-Y four +X 8\n",
        "zero.hdr": body + b"-Y 0 +X 8\n",
    }
    for name, data in cases.items():
        p = tmp_path / name
        p.write_bytes(data)
        assert _rgbe_header(str(p)) is None, name
