"""Multi-part OpenEXR files (:func:`write_parts`), written with the format table of
:mod:`envmap.hdr.formats` and the EXR header and channel helpers of
:mod:`envmap.hdr.exr`; :func:`envmap.load` reads a part with ``part=``."""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import UsageError
from .atomic import _check_target, _write_atomically, size_bounded
from .exr import _exr_channels, _exr_header, exr_threads
from .formats import _as_image, _stored, format_for_path


def write_parts(
    path: str | os.PathLike,
    parts: Mapping[str, tuple[ArrayLike, Mapping[str, Any] | None]],
    *,
    dtype: str | None = None,
    compression: str | None = None,
    force: bool = False,
    input_paths: Iterable[str | os.PathLike] = (),
) -> None:
    """Write a multi-part OpenEXR file, atomically: one part per ``name → (pixels,
    attrs)`` (pixels ``(H, W, C)`` linear, attributes as for
    :func:`~envmap.hdr.formats.write_image`).  :func:`envmap.load` reads a part with
    ``part=name`` (or its index).

    Raises
    ------
    UsageError
        No parts, a non-EXR path, a bad sample type, compression or pixel array.
    OutputFileError
        The file exists (and not ``force``), is an input, or cannot be written.
    """
    import OpenEXR

    p = os.fspath(path)
    fmt = format_for_path(p)
    if fmt.name != "exr" or not parts:
        raise UsageError(f"{p}: write_parts writes one or more parts to an .exr file")
    st = fmt.sample_type(dtype)
    comp = fmt.compression(compression)
    built = []
    for name, (px, attrs) in parts.items():
        stored = _stored(_as_image(px), fmt, st, p)
        header = _exr_header({**dict(attrs or {}), **comp})
        built.append((str(name), header, _exr_channels(stored)))
    _check_target(p, force, [os.fspath(x) for x in input_paths])

    # OpenEXR: every part of a file shares one display window (here: the largest part)
    hmax = max(next(iter(ch.values())).shape[0] for _, _, ch in built)
    wmax = max(next(iter(ch.values())).shape[1] for _, _, ch in built)
    display = (np.array([0, 0], np.int32), np.array([wmax - 1, hmax - 1], np.int32))

    def job(tmp: str) -> None:
        exr_parts = [
            OpenEXR.Part({**h, "displayWindow": display}, ch, name=n) for n, h, ch in built
        ]
        exr_threads()
        with OpenEXR.File(exr_parts) as f:
            f.write(tmp)

    nbytes = sum(int(a.nbytes * 1.1) + 16 * a.shape[0] for _, _, ch in built for a in ch.values())
    _write_atomically([(p, size_bounded(job, nbytes))])


__all__ = ["write_parts"]
