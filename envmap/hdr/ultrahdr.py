"""Ultra HDR (gain-map) JPEG: the HDR rendition at the gain map's full range.

An Ultra HDR JPEG is an SDR base JPEG followed by a second JPEG, the gain map, with
metadata either as XMP (``hdrgm:`` namespace, Ultra HDR v1) or as ISO 21496-1 binary
(APP2 ``urn:iso:std:iso:ts:21496:-1``).  Readers that decode for a *display* weight the
map by the display's headroom; a light probe needs the scene's radiance, so this module
always applies the full gain (weight W = 1, the rendition at ``HDRCapacityMax`` /
``alternate_hdr_headroom``):

    G = log2(min) + (log2(max) − log2(min)) · g^(1/γ)                (per channel)
    HDR = (SDR + offset_sdr) · 2^(G · W) − offset_hdr,  W = 1

with ``SDR`` the base decoded to linear (sRGB EOTF) and ``g`` the gain map sample in
[0, 1] (bilinearly upsampled to the base's size when smaller).

References
----------
Google, "Ultra HDR Image Format v1.1" (developer.android.com/media/platform/hdr-image-format),
§ "Decode" (gain map math).  ISO/TS 21496-1:2025, "Gain map metadata for image
conversion" (binary metadata: fractions, log2 headrooms).
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputFileError

_ISO_URN = b"urn:iso:std:iso:ts:21496:-1\x00"
_XMP_URN = b"http://ns.adobe.com/xap/1.0/\x00"


@dataclass(frozen=True)
class GainMapParams:
    """Gain-map metadata in one vocabulary (log2 units where the formats use them).

    Attributes
    ----------
    log2_min, log2_max : ndarray (3,)
        ``GainMapMin`` / ``GainMapMax`` (ISO ``gain_map_min`` / ``gain_map_max``), stops.
    gamma, offset_sdr, offset_hdr : ndarray (3,)
        ``Gamma``, ``OffsetSDR``, ``OffsetHDR`` (ISO ``base_offset``,
        ``alternate_offset``).
    capacity_min, capacity_max : float
        ``HDRCapacityMin`` / ``HDRCapacityMax`` (ISO ``base_hdr_headroom`` /
        ``alternate_hdr_headroom``), stops.
    source : str
        ``'iso21496'`` or ``'xmp'``.
    """

    log2_min: NDArray[np.float64]
    log2_max: NDArray[np.float64]
    gamma: NDArray[np.float64]
    offset_sdr: NDArray[np.float64]
    offset_hdr: NDArray[np.float64]
    capacity_min: float
    capacity_max: float
    source: str


def _segments(data: bytes, start: int) -> tuple[list[tuple[int, bytes]], int]:
    """Marker segments ``(marker, payload)`` of the JPEG at ``start`` up to SOS, and the
    offset just past its EOI (entropy-coded data scanned: ``FF 00`` and RSTn are data)."""
    segs: list[tuple[int, bytes]] = []
    i = start + 2
    n = len(data)
    while i + 4 <= n:
        if data[i] != 0xFF:
            raise ValueError("bad marker")
        m = data[i + 1]
        if m == 0xFF:  # fill byte
            i += 1
            continue
        length = int.from_bytes(data[i + 2 : i + 4], "big")
        segs.append((m, data[i + 4 : i + 2 + length]))
        i += 2 + length
        if m == 0xDA:  # SOS: scan to EOI (progressive files have more scans)
            while True:
                # the next FF with a byte after it (``bytes.find``: the entropy-coded
                # data is skipped in C, not byte by byte in Python)
                i = data.find(b"\xff", i, n - 1)
                if i < 0:
                    raise ValueError("no end of image")
                nxt = data[i + 1]
                if nxt not in (0x00, 0xFF) and not (0xD0 <= nxt <= 0xD7):
                    if nxt == 0xD9:
                        return segs, i + 2
                    break  # another marker (DHT/SOS of a progressive file)
                i += 1
    raise ValueError("no end of image")


def find_gain_map(data: bytes) -> tuple[int, GainMapParams] | None:
    """The offset of the gain-map JPEG in ``data`` and its metadata, or ``None`` when
    ``data`` is a plain JPEG (no second image with gain-map metadata)."""
    try:
        primary, end = _segments(data, 0)
    except ValueError:
        return None
    j = data.find(b"\xff\xd8\xff", end)
    if j < 0:
        return None
    try:
        secondary, _ = _segments(data, j)
    except ValueError:
        return None
    params = None
    for m, payload in secondary:
        if m == 0xE2 and payload.startswith(_ISO_URN) and len(payload) > len(_ISO_URN) + 4:
            params = _parse_iso(payload[len(_ISO_URN) :])
            break
    if params is None:
        for m, payload in secondary:
            if m == 0xE1 and payload.startswith(_XMP_URN) and b"hdrgm" in payload:
                params = _parse_xmp(payload[len(_XMP_URN) :].decode("utf-8", "replace"))
                break
    return None if params is None else (j, params)


def _parse_iso(p: bytes) -> GainMapParams:
    """ISO 21496-1 binary: u16 minimum/writer version, u8 flags (bit 7 multichannel,
    bit 6 use base colour space, bit 3 common denominator), headrooms, then per channel
    min, max, gamma, base offset, alternate offset; all big-endian fractions."""
    flags = p[4]
    channels = 3 if flags & 0x80 else 1
    pos = 5
    common = bool(flags & 0x08)

    def frac(signed: bool, den: int | None = None) -> float:
        nonlocal pos
        num = struct.unpack_from(">i" if signed else ">I", p, pos)[0]
        pos += 4
        if den is None:
            den = struct.unpack_from(">I", p, pos)[0]
            pos += 4
        return num / den if den else 0.0

    den = None
    if common:
        den = struct.unpack_from(">I", p, pos)[0]
        pos += 4
    base_h = frac(False, den)
    alt_h = frac(False, den)
    rows = []
    for _ in range(channels):
        rows.append([frac(True, den), frac(True, den), frac(False, den), frac(True, den),
                     frac(True, den)])  # fmt: skip
    v = np.array(rows, dtype=np.float64)
    if channels == 1:
        v = np.repeat(v, 3, axis=0)
    if alt_h < base_h:
        raise ValueError("an HDR base rendition (backward gain map) is not supported")
    return GainMapParams(v[:, 0], v[:, 1], v[:, 2], v[:, 3], v[:, 4], base_h, alt_h, "iso21496")


def _xmp_value(xmp: str, name: str, default: float) -> NDArray[np.float64]:
    """``hdrgm:NAME`` as an attribute, an element, or an ``rdf:Seq`` of three values."""
    m = re.search(rf'hdrgm:{name}\s*=\s*"([^"]*)"', xmp)
    if m:
        vals = [float(m.group(1))]
    else:
        m = re.search(rf"<hdrgm:{name}>(.*?)</hdrgm:{name}>", xmp, re.S)
        if not m:
            return np.full(3, default)
        items = re.findall(r"<rdf:li>\s*([^<]*?)\s*</rdf:li>", m.group(1))
        vals = [float(x) for x in items] if items else [float(m.group(1).strip())]
    return np.resize(np.asarray(vals, dtype=np.float64), 3)


def _parse_xmp(xmp: str) -> GainMapParams:
    """Ultra HDR v1 XMP (``hdrgm:``): GainMapMin/Max and HDRCapacityMin/Max in log2,
    Gamma, OffsetSDR, OffsetHDR linear; defaults as in the format's table."""
    if re.search(r'hdrgm:BaseRenditionIsHDR\s*=\s*"True"', xmp, re.I):
        raise ValueError("an HDR base rendition is not supported")
    lo = _xmp_value(xmp, "GainMapMin", 0.0)
    hi = _xmp_value(xmp, "GainMapMax", 1.0)
    return GainMapParams(
        lo,
        hi,
        _xmp_value(xmp, "Gamma", 1.0),
        _xmp_value(xmp, "OffsetSDR", 1.0 / 64),
        _xmp_value(xmp, "OffsetHDR", 1.0 / 64),
        float(_xmp_value(xmp, "HDRCapacityMin", 0.0)[0]),
        float(_xmp_value(xmp, "HDRCapacityMax", float(hi.max()))[0]),
        "xmp",
    )


def _decode_jpeg(data: bytes, path: str, what: str) -> NDArray[np.float64]:
    """An 8-bit JPEG from memory → (H, W, C) float64 in [0, 1] (RGB order)."""
    import cv2

    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputFileError(f"{path}: cannot decode the Ultra HDR {what} image")
    if img.ndim == 2:
        img = img[..., None]
    else:
        img = img[..., 2::-1]  # BGR → RGB
    return img.astype(np.float64) / 255.0


def apply_gain_map(
    sdr: NDArray[np.float64], gain: NDArray[np.float64], params: GainMapParams, weight: float = 1.0
) -> NDArray[np.float32]:
    """The HDR rendition (module formula) from a linear SDR base ``(H, W, 3)`` and a gain
    map ``(h, w, 1|3)`` in [0, 1]; ``weight`` 1 is the full range."""
    import cv2

    h, w = sdr.shape[:2]
    if gain.shape[:2] != (h, w):
        gain = cv2.resize(gain.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
        gain = gain.reshape(h, w, -1).astype(np.float64)
    g = np.clip(gain, 0.0, 1.0) ** (1.0 / params.gamma)
    log_boost = params.log2_min + (params.log2_max - params.log2_min) * g
    out = (sdr + params.offset_sdr) * np.exp2(log_boost * weight) - params.offset_hdr
    return out.astype(np.float32)


def _npm(primaries: Any, white: Any) -> NDArray[np.float64]:
    """Normalised primary matrix (SMPTE RP 177-1993 §3.3): XYZ = M · RGB, white → Y = 1."""
    xy = np.asarray(primaries, dtype=np.float64)
    p = np.stack([xy[:, 0] / xy[:, 1], np.ones(3), (1 - xy.sum(1)) / xy[:, 1]])
    wx, wy = white
    w = np.array([wx / wy, 1.0, (1 - wx - wy) / wy])
    return p * np.linalg.solve(p, w)


def _same_white_matrix(source: str, target: str) -> NDArray[np.float64]:
    """RGB → RGB between two spaces with one white point (no adaptation needed), in
    numpy: colour-science takes seconds to import and a read should not pay that."""
    from .colour import COLOUR_SPACES

    a, b = COLOUR_SPACES.get(source), COLOUR_SPACES.get(target)
    if a.whitepoint != b.whitepoint:
        raise ValueError(f"{source} and {target} have different white points")
    return np.linalg.solve(_npm(b.primaries, b.whitepoint), _npm(a.primaries, a.whitepoint))


def _base_gamut(data: bytes) -> str:
    """The base image's primaries from its ICC profile description (libultrahdr writes
    "Display P3 Gamut with sRGB Transfer", "Rec2020 …" or an sRGB profile)."""
    segs, _ = _segments(data, 0)
    icc = b"".join(p[14:] for m, p in segs if m == 0xE2 and p[:12] == b"ICC_PROFILE\x00")
    for token, name in (("P3", "lin_p3d65"), ("2020", "lin_rec2020")):
        if token.encode("ascii") in icc or token.encode("utf-16-be") in icc:
            return name
    return "lin_rec709"


def read_ultrahdr(path: str, max_pixels: int) -> tuple[NDArray[np.float32], dict[str, Any]] | None:
    """The full-range HDR rendition of an Ultra HDR JPEG, or ``None`` for a plain JPEG.

    Returns
    -------
    (ndarray (H, W, 3) float32, dict)
        Linear Rec. 709 radiance (a Display P3 or Rec. 2020 base, named by its ICC
        profile, is converted) and attributes: the gain-map metadata (``ultrahdr:*``).
    """
    from ..metrics import srgb_decode
    from .limits import _check_size

    with open(path, "rb") as f:
        data = f.read()
    try:
        found = find_gain_map(data)
    except (ValueError, struct.error, IndexError) as e:
        raise InputFileError(f"{path}: bad Ultra HDR gain-map metadata ({e})") from None
    if found is None:
        return None
    j, params = found
    base = _decode_jpeg(data[:j], path, "base")
    _check_size(path, base.shape[1], base.shape[0], max_pixels)
    if base.shape[-1] == 1:
        base = np.repeat(base, 3, axis=-1)
    gain = _decode_jpeg(data[j:], path, "gain map")
    sdr = srgb_decode(base)
    px = apply_gain_map(sdr, gain, params)
    gamut = _base_gamut(data)
    if gamut != "lin_rec709":  # to the package's working space, as OIIO's reader does
        m = _same_white_matrix(gamut, "lin_rec709")
        px = np.einsum("ij,hwj->hwi", m, px.astype(np.float64)).astype(np.float32)
    attrs: dict[str, Any] = {
        "oiio:ColorSpace": "lin_rec709",
        "_envmap_file_dtype": "half",  # the HDR rendition (as written by dtype="half")
        "_envmap_channels": ("R", "G", "B"),
        "ultrahdr:metadata": params.source,
        "ultrahdr:base_gamut": gamut,
        "ultrahdr:GainMapMax": float(params.log2_max.max()),
        "ultrahdr:HDRCapacityMax": float(params.capacity_max),
    }
    return px, attrs


__all__ = ["GainMapParams", "apply_gain_map", "find_gain_map", "read_ultrahdr"]
