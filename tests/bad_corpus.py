"""The bad-input corpus (generated, never committed): broken, odd and hostile files, one
or more per class of fault found so far (issue 17 and before).

:func:`build_corpus` writes it and says which files are bad (every command must refuse
them with a clean error) and which are odd but valid (every command must succeed).  Used
by ``tests/test_bad_input.py`` (through ``batch``) and ``tests/test_corpus_cli.py``
(every CLI command over every file).
"""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import numpy as np

from envmap.hdr.io import write_image


def _png_chunk(t: bytes, d: bytes) -> bytes:
    return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d))


def _png_header(w: int, h: int) -> bytes:
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + _png_chunk(b"IHDR", ihdr)
        + _png_chunk(b"IDAT", zlib.compress(b"\0" * 64))
        + _png_chunk(b"IEND", b"")
    )


def latlong(h: int = 8, c: int = 3, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).random((h, 2 * h, c), dtype=np.float32)


def build_corpus(d: Path) -> tuple[dict[str, str], list[str]]:
    """Writes the corpus; returns ({bad file: what is wrong}, [odd but valid files])."""
    d.mkdir()
    good = {}
    for ext in ("exr", "hdr", "png"):
        p = d / f"valid.{ext}"
        write_image(p, latlong(16) * (1.0 if ext != "png" else 0.5))
        good[ext] = p.read_bytes()
    bad: dict[str, str] = {}

    def put(name: str, data: bytes, why: str) -> None:
        (d / name).write_bytes(data)
        bad[str(d / name)] = why

    for ext, data in good.items():
        put(f"truncated_{ext}.{ext}", data[: len(data) * 3 // 5], f"truncated {ext}")
        put(
            f"garbage_header_{ext}.{ext}", data[:4] + bytes(range(256)) * 2, f"garbage {ext} header"
        )
        put(f"wrong_magic_{ext}.{ext}", b"XXXX" + data[4:], f"wrong {ext} magic")
    put("empty.exr", b"", "0-byte file")
    put("zero_size.png", _png_header(0, 0), "a 0 × 0 PNG")
    put("huge_decl_png.png", _png_header(10**6, 10**6), "a PNG declaring 10⁶ × 10⁶")
    put(
        "huge_decl_hdr.hdr",
        b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 1000000 +X 1000000\n" + bytes(64),
        "an HDR declaring 10⁶ × 10⁶",
    )
    put("huge_decl.pfm", b"PF\n1000000 1000000\n-1\n" + bytes(64), "a PFM declaring 10⁶ × 10⁶")
    write_image(d / "one_by_one.exr", np.ones((1, 1, 3), np.float32))
    bad[str(d / "one_by_one.exr")] = "1 × 1: square, projection ambiguous"
    nan = latlong(8)
    nan[2, 3, 0], nan[4, 5, 1] = np.nan, np.inf
    write_image(d / "nan_inf.exr", nan)
    bad[str(d / "nan_inf.exr")] = "NaN and Inf texels (nonfinite='error')"
    attrs = {"envmap:projection": "octahedral"}  # needs a square image
    write_image(d / "wrong_aspect.exr", np.ones((8, 24, 3), np.float32), attrs)
    bad[str(d / "wrong_aspect.exr")] = "3:1 image declared octahedral"
    bad[str(d / "does_not_exist.exr")] = "no such file"

    # issue 17: a gain map cut off, garbage behind an EXR magic, links that lead nowhere,
    # a folder with an image's name
    uhdr = d / "ultrahdr.jpg"
    write_image(uhdr, latlong(8) * 4, dtype="half")
    put("ultrahdr_cut.jpg", uhdr.read_bytes()[: len(uhdr.read_bytes()) * 95 // 100],
        "an Ultra HDR JPEG cut at 95 % (gain map lost)")  # fmt: skip
    put("exr_magic_garbage.exr", b"\x76\x2f\x31\x01\x02\x00\x00\x00" + bytes(range(128, 256)) * 8,
        "garbage (not UTF-8) after an EXR magic")  # fmt: skip
    os.symlink("loop_b.exr", d / "loop_a.exr")
    os.symlink("loop_a.exr", d / "loop_b.exr")
    bad[str(d / "loop_a.exr")] = "a symlink loop"
    os.symlink("nowhere.exr", d / "broken_link.exr")
    bad[str(d / "broken_link.exr")] = "a broken symlink"
    (d / "a_folder.exr").mkdir()
    bad[str(d / "a_folder.exr")] = "a folder"

    valid = []
    neg = latlong(8) - 0.5
    for name, px, kw in (
        ("negative.exr", neg, {}),
        ("single_channel.exr", latlong(8, 1), {}),
        ("rgba.exr", latlong(8, 4), {}),
        ("sixteen_bit.png", latlong(8) * 0.9, {"dtype": "uint16"}),
        ("tiny_2x1.exr", latlong(1), {}),
    ):
        write_image(d / name, px, **kw)
        valid.append(str(d / name))
    valid.append(str(uhdr))
    # chunk tables damaged: OpenEXR rebuilds them; the pixels must equal the intact
    # file's (one scanline per chunk: 16 chunks, the first two entries are damaged)
    write_image(d / "chunks_intact.exr", latlong(16), compression="none")
    valid.append(str(d / "chunks_intact.exr"))
    intact = (d / "chunks_intact.exr").read_bytes()
    table = _chunk_table_offset(intact)
    for name, entry in (("chunks_zeroed.exr", bytes(16)),
                        ("chunks_past_eof.exr", (10**9).to_bytes(8, "little") * 2)):  # fmt: skip
        (d / name).write_bytes(intact[:table] + entry + intact[table + len(entry) :])
        valid.append(str(d / name))
    return bad, valid


def _chunk_table_offset(exr: bytes) -> int:
    """Where the offset table of a single-part EXR starts (after the header's attributes,
    each ``name\\0 type\\0 int32 size, value``, and the terminating null byte)."""
    i = 8
    while exr[i] != 0:
        j = exr.index(b"\0", i)
        k = exr.index(b"\0", j + 1)
        i = k + 5 + struct.unpack_from("<i", exr, k + 1)[0]
    return i + 1
