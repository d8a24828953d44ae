"""envmap's metadata in files: where each format carries it, and how it is decoded.

Metadata written: ``envmap:projection``, ``envmap:layout`` (cube maps),
``envmap:convention``, ``envmap:colorspace``, ``envmap:chromaticities`` (8 floats: red,
green, blue, white CIE xy, OpenEXR's order; EXR files also get OpenEXR's standard
``chromaticities`` attribute), ``envmap:world_from_probe`` (9 floats, row major),
``envmap:scale``, ``envmap:provenance`` (JSON list).  A format keeps it in one of
three carriers: ``envmap:*`` file attributes (EXR), a JSON object ``{"envmap": {...}}``
in the ``ImageDescription`` tag (TIFF), or a JSON sidecar ``OUT.envmap.json`` beside the
file (hdr, pfm, png, jpeg).  The sidecar of a six-file cube map set (a path pattern
containing ``{face}``) is ``PATTERN.envmap.json`` with ``{face}`` replaced by ``faces``.
Metadata read back is validated; bad values raise :class:`~envmap.errors.InputFileError`.
"""

from __future__ import annotations

import json
import os
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InputFileError
from .atomic import _one_line

if TYPE_CHECKING:
    from ..envmap import EnvMap

SIDECAR_SUFFIX = ".envmap.json"
META_PREFIX = "envmap:"
FACE_TOKEN = "{face}"
#: metadata keys stored in files (EnvMap.meta keys, see envmap.envmap.KNOWN_META)
PERSISTED_META = (
    "projection",
    "layout",
    "convention",
    "colorspace",
    "chromaticities",
    "world_from_probe",
    "scale",
    "provenance",
    "cube_view",
)


class MetaCarrier(ABC):
    """Where a format keeps envmap's metadata."""

    name = "abstract"

    @abstractmethod
    def embed(self, attrs: dict[str, Any], meta: Mapping[str, Any]) -> dict[str, Any]:
        """File attributes carrying ``meta`` (added to ``attrs``)."""

    def sidecar(self, meta: Mapping[str, Any]) -> str | None:
        """Text of the JSON sidecar, or ``None`` when the file itself carries it."""
        return None


class AttributeCarrier(MetaCarrier):
    """``envmap:*`` file attributes (EXR)."""

    name = "attributes"

    def embed(self, attrs: dict[str, Any], meta: Mapping[str, Any]) -> dict[str, Any]:
        out = dict(attrs)
        for k, v in meta.items():
            if k == "provenance":
                v = json.dumps(list(v))
            elif k in ("world_from_probe", "chromaticities"):
                v = tuple(float(x) for x in np.asarray(v, dtype=np.float64).ravel())
            out[META_PREFIX + k] = v
        return out


class DescriptionCarrier(MetaCarrier):
    """A JSON object ``{"envmap": {...}}`` in the ``ImageDescription`` tag (TIFF)."""

    name = "description"

    def embed(self, attrs: dict[str, Any], meta: Mapping[str, Any]) -> dict[str, Any]:
        return {**attrs, "ImageDescription": _meta_json(meta)}


class SidecarCarrier(MetaCarrier):
    """A JSON sidecar ``OUT.envmap.json`` beside the file (hdr, pfm, png, jpeg)."""

    name = "sidecar"

    def embed(self, attrs: dict[str, Any], meta: Mapping[str, Any]) -> dict[str, Any]:
        return dict(attrs)

    def sidecar(self, meta: Mapping[str, Any]) -> str | None:
        return _meta_json(meta, indent=2) + "\n"


def _meta_json(meta: Mapping[str, Any], indent: int | None = None) -> str:
    m = {
        k: (
            np.asarray(v, dtype=np.float64).ravel().tolist()
            if k in ("world_from_probe", "chromaticities")
            else list(v)
            if k == "provenance"
            else v
        )
        for k, v in meta.items()
    }
    return json.dumps({"envmap": m}, indent=indent, ensure_ascii=False)


def _sidecar_path(path: str) -> str:
    return path.replace(FACE_TOKEN, "faces") + SIDECAR_SUFFIX


def _decode_meta(raw: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Validate envmap metadata read from a file, attribute or sidecar."""
    out: dict[str, Any] = {}
    try:
        for k, v in raw.items():
            if k == "world_from_probe":
                q = np.asarray(v, dtype=np.float64)
                if q.size != 9 or not np.all(np.isfinite(q)):
                    raise ValueError(f"world_from_probe needs 9 finite numbers, got {v!r}")
                out[k] = q.reshape(3, 3)
            elif k == "provenance":
                items = json.loads(v) if isinstance(v, str) else v
                if not isinstance(items, list):
                    raise ValueError("provenance must be a list of strings")
                out[k] = tuple(str(x) for x in items)
            elif k == "chromaticities":
                c = np.asarray(v, dtype=np.float64).ravel()
                if c.size != 8 or not np.all(np.isfinite(c)):
                    raise ValueError(f"chromaticities need 8 finite numbers, got {v!r}")
                out[k] = tuple(float(x) for x in c)
            elif k == "scale":
                out[k] = float(v)
            else:
                out[k] = str(v)
    except (TypeError, ValueError) as e:
        raise InputFileError(f"{where}: bad envmap metadata: {_one_line(e)}") from None
    return out


def _file_meta(attrs: Mapping[str, Any], path: str) -> dict[str, Any] | None:
    """envmap metadata carried by the file itself (attributes or ImageDescription)."""
    raw = {k[len(META_PREFIX) :]: v for k, v in attrs.items() if k.startswith(META_PREFIX)}
    if raw:
        return _decode_meta(raw, path)
    desc = attrs.get("ImageDescription")
    if isinstance(desc, str) and desc.lstrip().startswith("{"):
        try:
            obj = json.loads(desc)
        except ValueError:
            return None
        if isinstance(obj, dict) and isinstance(obj.get("envmap"), dict):
            return _decode_meta(obj["envmap"], path)
    return None


def _sidecar_meta(path: str) -> dict[str, Any] | None:
    side = _sidecar_path(path)
    if not os.path.isfile(side):
        return None
    try:
        with open(side, encoding="utf-8") as f:
            obj = json.load(f)
    except (OSError, ValueError) as e:
        raise InputFileError(f"{side}: cannot read the metadata sidecar: {_one_line(e)}") from None
    if not isinstance(obj, dict) or not isinstance(obj.get("envmap"), dict):
        raise InputFileError(f"{side}: not an envmap metadata sidecar (no 'envmap' object)")
    return _decode_meta(obj["envmap"], side)


def _meta_to_store(
    em: EnvMap, layout: str | None, convention: str, cube_view: str | None = None
) -> dict[str, Any]:
    """The metadata written with ``em`` (keys of :data:`PERSISTED_META` that are set;
    ``cube_view`` for a cube map in a layout: :data:`envmap.layouts.CUBE_VIEWS`, which
    tells files written before the views existed — literal faces — from later ones)."""
    values = {
        "projection": em.projection.name,
        "layout": layout,
        "convention": convention,
        "cube_view": cube_view if em.projection.image_ndim == 3 else None,
        "colorspace": em.colorspace,
        **{
            k: em.meta.get(k) for k in ("chromaticities", "world_from_probe", "scale", "provenance")
        },
    }
    return {k: values[k] for k in PERSISTED_META if values.get(k) is not None}
