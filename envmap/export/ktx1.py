"""KTX 1.1 cube maps as Filament's ``cmgen`` writes them: writer and reader.

Layout (Khronos "KTX File Format Specification" 1.1): the identifier
``«KTX 11»\\r\\n\\x1A\\n``, endianness ``0x04030201``, ``glType``, ``glTypeSize``,
``glFormat``, ``glInternalFormat``, ``glBaseInternalFormat``, width, height, depth 0,
numberOfArrayElements 0, numberOfFaces 6, numberOfMipmapLevels, bytesOfKeyValueData;
key/value pairs (``keyAndValueByteSize`` + key NUL value, padded to 4); then per level
``imageSize`` (bytes of **one** face, for a non-array cube map) followed by the six faces
(+X −X +Y −Y +Z −Z, each padded to 4).

Filament's ``Ktx1Bundle`` reads the spherical harmonics from the key ``sh``: 9 lines of
three decimal numbers (``r g b``), the shader-ready coefficients that cmgen writes with
``--sh-shader`` (:func:`envmap.prefilter.sh_to_filament`); the level of roughness ``r``
is ``lod = (M − 1) · r (2 − r)`` (Filament's ``IndirectLight``).  Faces follow the
OpenGL cube rules (envmap's own, docs/conventions.md §2.2), rows from t = 0.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputFileError
from .encodings import ENCODINGS, encoded

IDENTIFIER = b"\xabKTX 11\xbb\r\n\x1a\n"
ENDIAN = 0x04030201


def sh_text(coeffs: list[list[float]]) -> str:
    """cmgen's text form of 9 × 3 coefficients: one ``r g b`` line per coefficient."""
    return "".join(" ".join(f"{float(v):.9g}" for v in row[:3]) + "\n" for row in coeffs)


def encode_ktx1(
    faces: list[NDArray], encoding: str = "rgba16f", keyvalues: dict[str, str] | None = None
) -> bytes:
    """The bytes of a KTX1 cube map of the levels ``faces`` (each ``(6, N_m, N_m, C)``,
    level 0 first); string key/values (cmgen: ``sh``)."""
    enc = ENCODINGS.get(encoding)
    gl_type, gl_format, gl_internal, gl_base = enc.gl
    type_size = enc.type_size if enc.name != "rgb9e5" else 4
    kv = b""
    for key, val in (keyvalues or {}).items():
        entry = key.encode("utf-8") + b"\0" + val.encode("utf-8") + b"\0"
        kv += struct.pack("<I", len(entry)) + entry + b"\0" * (-len(entry) % 4)
    n0 = faces[0].shape[1]
    head = IDENTIFIER + struct.pack("<13I", ENDIAN, gl_type, type_size, gl_format, gl_internal,
                                    gl_base, n0, n0, 0, 0, 6, len(faces), len(kv))  # fmt: skip
    body = []
    for f in faces:
        b = encoded(enc, f)
        face_bytes = b[0].nbytes
        body.append(struct.pack("<I", face_bytes))
        for k in range(6):
            body.append(b[k].tobytes() + b"\0" * (-face_bytes % 4))
    return head + kv + b"".join(body)


def decode_ktx1(buf: bytes, where: str = "KTX1", encoding: str | None = None) -> dict[str, Any]:
    """Parse a KTX1 cube map → ``levels`` (``(6, N_m, N_m, 3)`` float32), ``encoding``,
    ``keyvalues`` (str → str)."""

    def bad(msg: str) -> InputFileError:
        return InputFileError(f"{where}: not a readable KTX1 cube map: {msg}")

    if len(buf) < 64 or buf[:12] != IDENTIFIER:
        raise bad("no KTX 1.1 identifier")
    vals = struct.unpack_from("<13I", buf, 12)
    if vals[0] != ENDIAN:
        raise bad("big-endian files are not read")
    gl_type, _ts, gl_format, gl_internal, _b, w, h, _d, _a, nf, m_count, kv_len = vals[1:]
    if nf != 6 or w != h:
        raise bad(f"{nf} faces of {w}x{h}")
    cands = [e for _, e in ENCODINGS.items() if e.gl[2] == gl_internal and e.gl[0] == gl_type]
    if encoding:
        cands = [ENCODINGS.get(encoding)]
    if not cands or cands[0].gl[2] != gl_internal:
        raise bad(f"glInternalFormat 0x{gl_internal:X} is not one of envmap's encodings")
    enc = cands[0]
    kvs: dict[str, str] = {}
    p, end = 64, 64 + kv_len
    while p < end:
        (n,) = struct.unpack_from("<I", buf, p)
        key, _, val = buf[p + 4 : p + 4 + n].partition(b"\0")
        kvs[key.decode("utf-8", "replace")] = val.rstrip(b"\0").decode("utf-8", "replace")
        p += 4 + n + (-n % 4)
    p = end
    levels = []
    if max(1, m_count) > max(1, w).bit_length():  # more levels than halvings down to 1²
        raise bad(f"{m_count} mip levels for a {w}² face (at most {max(1, w).bit_length()})")
    for m in range(max(1, m_count)):
        n = max(1, w >> m)
        (size,) = struct.unpack_from("<I", buf, p)
        p += 4
        faces = []
        for _k in range(6):
            raw = np.frombuffer(buf, dtype=np.uint8, count=size, offset=p)
            faces.append(raw.reshape(n, n, enc.texel_bytes))
            p += size + (-size % 4)
        levels.append(enc.from_bytes(np.stack(faces)))
    _ = gl_format
    return {"levels": levels, "encoding": enc.name, "keyvalues": kvs}
