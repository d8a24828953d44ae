"""OpenEXR specifics and multi-channel files: channel selection, parts, UINT channels,
and the EXR writer (through the OpenEXR package, so that every attribute reaches the
file; ``textureformat`` becomes OpenEXR's typed ``envmap`` attribute).  Multi-part
files are written by :mod:`envmap.hdr.multipart`.

:func:`select_channels` is used for every format (PFM names its channels ``Y`` or
``R G B``); the OIIO reader in :mod:`envmap.hdr.codecs` uses :func:`_find_part` and
:func:`_read_channels`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputFileError

if TYPE_CHECKING:
    from .formats import SampleType


def _oiio():
    import OpenImageIO as oiio  # leaf dependency

    return oiio


#: channel names envmap's EXR writer uses for 1–4 channels (more: R G B A c04 c05 …)
_WRITTEN_NAMES = {1: ("Y",), 2: ("Y", "A"), 3: ("R", "G", "B"), 4: ("R", "G", "B", "A")}


def _written_names(c: int) -> tuple[str, ...]:
    if c in _WRITTEN_NAMES:
        return _WRITTEN_NAMES[c]
    return ("R", "G", "B", "A") + tuple(f"c{i:02d}" for i in range(4, c))


def _layer_rgba(names: list[str], layer: str) -> list[int] | None:
    """Indices of ``layer`` R, G, B (and A if present), or Y (and A): ``None`` if absent."""
    pre = f"{layer}." if layer else ""
    for colour in (("R", "G", "B"), ("Y",)):
        want = [pre + c for c in colour]
        if all(w in names for w in want):
            if pre + "A" in names:
                want.append(pre + "A")
            return [names.index(w) for w in want]
    return None


def select_channels(names: list[str] | tuple[str, ...], channels: Any, path: str) -> list[int]:
    """Which channels of a file to read (indices into ``names``).

    ``channels=None`` chooses: all channels of a file whose names are exactly the ones
    envmap writes; else ``R, G, B`` (+ ``A``); else the one layer ``L`` that has
    ``L.R, L.G, L.B`` (+ ``L.A``); else ``Y`` (+ ``A``); else all channels of a file
    with at most 4 channels and no layers.  ``channels`` may name a layer (``"diffuse"``)
    or list channel names (``"R,G,B"``, ``"diffuse.R,diffuse.G,diffuse.B"`` or a
    sequence).

    Raises
    ------
    InputFileError
        A named channel or layer is not in the file, or no choice is unambiguous (the
        message lists the channels).
    """
    names = list(names)
    listed = ", ".join(names)
    if channels is not None:
        req = (
            [c.strip() for c in channels.split(",")]
            if isinstance(channels, str)
            else [str(c) for c in channels]
        )
        req = [c for c in req if c]
        if len(req) == 1 and req[0] not in names:  # a layer name
            idx = _layer_rgba(names, req[0].rstrip("."))
            if idx is None:
                raise InputFileError(f"{path}: no channel or layer {req[0]!r} (channels: {listed})")
            return idx
        missing = [c for c in req if c not in names]
        if missing or not req:
            raise InputFileError(
                f"{path}: no channel {', '.join(missing) or '(none named)'} (channels: {listed})"
            )
        return [names.index(c) for c in req]
    if tuple(names) == _written_names(len(names)):
        return list(range(len(names)))
    if all(c in names for c in "RGB"):
        return _layer_rgba(names, "") or []
    layers = sorted({n.rsplit(".", 1)[0] for n in names if "." in n})
    with_rgb = [ly for ly in layers if all(f"{ly}.{c}" in names for c in "RGB")]
    if len(with_rgb) == 1:
        return _layer_rgba(names, with_rgb[0]) or []
    if "Y" in names and not with_rgb:
        return _layer_rgba(names, "") or []
    if len(names) <= 4 and not layers:
        return list(range(len(names)))
    raise InputFileError(
        f"{path}: cannot choose the colour channels among {listed}; pass channels= "
        "(CLI: --channels) with a layer name or channel names"
    )


def _find_part(inp: Any, path: str, part: int | str | None) -> int:
    """Subimage (EXR part) index of ``part``: an index or a part name (default 0)."""
    n = int(inp.spec().getattribute("oiio:subimages") or 1)
    if part is None:
        return 0
    if isinstance(part, (int, np.integer)) or str(part).isdigit():
        k = int(part)
        if not 0 <= k < n:
            raise InputFileError(f"{path}: has {n} part(s), no part {k}")
        return k
    found = []
    for k in range(n):
        if not inp.seek_subimage(k, 0):
            break
        name = inp.spec().getattribute("oiio:subimagename") or inp.spec().getattribute("name")
        found.append(str(name))
        if name == part:
            return k
    raise InputFileError(f"{path}: no part named {part!r} (parts: {', '.join(found)})")


#: images above this many bytes (float32) are read in bands of scanlines
_BAND_READ_BYTES = 64 * 2**20


def _read_channels(inp: Any, k: int, spec: Any, idx: list[int]) -> NDArray[np.float32]:
    """The channels ``idx`` of subimage ``k``, level 0, as float32 ``(H, W, len(idx))``;
    unsigned-integer channels (EXR UINT) keep their integer values."""
    oiio = _oiio()
    fmts = list(spec.channelformats) or [spec.format] * spec.nchannels
    exr = inp.format_name() == "openexr"  # elsewhere integers are normalised codes
    is_uint = [exr and f.basetype == oiio.BASETYPE.UINT for f in fmts]
    lo, hi = min(idx), max(idx) + 1
    h, w = spec.height, spec.width
    if not any(is_uint[lo:hi]):
        if spec.tile_width == 0 and h * w * (hi - lo) * 4 > _BAND_READ_BYTES:
            # large scanline images in bands: OIIO's whole-image read holds its own copy
            # of the pixels while it fills the array (2× the image at the peak)
            a = np.empty((h, w, hi - lo), dtype=np.float32)
            band = max(1, _BAND_READ_BYTES // (8 * w * (hi - lo)))
            for y0 in range(0, h, band):
                y1 = min(h, y0 + band)
                data = inp.read_scanlines(k, 0, spec.y + y0, spec.y + y1, spec.z, lo, hi, "float")
                if data is None:
                    return None
                a[y0:y1] = np.asarray(data, dtype=np.float32).reshape(y1 - y0, w, hi - lo)
        else:
            data = inp.read_image(k, 0, lo, hi, "float")
            if data is None:
                return None
            a = np.asarray(data, dtype=np.float32).reshape(h, w, hi - lo)
        if list(idx) == list(range(lo, hi)):  # the usual RGB(A) run: no gather copy
            return np.ascontiguousarray(a)
        return np.ascontiguousarray(a[..., [i - lo for i in idx]])
    out = np.empty((h, w, len(idx)), dtype=np.float32)
    for j, i in enumerate(idx):  # one channel at a time, each in its own type
        data = inp.read_image(k, 0, i, i + 1, "uint" if is_uint[i] else "float")
        if data is None:
            return None
        out[..., j] = np.asarray(data).reshape(h, w).astype(np.float32)
    return out


def _exr_channels(px: NDArray) -> dict[str, NDArray]:
    c = px.shape[-1]
    named = {1: "Y", 2: "YA", 3: "RGB", 4: "RGBA"}.get(c)
    if named is not None:
        return {name: np.ascontiguousarray(px[..., i]) for i, name in enumerate(named)}
    names = ["R", "G", "B", "A"] + [f"c{i:02d}" for i in range(4, c)]
    return {name: np.ascontiguousarray(px[..., i]) for i, name in enumerate(names)}


#: OpenEXR header keys the writer owns (never taken from attributes)
_EXR_OWN = {
    "channels",
    "compression",
    "dataWindow",
    "displayWindow",
    "lineOrder",
    "type",
    "pixelAspectRatio",
    "screenWindowCenter",
    "screenWindowWidth",
    "tiles",
}


#: OpenEXR compressions by name (``none``: uncompressed); lossy: pxr24 (float → 24 bit),
#: b44, b44a (half channels only), dwaa, dwab, lj2k
EXR_COMPRESSIONS = (
    "zip",
    "none",
    "rle",
    "zips",
    "piz",
    "pxr24",
    "b44",
    "b44a",
    "dwaa",
    "dwab",
    "zstd",
    "htj2k256",
    "htj2k32",
    "lj2k",
)


def _exr_compression(name: str) -> Any:
    import OpenEXR

    const = getattr(OpenEXR, f"{'NO' if name == 'none' else name.upper()}_COMPRESSION", None)
    if const is None:
        raise ValueError(f"this OpenEXR has no {name} compression")
    return const


def _exr_header(attrs: Mapping[str, Any]) -> dict[str, Any]:
    """OpenEXR header from OIIO-named attributes: ``compression`` by name (default zip),
    ``textureformat`` → OpenEXR's typed ``envmap`` attribute (as OIIO's own writer does),
    ``chromaticities`` → the standard attribute, the rest by Python type."""
    import OpenEXR

    envmaps = {
        "LatLong Environment": OpenEXR.ENVMAP_LATLONG,
        "CubeFace Environment": OpenEXR.ENVMAP_CUBE,
    }
    comp = str(attrs.get("compression", "zip")).lower()
    header: dict[str, Any] = {"compression": _exr_compression(comp), "type": OpenEXR.scanlineimage}
    for k, v in attrs.items():
        if k in _EXR_OWN:
            continue
        if k == "textureformat":
            if v in envmaps:
                header["envmap"] = envmaps[v]
        elif k == "chromaticities":
            header[k] = tuple(float(x) for x in np.asarray(v, dtype=np.float64).ravel())
        elif isinstance(v, (tuple, list, np.ndarray)):
            header[k] = np.asarray(v, dtype=np.float32).ravel()
        elif isinstance(v, (bool, np.bool_, int, np.integer)):
            header[k] = int(v)
        elif isinstance(v, (float, np.floating)):
            header[k] = float(v)
        else:
            header[k] = str(v)
    return header


def _write_exr(path: str, px: NDArray, attrs: dict[str, Any], st: SampleType) -> None:
    """OpenEXR through the OpenEXR package (scanlines, :func:`_exr_header`)."""
    import OpenEXR

    exr_threads()
    with OpenEXR.File(_exr_header(attrs), _exr_channels(px)) as f:
        f.write(path)


def exr_threads() -> None:
    """Let OpenEXR compress a file's line blocks on envmap's thread count
    (:func:`envmap.threads.threads`, at most 8; OpenEXR's default is none).  The blocks
    are compressed independently: the file's bytes are the same for any count
    (tests/test_exr_threads.py); a 6×256² ZIP cube is written 1.5× faster on 2 threads."""
    import OpenEXR

    from ..threads import threads

    n = min(8, threads())
    if n > 1 and OpenEXR.global_thread_count() != n:
        OpenEXR.set_global_thread_count(n)
    elif n <= 1 and OpenEXR.global_thread_count() != 0:
        OpenEXR.set_global_thread_count(0)


def mipmapped_job(plain: Any, latlong_environment: bool, compression: str | None) -> Any:
    """A writer job ``job(tmp)`` that writes a tiled, MIP-mapped EXR at ``tmp``.

    ``plain(path)`` writes the ordinary (scanline) file with every attribute; OIIO's
    ``make_texture`` (``maketx``) turns it into tiles and MIP levels, keeping the
    attributes: ``MakeTxEnvLatl`` for an OpenEXR lat-long environment (it keeps the
    ``envmap`` attribute and the sample border), ``MakeTxTexture`` otherwise (OpenEXR
    then calls the file a "Plain Texture").  The intermediate file is removed.
    """
    import contextlib

    from .atomic import _temp_path, size_bounded

    def job(tmp: str) -> None:
        oiio = _oiio()
        inter = _temp_path(tmp)
        try:
            plain(inter)
            cfg = oiio.ImageSpec()
            cfg.attribute("maketx:filtername", "box")
            cfg.attribute("compression", compression or "zip")
            mode = oiio.MakeTxEnvLatl if latlong_environment else oiio.MakeTxTexture
            if not oiio.ImageBufAlgo.make_texture(mode, inter, tmp, cfg):
                raise RuntimeError(f"make_texture failed: {oiio.geterror()}")
        finally:
            with contextlib.suppress(OSError):
                os.unlink(inter)

    plain_bound = getattr(plain, "size_bound", None)
    if plain_bound is None:
        return job
    # the scanline intermediate and the tiled file (levels: at most 4/3 of level 0,
    # tile headers and offsets) exist together
    return size_bounded(job, int(plain_bound * (1 + 1.5)))


__all__ = ["EXR_COMPRESSIONS", "mipmapped_job", "select_channels"]
