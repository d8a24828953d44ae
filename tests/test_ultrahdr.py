"""Ultra HDR JPEGs decode at the gain map's full range (issue 16): a sun 15 stops above
the SDR base comes back at its radiance, not capped at a display's boost (≈ 49).

The files are made here by hand (SDR base JPEG + gain-map JPEG, metadata as Ultra HDR
v1 XMP or as ISO 21496-1 binary) and the expected radiance is the gain-map formula
written out below, applied to the two JPEGs as decoded by OpenImageIO (envmap's reader
decodes them with OpenCV).

References: Google, "Ultra HDR Image Format v1.1", § Decode: with W = 1 (full range),
``HDR = (SDR + k_sdr) · 2^(log2(min) + (log2(max) − log2(min)) · g^(1/γ)) − k_hdr``;
ISO/TS 21496-1 (binary metadata: u16 versions, u8 flags, big-endian fractions).
"""

from __future__ import annotations

import struct

import cv2
import numpy as np
import OpenImageIO as oiio
import pytest

import envmap

H, W = 16, 32
LOG2_MIN, LOG2_MAX, GAMMA, K_SDR, K_HDR = 0.0, 15.0, 0.8, 1 / 64, 1 / 64


def srgb_eotf(v: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1."""
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def images() -> tuple[np.ndarray, np.ndarray]:
    """SDR base (RGB uint8: a sky gradient, a white sun) and a grey gain map (sun at
    g = 1, i.e. 2^15 boost; the sky a ramp of small boosts)."""
    y, x = np.mgrid[0:H, 0:W]
    base = np.stack([60 + 4 * x, 90 + 5 * y, 200 - 3 * y], -1).astype(np.uint8)
    gain = (8 * x).astype(np.uint8)[..., None]
    base[4:7, 10:13] = 250
    gain[4:7, 10:13] = 255
    return base, gain


def jpeg(img: np.ndarray) -> bytes:
    bgr = img[..., ::-1] if img.shape[-1] == 3 else img[..., 0]
    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(bgr), [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert ok
    return buf.tobytes()


def segment(marker: int, payload: bytes) -> bytes:
    return bytes([0xFF, marker]) + struct.pack(">H", len(payload) + 2) + payload


def insert_after_soi(j: bytes, seg: bytes) -> bytes:
    assert j[:2] == b"\xff\xd8"
    return j[:2] + seg + j[2:]


XMP = b"http://ns.adobe.com/xap/1.0/\x00"
ISO = b"urn:iso:std:iso:ts:21496:-1\x00"


def xmp(attrs: str) -> bytes:
    return (
        XMP
        + (
            '<x:xmpmeta xmlns:x="adobe:ns:meta/"><rdf:RDF xmlns:rdf='
            '"http://www.w3.org/1999/02/22-rdf-syntax-ns#"><rdf:Description '
            f'xmlns:hdrgm="http://ns.adobe.com/hdr-gain-map/1.0/" {attrs}/></rdf:RDF></x:xmpmeta>'
        ).encode()
    )


def ultrahdr_xmp(base: bytes, gain: bytes) -> bytes:
    gm = insert_after_soi(gain, segment(0xE1, xmp(
        f'hdrgm:Version="1.0" hdrgm:GainMapMin="{LOG2_MIN}" hdrgm:GainMapMax="{LOG2_MAX}" '
        f'hdrgm:Gamma="{GAMMA}" hdrgm:OffsetSDR="{K_SDR}" hdrgm:OffsetHDR="{K_HDR}" '
        f'hdrgm:HDRCapacityMin="0" hdrgm:HDRCapacityMax="{LOG2_MAX}"')))  # fmt: skip
    primary = insert_after_soi(base, segment(0xE1, xmp('hdrgm:Version="1.0"')))
    return primary + gm


def frac(v: float, signed: bool) -> bytes:
    den = 1 << 20
    return struct.pack(">i" if signed else ">I", round(v * den)) + struct.pack(">I", den)


def ultrahdr_iso(base: bytes, gain: bytes) -> bytes:
    body = struct.pack(">HH", 0, 0) + bytes([0x00])  # versions; flags: one channel
    body += frac(0.0, False) + frac(LOG2_MAX, False)  # base / alternate headroom (log2)
    body += frac(LOG2_MIN, True) + frac(LOG2_MAX, True) + frac(GAMMA, False)
    body += frac(K_SDR, True) + frac(K_HDR, True)
    gm = insert_after_soi(gain, segment(0xE2, ISO + body))
    primary = insert_after_soi(base, segment(0xE2, ISO + struct.pack(">HH", 0, 0)))
    return primary + gm


def oiio_decode(data: bytes, tmp_path, name: str) -> np.ndarray:
    p = tmp_path / name
    p.write_bytes(data)
    return oiio.ImageBuf(str(p)).get_pixels(oiio.UINT8).astype(np.float64) / 255.0


@pytest.mark.parametrize("container", [ultrahdr_xmp, ultrahdr_iso], ids=["xmp", "iso21496"])
def test_full_range_decode_against_the_gain_map_formula(container, tmp_path):
    base_img, gain_img = images()
    base, gain = jpeg(base_img), jpeg(gain_img)
    path = tmp_path / "probe.jpg"
    path.write_bytes(container(base, gain))
    sdr = srgb_eotf(oiio_decode(base, tmp_path, "base.jpg")[..., :3])
    g = oiio_decode(gain, tmp_path, "gain.jpg")[..., :1]
    log_boost = LOG2_MIN + (LOG2_MAX - LOG2_MIN) * g ** (1 / GAMMA)
    expected = (sdr + K_SDR) * np.exp2(log_boost) - K_HDR
    em = envmap.load(path, "latlong")
    # two JPEG decoders (OpenCV in envmap, OIIO here) agree to the byte on these files;
    # left: float32 rounding (measured 6e-8 relative), 1e-5 is a wide margin
    np.testing.assert_allclose(em.pixels, expected, rtol=1e-5, atol=1e-6)
    sun = float(em.pixels[4:7, 10:13].mean())
    # the sun is ≈ 2^15 × its SDR value: 3.2e4 before JPEG loss, measured 2.96e4 — far
    # above the ≈ 49 cap of a decode at a display's boost
    assert sun > 2e4


def test_plain_jpeg_still_reads_as_srgb(tmp_path):
    base_img, _ = images()
    path = tmp_path / "plain.jpg"
    path.write_bytes(jpeg(base_img))
    em = envmap.load(path, "latlong")
    expected = srgb_eotf(oiio_decode(path.read_bytes(), tmp_path, "p.jpg")[..., :3])
    np.testing.assert_allclose(em.pixels, expected, rtol=1e-5, atol=1e-6)


def test_libultrahdr_file_matches_oiio_where_oiio_is_full_range(tmp_path):
    # OIIO (libultrahdr) writes ISO 21496-1 metadata and a Display P3 base; with its
    # headroom ≤ 5.6 stops OIIO's own decode is the full-range one, so the two agree
    px = np.ones((H, W, 3), np.float32) * np.float32([0.8, 0.2, 0.1])
    px[4:7, 10:13] = [30.0, 20.0, 10.0]
    path = tmp_path / "uhdr.jpg"
    envmap.save(envmap.EnvMap(px, "latlong"), path, dtype="half")
    ref = oiio.ImageBuf(str(path)).get_pixels(oiio.FLOAT)[..., :3]
    got = envmap.load(path, "latlong").pixels
    # measured worst 2.4 % (a saturated channel: libultrahdr's P3 → Rec. 709 path rounds
    # through half floats and clips differently); 3 % margin
    np.testing.assert_allclose(got, ref, rtol=0.03, atol=0.01)


def _eoi_bytewise(data: bytes, start: int) -> int:
    """Reference scan, written separately: walk the marker segments one by one and the
    entropy-coded data byte by byte (``FF 00``, ``FF FF`` and RSTn are data); the offset
    just past EOI, or -1."""
    i = start + 2
    while i + 4 <= len(data):
        m = data[i + 1]
        if m == 0xFF:
            i += 1
            continue
        i += 2 + int.from_bytes(data[i + 2 : i + 4], "big")
        if m != 0xDA:
            continue
        while i + 1 < len(data):
            b, c = data[i], data[i + 1]
            if b == 0xFF and c not in (0x00, 0xFF) and not 0xD0 <= c <= 0xD7:
                if c == 0xD9:
                    return i + 2
                break
            i += 1
    return -1


def test_the_jpeg_scan_finds_the_end_of_each_image():
    """The marker scan that finds the gain map (``bytes.find`` over the entropy-coded
    data, issue 17) ends each image where a byte-by-byte walk does: baseline, progressive
    (several scans) and restart-marker JPEGs, the two images of an Ultra HDR file; a
    file cut inside its scan has no end."""
    from envmap.hdr.ultrahdr import _segments

    base, gain = images()
    files = [jpeg(base), ultrahdr_xmp(jpeg(base), jpeg(gain))]
    noise = np.random.default_rng(2).integers(0, 256, (48, 64, 3), dtype=np.uint8)
    for flags in ([cv2.IMWRITE_JPEG_PROGRESSIVE, 1], [cv2.IMWRITE_JPEG_RST_INTERVAL, 1]):
        ok, buf = cv2.imencode(".jpg", noise, flags)
        assert ok
        files.append(buf.tobytes())
    # what makes them hard: 10 scans; restart markers (FF D0-D7) and stuffed FF 00 bytes
    assert files[2].count(b"\xff\xda") > 1
    assert b"\xff\xd0" in files[3] and b"\xff\x00" in files[3]
    for data in files:
        starts = [0] + [j for j in (data.find(b"\xff\xd8\xff", 2),) if j > 0]
        for s in starts:
            _, end = _segments(data, s)
            assert end == _eoi_bytewise(data, s) > s
        assert data[end - 2 : end] == b"\xff\xd9"
        with pytest.raises(ValueError, match="no end of image"):
            _segments(data[: end - 8], starts[-1])
    assert _segments(files[1], 0)[1] < len(files[1])  # the gain map follows the base
