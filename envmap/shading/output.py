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
