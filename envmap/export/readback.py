"""Reading exported KTX2, DDS and KTX1 cubes back: :func:`read_cube` (every level, as
envmap faces) and the :data:`envmap.hdr.formats.FORMATS` reader behind ``envmap.load``
(:func:`read_for_load`).  Imports only the container modules, so that the image-format
registry can use it without importing the export package's writers."""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from ..errors import EnvmapError, InputFileError, UsageError
from .orientation import ORIENTATIONS, faces_mirror_x

_READERS = {".ktx2": "ktx2", ".dds": "dds", ".ktx": "ktx1"}


def _decode(kind: str, buf: bytes, p: str, encoding: str | None) -> dict[str, Any]:
    if kind == "ktx2":
        from .ktx2 import decode_ktx2

        out = decode_ktx2(buf, p)
        if out["meta"].get("format") == "threejs":  # three.js's x-mirrored faces
            out["levels"] = [faces_mirror_x(f) for f in out["levels"]]
    elif kind == "dds":
        from .dds import decode_dds

        out = decode_dds(buf, p, encoding)
        out["meta"] = out.pop("tag")  # envmap's header tag: encoding, lobe, gloss
    else:
        from .ktx1 import decode_ktx1
        from .ktx2 import META_KEY

        out = decode_ktx1(buf, p, encoding)
        try:
            out["meta"] = json.loads(out["keyvalues"].get(META_KEY, "{}"))
        except ValueError as e:
            raise InputFileError(f"{p}: key {META_KEY} is not JSON ({e})") from None
    if not isinstance(out["meta"], dict):
        raise InputFileError(f"{p}: its IBL description is not a JSON object")
    return out


def read_cube(path: str | os.PathLike, encoding: str | None = None) -> dict[str, Any]:
    """Decode a KTX2, DDS or KTX1 cube written by :func:`export`: ``levels`` (list of
    ``(6, N_m, N_m, 3)`` float32 envmap faces), ``encoding``, ``meta``, ``container``."""
    p = os.fspath(path)
    kind = _READERS.get(os.path.splitext(p)[1].lower())
    try:
        with open(p, "rb") as f:
            buf = f.read()
    except OSError as e:
        raise InputFileError(f"{p}: cannot read: {e.strerror or e}") from None
    if kind is None:
        kind = {b"\xabKTX 20": "ktx2", b"\xabKTX 11": "ktx1"}.get(buf[:7], "dds")
    try:
        out = _decode(kind, buf, p, encoding)
    except EnvmapError:
        raise
    except Exception as e:  # noqa: BLE001 - a damaged file: a field pointing past the end …
        msg = " ".join(str(e).split()) or type(e).__name__
        raise InputFileError(f"{p}: not a readable {kind} cube map: {msg}") from None
    return {**out, "container": kind}


def read_for_load(path: str, max_pixels: int, part: Any, channels: Any):
    """:data:`envmap.hdr.formats.FORMATS` reader of KTX2/DDS/KTX1 cubes: level ``part``
    (int, default 0) as an ``hstrip`` image ``(N, 6N, 3)`` of envmap faces, with the
    envmap metadata attributes (cubemap, hstrip) and the file's IBL description."""
    from ..layouts import faces_to_image

    got = read_cube(path)
    k = 0 if part is None else int(part)
    if not 0 <= k < len(got["levels"]):
        raise InputFileError(f"{path}: has levels 0 … {len(got['levels']) - 1}, not {part}")
    if channels is not None:
        raise UsageError(f"{path}: channels= does not apply to {got['container']} cubes")
    faces = got["levels"][k]
    if faces.size > max_pixels * 3:
        raise InputFileError(f"{path}: level {k} has more than {max_pixels} pixels")
    orientation = ORIENTATIONS[got["meta"].get("format") or got["container"]]
    attrs = {
        "envmap:projection": "cubemap",
        "envmap:layout": "hstrip",
        "envmap:convention": "envmap",
        "envmap:cube_view": "inside",  # faces_to_image's default view, below
        "ibl:container": got["container"],
        "ibl:encoding": got["encoding"],
        "ibl:levels": len(got["levels"]),
        "ibl:level": k,
        "ibl:orientation": orientation,
    }
    for key in ("lobe", "mapping", "range", "irradiance"):
        if got["meta"].get(key) is not None:
            attrs[f"ibl:{key}"] = str(got["meta"][key])
    return faces_to_image(faces, "hstrip").astype(np.float32), attrs


def is_exported(path: str | os.PathLike) -> bool:
    """Whether ``path`` names a KTX2, DDS or KTX1 file (by extension)."""
    return os.path.splitext(os.fspath(path))[1].lower() in _READERS and os.path.isfile(path)
