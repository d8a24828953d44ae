"""Reading and writing environment maps: :func:`load` / :func:`save`.

Two levels:

* :func:`read_image` / :func:`write_image` — pixels ``(H, W, C)`` float32 and file
  attributes (:mod:`envmap.hdr.formats`, which lists the formats; the codecs are in
  :mod:`envmap.hdr.codecs`).
* :func:`load` / :func:`save` (this module) — :class:`~envmap.EnvMap` values: projection
  inference, cube layouts (:mod:`envmap.layouts`), conventions of other tools
  (:mod:`envmap.conventions`) and envmap's metadata (:mod:`envmap.hdr.metadata`);
  ``oiio:updirection = y`` is written on lat-long files (docs/conventions.md §1.3).  Conventions
  add their own attributes (``openexr``: the OpenEXR ``envmap`` attribute, which OIIO
  calls ``textureformat``).

Cube maps are written as one image in a layout (default ``hstrip``), or as six files with
``layout='faces'``: the path is then a pattern containing ``{face}``, replaced by ``px``,
``nx``, ``py``, ``ny``, ``pz``, ``nz`` (e.g. ``sky_{face}.exr``); a sidecar of such a
set is ``PATTERN.envmap.json`` with ``{face}`` replaced by ``faces``.

Every write is atomic (a temporary file beside the output, then ``os.replace``); nothing
is left behind when it fails.  Inputs are never overwritten, existing outputs only with
``force=True``.

The pixel-level names are re-exported here, so ``envmap.hdr.io`` remains the one entry
point.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import conventions as _conventions
from .. import layouts as _layouts
from .. import projections
from ..envmap import EnvMap
from ..errors import InputFileError, UsageError
from .atomic import _check_target, _text_job, _write_atomically
from .colour import colour_space_from_chromaticities
from .exr import mipmapped_job
from .formats import (
    DEFAULT_MAX_PIXELS,
    FORMATS,
    SAMPLE_TYPES,
    ImageFormat,
    SampleType,
    _stored,
    _writer_job,
    format_for_path,
    read_image,
    write_image,
)
from .inferred import warn_if_unlike
from .metadata import (
    FACE_TOKEN,
    META_PREFIX,
    PERSISTED_META,
    SIDECAR_SUFFIX,
    _decode_meta,
    _file_meta,
    _meta_to_store,
    _sidecar_meta,
    _sidecar_path,
)
from .policy import NEGATIVE_POLICIES, NONFINITE_POLICIES, check_values

_TEXTURE_FORMATS = {"LatLong Environment": "latlong", "CubeFace Environment": "cubemap"}


def _named(get: Callable[[str], Any], name: str, where: str) -> str:
    """Canonical name of a registry entry named in a file (bad names: InputFileError)."""
    try:
        return str(get(name).name)
    except UsageError as e:
        raise InputFileError(f"{where}: in the envmap metadata: {e}") from None


def _square_projections() -> list[str]:
    return [
        n for n, p in projections.PROJECTIONS.items() if p.image_ndim == 2 and p.shape(4) == (4, 4)
    ]


def _infer_from_shape(path: str, shape: tuple[int, int]) -> tuple[str, str | None]:
    """Projection (and cube layout) from the image shape (docs/conventions.md §2)."""
    h, w = shape
    if w == 2 * h:
        return "latlong", None
    layout = _layouts.detect_layout((h, w))
    if layout is not None:
        return "cubemap", layout
    square = "|".join(_square_projections())
    if w == h:
        raise UsageError(
            f"{path}: a square {w}x{h} image may be any of {square.replace('|', ', ')}; "
            f"pass projection= (CLI: --from {square})"
        )
    raise UsageError(
        f"{path}: cannot infer the projection of a {w}x{h} image (2:1 lat-long, 4:3/3:4 "
        f"cross, 6:1/1:6 strip); pass projection= (CLI: --from NAME)"
    )


def _read_faces(pattern: str, **read: Any) -> tuple[NDArray, dict[str, Any], str]:
    faces, attrs0 = [], {}
    for k, name in enumerate(_layouts.FACE_FILE_NAMES):
        p = pattern.replace(FACE_TOKEN, name)
        px, attrs = read_image(p, **read)
        if px.shape[0] != px.shape[1]:
            raise InputFileError(
                f"{p}: a cube face must be square, got {px.shape[1]}x{px.shape[0]}"
            )
        if faces and px.shape != faces[0].shape:
            raise InputFileError(
                f"{p}: face is {px.shape[1]}x{px.shape[0]}x{px.shape[2]}, the +X face "
                f"{faces[0].shape[1]}x{faces[0].shape[0]}x{faces[0].shape[2]}"
            )
        faces.append(px)
        if k == 0:
            attrs0 = attrs
    return np.stack(faces), attrs0, pattern.replace(FACE_TOKEN, _layouts.FACE_FILE_NAMES[0])


_LOAD_OPTIONS = (
    "projection",
    "layout",
    "convention",
    "max_pixels",
    "part",
    "channels",
    "nonfinite",
    "negative",
    "ldr_fallback",
)


def _check_payload(where: str, attrs: dict[str, Any], ldr_fallback: bool) -> None:
    """Refuse (or, with ``ldr_fallback``, warn about) a file whose announced HDR payload
    was not decoded (``_envmap_payload_lost``, set by the reader)."""
    lost = attrs.get("_envmap_payload_lost")
    if lost is None:
        return
    if not ldr_fallback:
        raise InputFileError(
            f"{where}: announces {lost} that cannot be decoded (the file is truncated or "
            "damaged); pass --ldr-fallback (ldr_fallback=True) to read its SDR base image"
        )
    import logging

    logging.getLogger("envmap").warning(
        "%s: %s cannot be decoded; read the SDR base image only (values in [0, 1], the "
        "HDR range is lost)",
        where,
        lost,
    )


def load(
    path: str | os.PathLike,
    projection: str | None = None,
    *,
    layout: str | None = None,
    convention: str | None = None,
    max_pixels: int = DEFAULT_MAX_PIXELS,
    part: int | str | None = None,
    channels: str | Iterable[str] | None = None,
    nonfinite: str = "error",
    negative: str = "keep",
    ldr_fallback: bool = False,
    **unknown: Any,
) -> EnvMap:
    """Read an environment map.

    Parameters
    ----------
    path : str or path-like
        An image file, or for ``layout='faces'`` a pattern containing ``{face}``
        (replaced by px, nx, py, ny, pz, nz).
    projection : str, optional
        The projection (registry name).  Default, in order: the file's envmap
        metadata; OpenEXR's ``envmap`` attribute; the shape (2:1 → latlong, 4:3/3:4 →
        cross, 6:1/1:6 → strip cube maps; square images need ``projection``).  A 2:1
        image is inferred as latlong; pass ``dual_paraboloid`` for that projection.
    layout : str, optional
        Cube layout (:mod:`envmap.layouts`); default from the metadata, the convention
        or the aspect ratio.
    convention : str, optional
        Convention of the file (:mod:`envmap.conventions`).  Default: the file's envmap
        metadata; else ``openexr`` for a file with OpenEXR's ``envmap`` attribute; else
        ``oiio`` (sample-border) for ``oiio:sampleborder = 1``; else ``envmap``.
    max_pixels : int
        Refuse an image (each face file) whose header declares more pixels.
    part : int or str, optional
        Part of a multi-part EXR (index or name); default the first.
    channels : str or sequence of str, optional
        A layer name or channel names (``"R,G,B"``); default RGB(A), else the one RGB
        layer, else Y(A) (:func:`envmap.hdr.codecs.select_channels`).
    nonfinite : {'error', 'repair', 'keep'}
        NaN/Inf: raise (default), fill from neighbours or keep them
        (:mod:`envmap.hdr.policy`).
    negative : {'keep', 'clamp'}
        Negative values: keep (default) or clamp to 0 with a warning.
    ldr_fallback : bool
        A file that announces an HDR payload it does not deliver (an Ultra HDR JPEG
        whose gain map is cut off or cannot be decoded,
        :func:`envmap.hdr.gainmap.announced_hdr_payload`): read its SDR base image
        with a warning naming what was lost, instead of raising (the default).

    Returns
    -------
    EnvMap
        Internal (texel-centre) map with ``meta`` colorspace, world_from_probe,
        provenance, scale (as stored), source, convention and (cube maps) layout.

    Raises
    ------
    UsageError
        Unknown option or name; a projection that cannot be inferred.
    InputFileError
        The file cannot be read, or its shape does not fit the stated projection;
        non-finite values under ``nonfinite='error'``.
    """
    if unknown:
        raise UsageError(
            f"load() got unknown option(s) {', '.join(sorted(unknown))} "
            f"(valid: {', '.join(_LOAD_OPTIONS)})"
        )
    p = os.fspath(path)
    proj_arg = projections.get(projection).name if projection is not None else None
    lay_arg = _layouts.get(layout).name if layout is not None else None
    conv_arg = _conventions.get(convention).name if convention is not None else None
    nf_policy, neg_policy = (
        NONFINITE_POLICIES.canonical(nonfinite),
        NEGATIVE_POLICIES.canonical(negative),
    )
    read = {"max_pixels": max_pixels, "part": part, "channels": channels}
    faces_mode = FACE_TOKEN in p or lay_arg == "faces"
    if faces_mode:
        if FACE_TOKEN not in p:
            raise UsageError(f"{p}: layout 'faces' needs a path pattern containing {FACE_TOKEN}")
        if lay_arg not in (None, "faces"):
            raise UsageError(
                f"{p}: a {FACE_TOKEN} pattern is read with layout 'faces', not {lay_arg!r}"
            )
        if proj_arg not in (None, "cubemap"):
            raise UsageError(f"{p}: a {FACE_TOKEN} pattern holds a cube map, not {proj_arg}")
        pixels, attrs, first = _read_faces(p, **read)
        where = first
    else:
        pixels, attrs = read_image(p, **read)
        where = p
    _check_payload(where, attrs, ldr_fallback)
    fmeta = _file_meta(attrs, where) or _sidecar_meta(p) or {}

    # projection and layout: argument > envmap metadata > OpenEXR attribute > shape
    shape_layout, by_shape = None, False
    if faces_mode:
        proj_name = "cubemap"
    elif proj_arg is not None:
        proj_name = proj_arg
    elif "projection" in fmeta:
        proj_name = _named(projections.get, fmeta["projection"], where)
    elif str(attrs.get("textureformat")) in _TEXTURE_FORMATS:
        proj_name = _TEXTURE_FORMATS[str(attrs["textureformat"])]
    else:
        proj_name, shape_layout = _infer_from_shape(p, pixels.shape[:2])
        by_shape = True
    proj = projections.get(proj_name)

    # convention: argument > envmap metadata > file attributes
    conv_name = conv_arg or (
        _named(_conventions.get, fmeta["convention"], where) if "convention" in fmeta else None
    )
    if conv_name is None:
        conv_name = _conventions.detect(attrs)
        if not _conventions.get(conv_name).applies_to(proj.name):
            conv_name = "envmap"
    if (proj.image_ndim == 3 and conv_arg is None and fmeta.get("convention") == "envmap"
            and "cube_view" not in fmeta):  # fmt: skip
        # written by envmap before cube views existed (issue 16): its layout images hold
        # the faces literally, which is the gl convention now
        conv_name = "gl"
    conv = _conventions.get(conv_name).for_file(attrs)
    conv.rule(proj.name)  # UsageError if the convention does not cover this projection
    if proj.name == "latlong" and conv_arg is None and str(attrs.get("oiio:updirection")) == "z":
        raise InputFileError(
            f"{p}: a z-up lat-long (oiio:updirection=z) is not supported; pass convention= "
            "to read its pixels as they are"
        )

    if proj.image_ndim == 3:  # a cube map: its faces come in a layout
        lay = (
            "faces"
            if faces_mode
            else lay_arg
            or fmeta.get("layout")
            or conv.cube_layout()
            or shape_layout
            or _layouts.detect_layout(pixels.shape)
        )
        if lay is None:
            h, w = pixels.shape[:2]
            raise InputFileError(
                f"{p}: a {w}x{h} image is not a cube layout (hcross 4:3, vcross 3:4, "
                f"hstrip 6:1, vstrip 1:6); pass layout="
            )
        try:
            data = _layouts.image_to_faces(pixels, lay, view=conv.cube_view)
        except UsageError as e:
            raise InputFileError(f"{p}: {e}") from None
    else:
        if lay_arg is not None:
            raise UsageError(f"layout applies to cube maps, not to {proj.name}")
        lay = None
        data = pixels
        try:
            proj.check_shape(pixels.shape[:2])
        except UsageError as e:
            raise InputFileError(f"{p}: not a {proj.name} image: {e}") from None
    warn_if_unlike(where, pixels, proj.name, lay, by_shape)

    meta: dict[str, Any] = {"colorspace": fmeta.get("colorspace", "lin_rec709")}
    for k in ("chromaticities", "world_from_probe", "scale", "provenance"):
        if k in fmeta:
            meta[k] = fmeta[k]
    if "chromaticities" not in meta and "chromaticities" in attrs:  # OpenEXR's attribute
        meta["chromaticities"] = _decode_meta({"chromaticities": attrs["chromaticities"]}, where)[
            "chromaticities"
        ]
    if "chromaticities" in meta and "colorspace" not in fmeta:
        # the file's chromaticities name the space (a registered one, else 'custom'), not
        # OIIO's default guess: a Blender EXR with a D50 white is not lin_rec709.  The
        # values are carried as stored; colour_space_of / convert_colour_space use them
        meta["colorspace"] = colour_space_from_chromaticities(meta["chromaticities"]).name
    if isinstance(data, np.ndarray) and data.dtype == np.float32 and data.flags.c_contiguous:
        data.setflags(write=False)  # read here, held by no one else: the EnvMap shares it
    raw = EnvMap(data, proj, meta)
    # NaN/Inf are reported at the file's positions, and repaired before a resampling
    # convention could spread them (after an exact one, where the wrap rule applies)
    if nf_policy == "error" or not conv.exact(proj.name, raw.shape):
        raw = check_values(raw, nonfinite=nf_policy, where=where)
    em = conv.to_internal(raw)
    extra = {"source": p, "convention": conv.name}
    if "_envmap_file_dtype" in attrs:
        extra["file_dtype"] = str(attrs["_envmap_file_dtype"])
    if lay is not None:
        extra["layout"] = lay
    em = em.with_meta(**extra)
    return check_values(em, nonfinite=nf_policy, negative=neg_policy, where=where)


def save(
    em: EnvMap,
    path: str | os.PathLike,
    *,
    layout: str | None = None,
    convention: str | None = None,
    force: bool = False,
    dtype: str | None = None,
    compression: str | None = None,
    mipmap: bool = False,
    input_paths: Iterable[str | os.PathLike] = (),
) -> list[str]:
    """Write an environment map, atomically.

    Parameters
    ----------
    em : EnvMap
    path : str or path-like
        Output; the extension picks the format.  A path containing ``{face}`` writes
        six files (``layout='faces'``).
    layout : str, optional
        Cube layout (default: the convention's, else ``faces`` for a ``{face}`` path,
        else ``hstrip``: exactly the ``6N × N`` image of the faces, texel centres).
    convention : str, optional
        Convention of the written file (default ``envmap``).
    force : bool
        Overwrite existing outputs.
    dtype : {'float', 'half', 'uint32', 'uint8', 'uint16'}, optional
        Stored sample type (default per format: EXR/TIFF float, PNG uint8).
    compression : str, optional
        EXR or TIFF compression (:func:`envmap.hdr.formats.write_image` lists them).
    mipmap : bool
        EXR only: write a tiled, MIP-mapped file (OIIO ``make_texture``, box filter), as
        texture systems prefer; level 0 is the map itself.
    input_paths : iterable of paths
        Inputs that must never be overwritten.

    Returns
    -------
    list of str
        The files written (images, then the sidecar if any).

    Raises
    ------
    UsageError
        Unknown extension/name, a layout for a non-cube map, a layout the convention
        does not allow, a sample type or channel count the format cannot store.
    OutputFileError
        An output exists (without ``force``), is an input, or cannot be written.
    """
    if not isinstance(em, EnvMap):
        raise UsageError(f"save needs an EnvMap, got {type(em).__name__}")
    p = os.fspath(path)
    fmt = format_for_path(p)
    st = fmt.sample_type(dtype)
    comp = fmt.compression(compression)
    if mipmap and fmt.name != "exr":
        raise UsageError(f"{p}: mipmap=True writes tiled, MIP-mapped EXR files, not {fmt.name}")
    conv = _conventions.get(convention if convention is not None else "envmap")
    lay = _layouts.get(layout).name if layout is not None else None
    proj = em.projection.name
    faces_path = FACE_TOKEN in p
    multi_face = em.projection.image_ndim == 3  # a cube map: written in a layout
    if multi_face:
        need = conv.cube_layout()
        if lay is None:
            lay = "faces" if faces_path else need or "hstrip"
        if need is not None and lay not in (need, "faces"):
            raise UsageError(f"convention {conv.name!r} writes cube maps as {need}, not {lay}")
        if faces_path != (lay == "faces"):
            raise UsageError(f"{p}: layout 'faces' and a path containing {FACE_TOKEN} go together")
    elif lay is not None:
        raise UsageError(f"layout applies to cube maps, not to {proj}")
    elif faces_path:
        raise UsageError(f"{p}: {FACE_TOKEN} patterns are for cube maps, not {proj}")

    file_em = conv.from_internal(em)
    attrs = {**conv.attributes(proj), **comp}
    if proj == "latlong":
        attrs["oiio:updirection"] = "y"
    for k in fmt.native_meta:  # e.g. OpenEXR's own chromaticities attribute
        if em.meta.get(k) is not None:
            attrs[k] = em.meta[k]
    meta = _meta_to_store(em, lay, conv.name, conv.cube_view)
    if lay == "faces":
        stack = _layouts.faces_to_image(file_em.pixels, "faces", view=conv.cube_view)
        images = [
            (p.replace(FACE_TOKEN, n), stack[f], {**meta, "face": n})
            for f, n in enumerate(_layouts.FACE_FILE_NAMES)
        ]
    elif multi_face:
        images = [(p, _layouts.faces_to_image(file_em.pixels, lay, view=conv.cube_view), meta)]
    else:
        images = [(p, file_em.pixels, meta)]

    inputs = [os.fspath(x) for x in input_paths]
    jobs: list[tuple[str, Callable[[str], None]]] = []
    for out_path, px, md in images:
        stored = _stored(px, fmt, st, out_path)
        file_attrs = fmt.carrier.embed(attrs, md)
        _check_target(out_path, force, inputs)
        job = _writer_job(fmt, stored, file_attrs, st)
        if mipmap:
            env = file_attrs.get("textureformat") == "LatLong Environment"
            job = mipmapped_job(job, env, comp.get("compression"))
        jobs.append((out_path, job))
    text = fmt.carrier.sidecar(meta)
    if text is not None:
        side = _sidecar_path(p)
        _check_target(side, True, inputs, what="sidecar")
        jobs.append((side, _text_job(text)))
    _write_atomically(jobs)
    return [j[0] for j in jobs]


__all__ = [
    "DEFAULT_MAX_PIXELS",
    "FACE_TOKEN",
    "FORMATS",
    "META_PREFIX",
    "PERSISTED_META",
    "SAMPLE_TYPES",
    "SIDECAR_SUFFIX",
    "ImageFormat",
    "SampleType",
    "format_for_path",
    "load",
    "read_image",
    "save",
    "write_image",
]
