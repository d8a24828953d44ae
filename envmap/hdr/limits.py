"""Read limits shared by the readers (:mod:`envmap.hdr.codecs`, :mod:`envmap.hdr.ultrahdr`)."""

from __future__ import annotations

from ..errors import InputFileError


def _check_size(path: str, w: int, h: int, max_pixels: int) -> None:
    """Refuse a ``w × h`` image above ``max_pixels`` before decoding it."""
    if w * h > max_pixels:
        raise InputFileError(
            f"{path}: a {w}x{h} image has {w * h} pixels, more than max_pixels={max_pixels}"
        )
