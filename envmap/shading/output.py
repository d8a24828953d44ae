"""Writing renderings: HDR EXR, per-term layer files and a tone-mapped PNG preview.

``OUT.exr`` holds the image; with ``layers`` every term goes to ``OUT.<term>.exr``
beside it (``ambient``, ``diffuse``, ``specular``, ``ibl_diffuse``, ``ibl_specular``,
``background``, ``coverage``).  The preview is tone-mapped with
:func:`envmap.hdr.tonemap.tonemap` (``filmic`` by default) when that module is present,
else clamped.  All files of one call are written atomically together
(:mod:`envmap.hdr.atomic`): either all appear or none.
"""

from __future__ import annotations

import os
from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike, NDArray


def display(pixels: ArrayLike, exposure: float = 0.0, method: str = "filmic") -> NDArray:
    """Display-linear values in [0, 1] ``(H, W, 3)`` of scene-linear ``pixels``."""
    px = np.asarray(pixels, dtype=np.float64)[..., :3]
    try:
        from ..hdr.tonemap import tonemap
    except ImportError:  # the tone-mapping module is optional: clamp
        return np.clip(px * 2.0**exposure, 0.0, 1.0).astype(np.float32)
    return tonemap(px, method, exposure=exposure)


def layer_path(path: str, name: str) -> str:
    stem, ext = os.path.splitext(path)
    return f"{stem}.{name}{ext}"


def write_rendering(
    image: ArrayLike,
    path: str | None,
    *,
    layers: dict[str, NDArray] | None = None,
    preview: str | None = None,
    exposure: float = 0.0,
    method: str = "filmic",
    force: bool = False,
    inputs: Iterable[str] = (),
) -> list[str]:
    """Write ``image`` (and ``layers``, and a ``preview`` tone mapped with ``method``)
    atomically; returns the paths."""
    from ..hdr.atomic import _check_target, _write_atomically
    from ..hdr.formats import _stored, _writer_job, format_for_path

    items: list[tuple[str, NDArray]] = []
    if path is not None:
        items.append((path, np.asarray(image, np.float32)))
        for name, px in (layers or {}).items():
            items.append((layer_path(path, name), np.asarray(px, np.float32)))
    if preview is not None:
        items.append((preview, display(image, exposure, method)))
    jobs = []
    ins = [os.fspath(x) for x in inputs]
    for p, px in items:
        fmt = format_for_path(p)
        st = fmt.sample_type(None)
        data = _stored(px, fmt, st, p)
        _check_target(p, force, ins)
        jobs.append((p, _writer_job(fmt, data, {}, st)))
    _write_atomically(jobs)
    return [p for p, _ in items]


def label_image(img: NDArray, columns=(), rows=(), height: int = 22) -> NDArray:  # type: ignore[no-untyped-def]
    """A display image ``(H, W, 3)`` (values in [0, 1], any encoding) with a dark bar of
    ``columns`` labels above it (one per equal-width column, or one string across) and,
    if ``rows`` are given, a bar of row labels at its left (one per equal-height row).
    White text, OpenCV's Hershey simplex font."""
    import cv2

    cols = [columns] if isinstance(columns, str) else list(columns)
    img = np.asarray(img, dtype=np.float32)[..., :3]
    if rows:
        width = 8 + 7 * max(len(r) for r in rows)
        left = np.zeros((img.shape[0], width, 3), np.uint8)
        step = img.shape[0] / len(rows)
        for k, text in enumerate(rows):
            y = int((k + 0.5) * step) + 4
            cv2.putText(left, text, (4, y), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255),
                        1, cv2.LINE_AA)  # fmt: skip
        img = np.concatenate([left.astype(np.float32) / 255.0, img], axis=1)
    bar = np.zeros((height, img.shape[1], 3), np.uint8)
    if cols:
        x0 = width if rows else 0
        step = (img.shape[1] - x0) / len(cols)
        for k, text in enumerate(cols):
            cv2.putText(bar, text, (int(x0 + k * step) + 4, height - 7), cv2.FONT_HERSHEY_SIMPLEX,
                        0.42, (255, 255, 255), 1, cv2.LINE_AA)  # fmt: skip
    return np.concatenate([bar.astype(np.float32) / 255.0, img], axis=0)


def label_preview(path: str, columns=(), rows=()) -> None:  # type: ignore[no-untyped-def]
    """Add :func:`label_image` bars to an 8-bit preview file in place (atomically)."""
    from ..hdr.io import read_image, write_image
    from ..metrics import srgb_decode, srgb_encode

    img, _ = read_image(path)
    out = label_image(srgb_encode(np.clip(img[..., :3], 0.0, 1.0)), columns, rows)
    write_image(path, srgb_decode(out).astype(np.float32), force=True)
