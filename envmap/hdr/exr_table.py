"""Is the chunk offset table of an OpenEXR file intact?

An OpenEXR file lists, after its header, the byte offset of every chunk (a block of
scanlines or a tile).  When entries are zero or point past the end of the file (a file
cut and re-padded, a damaged copy), OpenEXR rebuilds the table by scanning the chunks
and reads the pixels anyway.  That recovery is kept; :func:`damaged_chunk_offsets`
lets ``envmap info`` say that the file was repaired on read.

Covers single-part files, scanline or tiled (one level, MIP or RIP levels); for
anything else (multi-part, deep) it answers ``None`` (not checked).

Reference: OpenEXR *File Layout* (openexr.com, "The Offset Tables"; lines per chunk by
compression: none, RLE, ZIPS 1; ZIP, PXR24 16; PIZ, B44, B44A, DWAA 32; DWAB 256).
"""

from __future__ import annotations

import struct

_MAGIC = b"\x76\x2f\x31\x01"
_SINGLE_TILED = 0x200
_MULTI_OR_DEEP = 0x1000 | 0x800
#: scanlines per chunk, by the compression attribute's value
_LINES = {0: 1, 1: 1, 2: 1, 3: 16, 4: 32, 5: 16, 6: 32, 7: 32, 8: 32, 9: 256}
_MAX_HEADER = 1 << 20


def _header(data: bytes) -> tuple[dict[str, bytes], int] | None:
    """Attributes ``{name: value bytes}`` of a single-part header and where it ends."""
    attrs, i = {}, 8
    while i < len(data) and data[i] != 0:
        j = data.find(b"\0", i)
        k = data.find(b"\0", j + 1)
        if j < 0 or k < 0 or k + 5 > len(data):
            return None
        (n,) = struct.unpack_from("<i", data, k + 1)
        if n < 0 or k + 5 + n > len(data):
            return None
        attrs[data[i:j].decode("latin-1")] = data[k + 5 : k + 5 + n]
        i = k + 5 + n
    return (attrs, i + 1) if i < len(data) else None


def _level_sizes(n: int, mode: int, round_up: bool) -> list[int]:
    sizes, level = [], 0
    while True:
        d = 1 << level
        s = max(1, -(-n // d) if round_up else n // d)
        sizes.append(s)
        if s == 1 or mode == 0:
            return sizes
        level += 1


def _chunk_count(attrs: dict[str, bytes], tiled: bool) -> int | None:
    x0, y0, x1, y1 = struct.unpack("<4i", attrs["dataWindow"])
    w, h = x1 - x0 + 1, y1 - y0 + 1
    if not tiled:
        lines = _LINES.get(attrs["compression"][0])
        return None if lines is None else -(-h // lines)
    tx, ty, m = struct.unpack("<IIB", attrs["tiles"])
    mode, round_up = m & 0x0F, bool(m & 0x10)
    ws, hs = _level_sizes(w, mode, round_up), _level_sizes(h, mode, round_up)
    if mode == 1:  # MIP levels: both axes halve together
        n = max(len(ws), len(hs))
        ws, hs = ws + [1] * (n - len(ws)), hs + [1] * (n - len(hs))
        return sum(-(-a // tx) * -(-b // ty) for a, b in zip(ws, hs, strict=True))
    if mode == 2:  # RIP levels: every pair
        return sum(-(-a // tx) * -(-b // ty) for a in ws for b in hs)
    return -(-w // tx) * -(-h // ty)


def damaged_chunk_offsets(path: str) -> tuple[int, int] | None:
    """``(bad, total)`` chunk-table entries of the OpenEXR ``path`` that are zero, point
    into the header or past the end of the file; ``None`` when not checked (not a
    single-part scanline/tiled EXR, or a header this parser does not follow).

    Parameters
    ----------
    path : str

    Returns
    -------
    tuple of int, or None
    """
    try:
        with open(path, "rb") as f:
            head = f.read(_MAX_HEADER)
            f.seek(0, 2)
            size = f.tell()
    except OSError:
        return None
    if len(head) < 8 or not head.startswith(_MAGIC):
        return None
    (flags,) = struct.unpack_from("<I", head, 4)
    if flags & _MULTI_OR_DEEP:
        return None
    parsed = _header(head)
    if parsed is None:
        return None
    attrs, end = parsed
    try:
        n = _chunk_count(attrs, bool(flags & _SINGLE_TILED))
    except (KeyError, struct.error, IndexError):
        return None
    if n is None or n <= 0 or end + 8 * n > len(head):
        return None
    offsets = struct.unpack_from(f"<{n}Q", head, end)
    first = end + 8 * n
    bad = sum(1 for o in offsets if o < first or o >= size)
    return bad, n


__all__ = ["damaged_chunk_offsets"]
