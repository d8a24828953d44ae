"""Codecs: the functions that read and write one image file.

* OpenImageIO reads every format but PFM, and writes TIFF, Radiance HDR, PNG and JPEG.
* EXR is written with the OpenEXR package so that every attribute, ``oiio:updirection``
  included, reaches the file; EXR specifics (channel selection, parts, UINT channels,
  compressions, the writer) are in :mod:`envmap.hdr.exr`.
* PFM has a small exact codec of its own because OIIO 3.2's PFM reader does not flip
  rows.
* 8/16-bit formats are sRGB: decoded to linear on read, encoded, clipped and quantised on
  write; an alpha channel (2 or 4 channels) is kept linear and stored as given (never
  premultiplied or divided).

A reader is ``reader(path, max_pixels) -> (pixels, attrs)``; a writer is
``writer(path, stored_pixels, attrs, sample_type)`` and writes one file at ``path``, which
already exists and is empty (:mod:`envmap.hdr.atomic` gives it a temporary path).  The
formats that use them are in :mod:`envmap.hdr.formats`.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputFileError
from .atomic import _one_line
from .exr import _WRITTEN_NAMES, _find_part, _read_channels, select_channels
from .limits import _check_size

if TYPE_CHECKING:
    from .formats import SampleType


def _oiio():
    import OpenImageIO as oiio  # leaf dependency

    return oiio


# -------------------------------------------------------------------------------------
# sRGB for integer formats
# -------------------------------------------------------------------------------------
def _alpha_index(c: int) -> int | None:
    return {2: 1, 4: 3}.get(c)


def _encode_ldr(px: NDArray, st: SampleType) -> NDArray:
    """Linear float → sRGB-encoded, clipped, quantised integers (alpha stays linear)."""
    from ..metrics import srgb_encode

    x = np.nan_to_num(np.asarray(px, dtype=np.float64), nan=0.0, posinf=1.0, neginf=0.0)
    x = np.clip(x, 0.0, 1.0)
    a = _alpha_index(x.shape[-1])
    colour = [i for i in range(x.shape[-1]) if i != a]
    x[..., colour] = srgb_encode(x[..., colour])
    return np.round(np.clip(x, 0.0, 1.0) * st.max_code).astype(st.numpy)


def _decode_ldr(px: NDArray[np.float32], alpha: int | None) -> NDArray[np.float32]:
    from ..metrics import srgb_decode

    out = np.asarray(px, dtype=np.float64)
    colour = [i for i in range(out.shape[-1]) if i != alpha]
    out[..., colour] = srgb_decode(out[..., colour])
    return out.astype(np.float32)


# -------------------------------------------------------------------------------------
# Readers
# -------------------------------------------------------------------------------------
def _read_oiio(
    path: str, max_pixels: int, part: int | str | None = None, channels: Any = None
) -> tuple[NDArray[np.float32], dict[str, Any]]:
    """Any format OIIO reads: part (EXR multi-part / subimage) ``part``, MIP level 0,
    the channels :func:`select_channels` picks."""
    oiio = _oiio()
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)  # channels as stored, no premultiplying
    inp = oiio.ImageInput.open(path, config)
    if inp is None:
        raise InputFileError(f"{path}: cannot read: {_one_line(oiio.geterror())}")
    try:
        k = _find_part(inp, path, part)
        if not inp.seek_subimage(k, 0):
            raise InputFileError(f"{path}: cannot read part {k}: {_one_line(inp.geterror())}")
        spec = inp.spec()
        w, h = spec.width, spec.height
        _check_size(path, w, h * max(spec.depth, 1), max_pixels)
        if spec.depth > 1:
            raise InputFileError(f"{path}: volume images (depth {spec.depth}) are not supported")
        if spec.deep:
            raise InputFileError(f"{path}: deep images are not supported")
        names = list(spec.channelnames)
        idx = select_channels(names, channels, path)
        if channels is None and inp.format_name() == "jpeg" and len(idx) == 4:
            idx = idx[:3]  # OIIO decodes an Ultra HDR JPEG to RGBA with a constant alpha
        data = _read_channels(inp, k, spec, idx)
        err = inp.geterror()
        if data is None or err:
            raise InputFileError(f"{path}: cannot read pixels: {_one_line(err)}")
        attrs = {a.name: a.value for a in spec.extra_attribs}
        attrs["_envmap_file_dtype"] = str(spec.format)  # as stored: half, float, uint8 …
        attrs["_envmap_channels"] = tuple(names[i] for i in idx)
        integer = spec.format.basetype not in (
            oiio.BASETYPE.FLOAT,
            oiio.BASETYPE.HALF,
            oiio.BASETYPE.DOUBLE,
        )
        srgb = integer and inp.format_name() != "openexr"  # EXR integers are plain numbers
        if integer and inp.format_name() == "jpeg":
            from .gainmap import announced_hdr_payload

            lost = announced_hdr_payload(path)  # announced, yet only the 8-bit base decoded
            if lost is not None:
                attrs["_envmap_payload_lost"] = lost
        alpha = idx.index(spec.alpha_channel) if spec.alpha_channel in idx else None
    finally:
        inp.close()
    cs = str(attrs.get("oiio:ColorSpace", "")).lower()
    if srgb and not (cs.startswith("lin") or "linear" in cs):
        data = _decode_ldr(data, alpha)
    return data, attrs


def _read_jpeg(
    path: str, max_pixels: int, part: int | str | None = None, channels: Any = None
) -> tuple[NDArray[np.float32], dict[str, Any]]:
    """JPEG: an Ultra HDR file decodes to its full-range HDR rendition
    (:mod:`envmap.hdr.ultrahdr`: the gain map at weight 1, not a display's boost), any
    other JPEG through OIIO (8-bit sRGB → linear)."""
    from .ultrahdr import read_ultrahdr

    if part not in (None, 0, "0"):
        raise InputFileError(f"{path}: a JPEG file has one part, no part {part!r}")
    got = read_ultrahdr(path, max_pixels)
    if got is None:
        return _read_oiio(path, max_pixels, part, channels)
    px, attrs = got
    names = list(attrs["_envmap_channels"])
    idx = select_channels(names, channels, path)
    attrs["_envmap_channels"] = tuple(names[i] for i in idx)
    return np.ascontiguousarray(px[..., idx]), attrs


def _read_pfm(
    path: str, max_pixels: int, part: int | str | None = None, channels: Any = None
) -> tuple[NDArray[np.float32], dict[str, Any]]:
    """Portable float map: ``PF`` (3 channels) / ``Pf`` (1), rows bottom → top, the sign
    of the scale gives the byte order (negative: little-endian)."""
    if part not in (None, 0, "0"):
        raise InputFileError(f"{path}: a PFM file has one part, no part {part!r}")
    with open(path, "rb") as f:
        head = f.read(512)
        tokens, pos = [], 0
        while len(tokens) < 4:
            while pos < len(head) and head[pos : pos + 1].isspace():
                pos += 1
            start = pos
            while pos < len(head) and not head[pos : pos + 1].isspace():
                pos += 1
            if start == pos:
                raise InputFileError(f"{path}: not a PFM file (incomplete header)")
            tokens.append(head[start:pos])
        magic = tokens[0]
        if magic not in (b"PF", b"Pf"):
            raise InputFileError(f"{path}: not a PFM file (magic {magic[:8]!r})")
        try:
            w, h, scale = int(tokens[1]), int(tokens[2]), float(tokens[3])
        except ValueError:
            raise InputFileError(f"{path}: not a PFM file (bad header)") from None
        if w < 1 or h < 1 or scale == 0.0 or not np.isfinite(scale):
            raise InputFileError(f"{path}: not a PFM file (size {w}x{h}, scale {scale})")
        _check_size(path, w, h, max_pixels)
        c = 3 if magic == b"PF" else 1
        f.seek(pos + 1)  # exactly one whitespace character ends the header
        need = w * h * c * 4
        # read straight into the pixel array and flip the rows in place: one copy of
        # the image in memory (bytes + flipped copy were 2, issue 18's scale rows)
        px = np.empty((h, w, c), dtype=np.float32)
        got = f.readinto(memoryview(px.reshape(-1)).cast("B"))
    if got < need:
        raise InputFileError(f"{path}: truncated PFM: {got} of {need} bytes of pixel data present")
    if (scale < 0) != (sys.byteorder == "little"):
        px.byteswap(inplace=True)
    _flip_rows_inplace(px)
    names = _WRITTEN_NAMES[c]
    idx = select_channels(names, channels, path)
    if list(idx) != list(range(c)):
        px = np.ascontiguousarray(px[..., idx])
    return px, {"_envmap_channels": tuple(names[i] for i in idx)}


#: bytes of the row bands swapped by :func:`_flip_rows_inplace`
_FLIP_BAND_BYTES = 8 << 20


def _flip_rows_inplace(px: NDArray) -> None:
    """Reverse the rows of ``px (h, …)`` in place, a band of rows at a time (PFM rows
    run bottom → top)."""
    h = px.shape[0]
    band = max(1, _FLIP_BAND_BYTES // max(1, px[:1].nbytes))
    for i in range(0, h // 2, band):
        k = min(band, h // 2 - i)
        top = px[i : i + k].copy()
        px[i : i + k] = px[h - i - k : h - i][::-1]
        px[h - i - k : h - i] = top[::-1]


# -------------------------------------------------------------------------------------
# Writers (each writes one file at ``path``, which already exists and is empty)
# -------------------------------------------------------------------------------------
def _oiio_attribute(spec: Any, name: str, value: Any) -> None:
    oiio = _oiio()
    if isinstance(value, (tuple, list, np.ndarray)):
        vals = tuple(float(x) for x in np.asarray(value).ravel())
        spec.attribute(name, oiio.TypeDesc(f"float[{len(vals)}]"), vals)
    elif isinstance(value, (bool, np.bool_, int, np.integer)):
        spec.attribute(name, int(value))
    elif isinstance(value, (float, np.floating)):
        spec.attribute(name, float(value))
    else:
        spec.attribute(name, str(value))


def _write_oiio(path: str, px: NDArray, attrs: dict[str, Any], st: SampleType) -> None:
    oiio = _oiio()
    h, w, c = px.shape
    spec = oiio.ImageSpec(w, h, c, oiio.TypeDesc(st.oiio))
    spec.attribute("oiio:UnassociatedAlpha", 1)  # store the channels as given
    for k, v in attrs.items():
        _oiio_attribute(spec, k, v)
    out = oiio.ImageOutput.create(path)
    if out is None:
        raise RuntimeError(_one_line(oiio.geterror()))
    verify = out.format_name() in _VERIFIED_FORMATS
    try:
        ok = out.open(path, spec) and out.write_image(np.ascontiguousarray(px))
        err = out.geterror()
        ok = out.close() and ok
        err = err or out.geterror()
        if not ok:
            raise RuntimeError(_one_line(err or oiio.geterror() or "OpenImageIO write failed"))
    finally:
        del out  # OIIO flushes some files only when the output object is destroyed
    if verify:
        _verify_written(path, w, h)


#: formats whose OIIO writers may report success for a file cut short by a failed
#: write (OIIO 3.x's PNG writer ignores write errors): read back after writing
_VERIFIED_FORMATS = ("png", "jpeg")


def _verify_written(path: str, w: int, h: int) -> None:
    """Decode the file just written; a truncated or unreadable one raises OSError."""
    import errno

    oiio = _oiio()
    inp = oiio.ImageInput.open(path)
    if inp is None:
        oiio.geterror()
        raise OSError(errno.EIO, "the written file cannot be read back (incomplete write)")
    try:
        spec = inp.spec()
        data = inp.read_image(0, 0, 0, spec.nchannels, "uint8")
        bad = data is None or inp.geterror() or (spec.width, spec.height) != (w, h)
    finally:
        inp.close()
    if bad:
        raise OSError(errno.EIO, "the written file is incomplete (a write failed)")


def _write_jpeg(path: str, px: NDArray, attrs: dict[str, Any], st: SampleType) -> None:
    """JPEG: 8-bit sRGB, or for ``half`` samples an Ultra HDR (gain-map) JPEG, which
    OIIO writes with libultrahdr from linear Rec.709 RGB."""
    if st.name == "half":
        if px.shape[-1] != 3:
            raise ValueError(f"an Ultra HDR JPEG holds 3 channels, the image has {px.shape[-1]}")
        attrs = {**attrs, "jpeg:ultrahdr": 1, "oiio:ColorSpace": "lin_rec709_scene"}
        attrs.pop("compression", None)  # libultrahdr picks its own quality
        attrs.pop("jpeg:subsampling", None)
    _write_oiio(path, px, attrs, st)


def _write_pfm(path: str, px: NDArray, attrs: dict[str, Any], st: SampleType) -> None:
    h, w, c = px.shape
    head = f"{'PF' if c == 3 else 'Pf'}\n{w} {h}\n-1.0\n".encode("ascii")
    with open(path, "wb") as f:
        f.write(head)
        f.write(np.ascontiguousarray(px[::-1], dtype="<f4").tobytes())
