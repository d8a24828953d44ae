"""DirectDraw Surface cube maps with every mip level (DX10 header): writer and reader.

Layout (Microsoft, "DDS_HEADER structure", "DDS_HEADER_DXT10 structure", "DDS File
Layout for Cubic Environment Maps"): ``"DDS "``, the 124-byte ``DDS_HEADER`` (flags
CAPS | HEIGHT | WIDTH | PITCH | PIXELFORMAT | MIPMAPCOUNT; pixel format FOURCC
``DX10``; caps COMPLEX | TEXTURE | MIPMAP; caps2 CUBEMAP and all six faces), the 20-byte
``DDS_HEADER_DXT10`` (``dxgiFormat``, TEXTURE2D, miscFlag TEXTURECUBE, arraySize 1),
then per face (+X −X +Y −Y +Z −Z) its whole mip chain, largest first, rows top first.

Orientation: Direct3D's cube faces use the same face-selection table as OpenGL
(docs/conventions.md §2.2) but in a **left-handed** world.  The faces are written for a
left-handed application whose world is envmap's with ``z → −z`` — the ``lh``
convention of docs/conventions.md §1.3.1 (±Z swapped, every face flipped), so that
``texCUBE(s, (x, y, −z))`` in Direct3D returns envmap's ``L(x, y, z)``.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputFileError
from .encodings import ENCODINGS, by_code, encoded

MAGIC = b"DDS "
DDSD = 0x1 | 0x2 | 0x4 | 0x8 | 0x1000 | 0x20000  # CAPS HEIGHT WIDTH PITCH PIXELFORMAT MIPMAPCOUNT
DDPF_FOURCC = 0x4
DDSCAPS = 0x8 | 0x1000 | 0x400000  # COMPLEX TEXTURE MIPMAP
DDSCAPS2_CUBE_ALL = 0x200 | 0xFC00  # CUBEMAP + POSITIVEX … NEGATIVEZ
D3D10_RESOURCE_DIMENSION_TEXTURE2D = 3
DDS_RESOURCE_MISC_TEXTURECUBE = 0x4


def faces_to_lh(level: NDArray) -> NDArray:
    """envmap faces ``(6, N, N, C)`` → the left-handed producer's faces (§1.3.1: their
    ±Z are envmap's ∓Z, ±X/±Z flipped left↔right, ±Y top↔bottom)."""
    from ..conventions import LH_FACES

    out = [None] * 6
    for f, (g, lr, tb) in enumerate(LH_FACES):  # envmap face f = their face g, flipped
        face = level[f]
        face = face[:, ::-1] if lr else face
        face = face[::-1] if tb else face
        out[g] = face
    return np.stack(out)


def faces_from_lh(level: NDArray) -> NDArray:
    """Inverse of :func:`faces_to_lh` (the flips are involutions)."""
    from ..conventions import LH_FACES

    out = []
    for g, lr, tb in LH_FACES:
        face = level[g]
        face = face[:, ::-1] if lr else face
        face = face[::-1] if tb else face
        out.append(face)
    return np.stack(out)


#: envmap's tag in the first 32 of the 44 bytes of ``dwReserved1`` ("unused" for
#: Direct3D; writers put their signature there, NVTT at bytes 36–43): magic, encoding
#: (8 bytes), lobe (12 bytes, ASCII, NUL-padded), cmft gloss scale and bias (float32) —
#: what a DDS cannot otherwise say (RGBM and RGBD share R8G8B8A8_UNORM)
TAG = struct.Struct("<4s8s12s2f")
TAG_MAGIC = b"envm"


def encode_dds(faces: list[NDArray], encoding: str = "rgba16f",
               lobe: str = "", gloss: tuple[float, float] = (0.0, 0.0)) -> bytes:  # fmt: skip
    """The bytes of a DDS cube map of the levels ``faces`` (each ``(6, N_m, N_m, C)``,
    envmap faces, level 0 first); :data:`ENCODINGS` name ``encoding``; ``lobe`` and
    ``gloss`` (scale, bias) go into the :data:`TAG`."""
    enc = ENCODINGS.get(encoding)
    n0, m_count = faces[0].shape[1], len(faces)
    data = [faces_to_lh(encoded(enc, f)) for f in faces]  # (6, n, n, B) each
    pf = struct.pack("<2I4s5I", 32, DDPF_FOURCC, b"DX10", 0, 0, 0, 0, 0)
    hdr = struct.pack("<7I", 124, DDSD, n0, n0, n0 * enc.texel_bytes, 0, m_count)
    tag = TAG.pack(TAG_MAGIC, enc.name.encode(), lobe.encode(), *gloss)
    hdr += tag + b"\0" * (44 - len(tag)) + pf
    hdr += struct.pack("<5I", DDSCAPS, DDSCAPS2_CUBE_ALL, 0, 0, 0)
    dx10 = struct.pack("<5I", enc.dxgi_format, D3D10_RESOURCE_DIMENSION_TEXTURE2D,
                       DDS_RESOURCE_MISC_TEXTURECUBE, 1, 0)  # fmt: skip
    body = b"".join(data[m][f].tobytes() for f in range(6) for m in range(m_count))
    return MAGIC + hdr + dx10 + body


def decode_dds(buf: bytes, where: str = "DDS", encoding: str | None = None) -> dict[str, Any]:
    """Parse a DX10 DDS cube map of an :data:`ENCODINGS` format → ``levels`` (list of
    ``(6, N_m, N_m, 3)`` float32 **envmap** faces), ``encoding`` and ``tag`` (envmap's
    :data:`TAG`: encoding, lobe, gloss scale and bias; {} in other writers' files).  The
    LDR packings share DXGI code 28 (R8G8B8A8_UNORM): the tag, else ``encoding``, names
    which one (default rgbm)."""

    def bad(msg: str) -> InputFileError:
        return InputFileError(f"{where}: not a readable DDS cube map: {msg}")

    if len(buf) < 148 or buf[:4] != MAGIC:
        raise bad("no 'DDS ' magic")
    size, _flags, h, w, _pitch, _depth, m_count = struct.unpack_from("<7I", buf, 4)
    fourcc = buf[84:88]
    _caps, caps2 = struct.unpack_from("<2I", buf, 108)
    if size != 124 or fourcc != b"DX10":
        raise bad("no DX10 header (only DX10 DDS files are read)")
    dxgi, _dim, misc, arr, _m2 = struct.unpack_from("<5I", buf, 128)
    if not (misc & DDS_RESOURCE_MISC_TEXTURECUBE or caps2 & 0x200) or w != h or arr != 1:
        raise bad(f"not one square cube map ({w}x{h}, {arr} array elements)")
    magic, tenc, tlobe, g_scale, g_bias = TAG.unpack_from(buf, 32)
    meta: dict[str, Any] = {}
    if magic == TAG_MAGIC:  # written by envmap
        tenc, tlobe = tenc.rstrip(b"\0").decode("ascii", "replace"), tlobe.rstrip(b"\0")
        meta = {"encoding": tenc, "lobe": tlobe.decode("ascii", "replace") or None,
                "gloss_scale": g_scale, "gloss_bias": g_bias}  # fmt: skip
        encoding = encoding or (tenc if tenc in ENCODINGS.names() else None)
    enc = ENCODINGS.get(encoding) if encoding else by_code("dxgi_format", dxgi)
    if enc is None or enc.dxgi_format != dxgi:
        raise bad(f"DXGI format {dxgi} is not one of envmap's encodings")
    m_count = max(1, m_count)
    if m_count > max(1, w).bit_length():  # more levels than halvings down to 1²
        raise bad(f"{m_count} mip levels for a {w}² face (at most {max(1, w).bit_length()})")
    sizes = [max(1, w >> m) for m in range(m_count)]
    per_face = sum(n * n * enc.texel_bytes for n in sizes)
    if len(buf) < 148 + 6 * per_face:
        raise bad(f"{len(buf)} bytes, {6} faces of {m_count} levels need {148 + 6 * per_face}")
    lh = [[] for _ in range(m_count)]
    p = 148
    for _f in range(6):
        for m, n in enumerate(sizes):
            k = n * n * enc.texel_bytes
            raw = np.frombuffer(buf, dtype=np.uint8, count=k, offset=p)
            lh[m].append(raw.reshape(n, n, enc.texel_bytes))
            p += k
    levels = [faces_from_lh(enc.from_bytes(np.stack(lv))) for lv in lh]
    return {"levels": levels, "encoding": enc.name, "tag": meta}
