"""KTX 2.0 cube maps with every mip level: writer and reader.

Container layout (Khronos KTX File Format Specification 2.0, §3): the 12-byte
identifier ``«KTX 20»\\r\\n\\x1A\\n``; the header (``vkFormat``, ``typeSize``, width,
height, depth 0, layerCount 0, faceCount 6, levelCount, supercompressionScheme); the
index (DFD, key/value and supercompression-global-data offsets and lengths); the level
index (per level: byteOffset, byteLength, uncompressedByteLength, u64); the Data Format
Descriptor (§3.10: ``dfdTotalSize`` then one basic descriptor block of the Khronos Data
Format Specification 1.3, §5); the key/value data (§3.11, sorted by key, each entry
padded to 4 bytes); then the level images, **smallest level first** in the file, each
face after the other (+X −X +Y −Y +Z −Z), rows top (t = 0) to bottom, aligned to
``lcm(texel size, 4)`` (§3.9.7).  With Zstandard supercompression (scheme 2) each level
is one zstd frame, the alignment is 1 and the DFD's ``bytesPlane0`` is 0 (§3.10.2).

Orientation: cube faces follow the Vulkan/OpenGL cube-map rules (Vulkan spec "Cube Map
Face Selection", the table of docs/conventions.md §2.2, texel row 0 at t = 0); those are
envmap's own faces, so texels are written as they are and ``KTXorientation`` is ``rd``.
"""

from __future__ import annotations

import json
import math
import struct
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputFileError, UsageError
from .encodings import ENCODINGS, Encoding, by_code, encoded

IDENTIFIER = b"\xabKTX 20\xbb\r\n\x1a\n"
SUPERCOMPRESSION = {"none": 0, "zstd": 2}
#: key of envmap's own key/value entry (JSON: lobe, per-level parameters, SH, suns, range)
META_KEY = "envmap:ibl"
ORIENTATION = "rd"


def _dfd(enc: Encoding, supercompressed: bool) -> bytes:
    """Basic descriptor block (KDFS 1.3 §5): RGBSDA model, BT.709 primaries, linear
    transfer, straight alpha, 1×1 texel block, one plane of ``texel_bytes``."""
    samples = enc.dfd
    block = 24 + 16 * len(samples)
    words = [
        0,  # vendorId 0 (Khronos), descriptorType 0 (basic)
        2 | (block << 16),  # versionNumber 2 (KDFS 1.3), descriptorBlockSize
        1 | (1 << 8) | (1 << 16) | (0 << 24),  # RGBSDA, BT709, LINEAR, alpha straight
        0,  # texelBlockDimension 1×1×1×1 (stored minus one)
        0 if supercompressed else enc.texel_bytes,  # bytesPlane0..3
        0,  # bytesPlane4..7
    ]
    out = struct.pack("<6I", *words)
    for off, length, ch, qual, lower, upper in samples:
        out += struct.pack("<4I", off | ((length - 1) << 16) | ((ch | (qual << 4)) << 24), 0,
                           lower, upper)  # fmt: skip
    return struct.pack("<I", 4 + len(out)) + out


def _kv(entries: dict[str, bytes]) -> bytes:
    out = b""
    for key in sorted(entries, key=lambda k: k.encode("utf-8")):
        kv = key.encode("utf-8") + b"\0" + entries[key]
        out += struct.pack("<I", len(kv)) + kv + b"\0" * (-len(kv) % 4)
    return out


def _pad(n: int, a: int) -> int:
    return -n % a


def encode_ktx2(
    faces: list[NDArray],
    encoding: str = "rgba16f",
    meta: dict[str, Any] | None = None,
    supercompression: str = "none",
    writer: str = "envmap",
) -> bytes:
    """The bytes of a KTX2 cube map.

    Parameters
    ----------
    faces : list of ndarray, each ``(6, N_m, N_m, C)``
        The levels (level 0 first, ``N_m = max(1, N_0 >> m)``), envmap face order and
        orientation (= Vulkan's).
    encoding : str
        :data:`~envmap.export.encodings.ENCODINGS` name.
    meta : dict, optional
        JSON-serialisable; stored under the key :data:`META_KEY`.
    supercompression : {'none', 'zstd'}
    writer : str
        ``KTXwriter`` value.
    """
    enc = ENCODINGS.get(encoding)
    if supercompression not in SUPERCOMPRESSION:
        raise UsageError(f"KTX2 supercompression {supercompression!r} (valid: none, zstd)")
    scheme = SUPERCOMPRESSION[supercompression]
    n0 = faces[0].shape[1]
    raw = [encoded(enc, f).tobytes() for f in faces]
    if scheme == 2:
        import zstandard

        cctx = zstandard.ZstdCompressor(level=3)
        data = [cctx.compress(r) for r in raw]
        align = 1
    else:
        data = raw
        align = math.lcm(enc.texel_bytes, 4)
    kv = _kv({
        "KTXorientation": ORIENTATION.encode() + b"\0",
        "KTXwriter": writer.encode("utf-8") + b"\0",
        **({META_KEY: json.dumps(meta, sort_keys=True).encode("utf-8") + b"\0"} if meta else {}),
    })  # fmt: skip
    dfd = _dfd(enc, scheme != 0)
    m_count = len(faces)
    head = 12 + 9 * 4 + 4 * 4 + 2 * 8
    dfd_off = head + 24 * m_count
    kv_off = dfd_off + len(dfd)
    end = kv_off + len(kv)
    # level data, smallest level first (§3.9.7)
    offsets = [0] * m_count
    blob = b""
    pos = end
    for m in reversed(range(m_count)):
        p = _pad(pos, align)
        blob += b"\0" * p
        pos += p
        offsets[m] = pos
        blob += data[m]
        pos += len(data[m])
    header = IDENTIFIER + struct.pack(
        "<9I", enc.vk_format, enc.type_size, n0, n0, 0, 0, 6, m_count, scheme
    )
    index = struct.pack("<4I2Q", dfd_off, len(dfd), kv_off if kv else 0, len(kv), 0, 0)
    levels = b"".join(
        struct.pack("<3Q", offsets[m], len(data[m]), len(raw[m])) for m in range(m_count)
    )
    return header + index + levels + dfd + kv + blob


def decode_ktx2(buf: bytes, where: str = "KTX2") -> dict[str, Any]:
    """Parse a KTX2 cube map written by :func:`encode_ktx2` (or any uncompressed or
    zstd-supercompressed cube of an :data:`ENCODINGS` format).

    Returns
    -------
    dict
        ``levels`` (list of ``(6, N_m, N_m, 3)`` float32, envmap faces), ``encoding``,
        ``keyvalues`` (key → bytes), ``meta`` (the :data:`META_KEY` JSON, or {}),
        ``supercompression``.
    """

    def bad(msg: str) -> InputFileError:
        return InputFileError(f"{where}: not a readable KTX2 cube map: {msg}")

    if len(buf) < 80 or buf[:12] != IDENTIFIER:
        raise bad("no KTX 2.0 identifier")
    vk, _ts, w, h, d, layers, nfaces, m_count, scheme = struct.unpack_from("<9I", buf, 12)
    dfd_off, dfd_len, kv_off, kv_len = struct.unpack_from("<4I", buf, 48)
    if nfaces != 6 or w != h or d != 0 or layers > 1:
        raise bad(f"{nfaces} faces, {w}x{h}x{d}, {layers} layers (want a 6-face square cube)")
    if scheme not in (0, 2):
        raise bad(f"supercompression scheme {scheme} (this reader knows none and zstd)")
    kvs: dict[str, bytes] = {}
    p = kv_off
    while p < kv_off + kv_len:
        (n,) = struct.unpack_from("<I", buf, p)
        entry = buf[p + 4 : p + 4 + n]
        key, _, val = entry.partition(b"\0")
        kvs[key.decode("utf-8", "replace")] = val
        p += 4 + n + _pad(n, 4)
    meta: dict[str, Any] = {}
    if META_KEY in kvs:
        try:
            meta = json.loads(kvs[META_KEY].rstrip(b"\0").decode("utf-8"))
        except ValueError as e:
            raise bad(f"key {META_KEY} is not JSON ({e})") from None
    enc = ENCODINGS.get(meta["encoding"]) if "encoding" in meta else by_code("vk_format", vk)
    if enc is None or enc.vk_format != vk:
        raise bad(f"vkFormat {vk} is not one of envmap's encodings")
    dctx = None
    levels = []
    m_count = max(1, m_count)
    if m_count > max(1, w).bit_length():  # more levels than halvings down to 1²
        raise bad(f"{m_count} levels for a {w}² face (at most {max(1, w).bit_length()})")
    for m in range(m_count):
        off, length, ulen = struct.unpack_from("<3Q", buf, 80 + 24 * m)
        chunk = buf[off : off + length]
        if len(chunk) != length:
            raise bad(f"level {m} runs past the end of the file")
        if scheme == 2:
            import zstandard

            dctx = dctx or zstandard.ZstdDecompressor()
            chunk = dctx.decompress(chunk, max_output_size=ulen)
        n = max(1, w >> m)
        want = 6 * n * n * enc.texel_bytes
        if len(chunk) != want:
            raise bad(f"level {m} holds {len(chunk)} bytes, a {n}x{n} cube needs {want}")
        raw = np.frombuffer(chunk, dtype=np.uint8).reshape(6, n, n, enc.texel_bytes)
        levels.append(enc.from_bytes(raw))
    _ = dfd_off, dfd_len
    sc = {v: k for k, v in SUPERCOMPRESSION.items()}[scheme]
    return {"levels": levels, "encoding": enc.name, "keyvalues": kvs, "meta": meta,
            "supercompression": sc}  # fmt: skip
