"""Reading and writing images and environment maps.

Two levels:

* :func:`read_image` / :func:`write_image` — pixels ``(H, W, C)`` float32 and file
  attributes, through OpenImageIO (EXR is written with the OpenEXR package so that every
  attribute, ``oiio:updirection`` included, reaches the file; PFM has a small exact codec
  of its own because OIIO 3.2's PFM reader does not flip rows).  8/16-bit formats are
  sRGB: decoded to linear on read, encoded, clipped and quantised on write; an alpha
  channel (2 or 4 channels) is kept linear and stored as given (never premultiplied or
  divided).
* :func:`load` / :func:`save` — :class:`~envmap.EnvMap` values: projection inference,
  cube layouts (:mod:`envmap.layouts`), conventions of other tools
  (:mod:`envmap.conventions`) and envmap's metadata.

Formats (by extension):

========  ==================  ========================  ==========================
format    extensions          sample types (default)    envmap metadata stored in
========  ==================  ========================  ==========================
exr       .exr                float, half (float)       ``envmap:*`` attributes
tiff      .tif .tiff          float, half (float)       ``ImageDescription`` (JSON)
hdr       .hdr .rgbe          RGBE (3 channels)         sidecar ``OUT.envmap.json``
pfm       .pfm                float (1 or 3 channels)   sidecar
png       .png                uint8, uint16 (uint8)     sidecar
jpeg      .jpg .jpeg          uint8 (1 or 3 channels)   sidecar
========  ==================  ========================  ==========================

Metadata written: ``envmap:projection``, ``envmap:layout`` (cube maps),
``envmap:convention``, ``envmap:colorspace``, ``envmap:world_from_probe`` (9 floats, row
major), ``envmap:scale``, ``envmap:provenance`` (JSON list), and ``oiio:updirection = y``
on lat-long files (CONVENTIONS §1.3).  Conventions add their own attributes (``openexr``:
the OpenEXR ``envmap`` attribute, which OIIO calls ``textureformat``).

Cube maps are written as one image in a layout (default ``hstrip``), or as six files with
``layout='faces'``: the path is then a pattern containing ``{face}``, replaced by ``px``,
``nx``, ``py``, ``ny``, ``pz``, ``nz`` (e.g. ``sky_{face}.exr``); a sidecar of such a
set is ``PATTERN.envmap.json`` with ``{face}`` replaced by ``faces``.

Every write is atomic (a temporary file beside the output, then ``os.replace``); nothing
is left behind when it fails.  Inputs are never overwritten, existing outputs only with
``force=True``.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import conventions as _conventions
from .. import layouts as _layouts
from .. import projections
from ..envmap import EnvMap
from ..errors import EnvmapError, InputFileError, OutputFileError, UsageError
from ..registry import Registry

#: images whose header declares more pixels are refused before any pixel is read
DEFAULT_MAX_PIXELS = 2**28
SIDECAR_SUFFIX = ".envmap.json"
META_PREFIX = "envmap:"
FACE_TOKEN = "{face}"
#: metadata keys stored in files (EnvMap.meta keys, see envmap.envmap.KNOWN_META)
PERSISTED_META = (
    "projection",
    "layout",
    "convention",
    "colorspace",
    "world_from_probe",
    "scale",
    "provenance",
)


def _one_line(msg: object) -> str:
    return " ".join(str(msg).split()) or "unknown error"


def _oiio():
    import OpenImageIO as oiio  # leaf dependency

    return oiio


# -------------------------------------------------------------------------------------
# Sample types and formats (data)
# -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SampleType:
    """A stored sample type: numpy dtype, OIIO type name, integer (sRGB) or float."""

    name: str
    numpy: str
    oiio: str
    integer: bool

    @property
    def max_code(self) -> int:
        return int(np.iinfo(self.numpy).max) if self.integer else 1


SAMPLE_TYPES: Registry[SampleType] = Registry("sample type")
SAMPLE_TYPES.add("float", SampleType("float", "float32", "float", False), "float32", "f32")
SAMPLE_TYPES.add("half", SampleType("half", "float16", "half", False), "float16", "f16")
SAMPLE_TYPES.add("uint8", SampleType("uint8", "uint8", "uint8", True), "8", "u8", "byte")
SAMPLE_TYPES.add("uint16", SampleType("uint16", "uint16", "uint16", True), "16", "u16")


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
            elif k == "world_from_probe":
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
            if k == "world_from_probe"
            else list(v)
            if k == "provenance"
            else v
        )
        for k, v in meta.items()
    }
    return json.dumps({"envmap": m}, indent=indent, ensure_ascii=False)


Reader = Callable[[str, int], tuple[NDArray[np.float32], dict[str, Any]]]
Writer = Callable[[str, NDArray, dict[str, Any], SampleType], None]


@dataclass(frozen=True)
class ImageFormat:
    """A file format: extensions, sample types, channel counts, metadata carrier and
    the functions that read and write it."""

    name: str
    description: str
    extensions: tuple[str, ...]
    sample_types: tuple[str, ...]
    carrier: MetaCarrier
    reader: Reader
    writer: Writer
    channels: tuple[int, ...] | None = None  # None: any count
    write_attributes: tuple[tuple[str, Any], ...] = ()  # format settings (compression …)

    def sample_type(self, dtype: str | None) -> SampleType:
        """The sample type for a ``dtype`` option (``None``: the format's default)."""
        st = SAMPLE_TYPES.get(dtype if dtype is not None else self.sample_types[0])
        if st.name not in self.sample_types:
            raise UsageError(
                f"{self.name} files store {' or '.join(self.sample_types)} samples, not {st.name}"
            )
        return st

    def check_channels(self, c: int, path: str) -> None:
        if self.channels is not None and c not in self.channels:
            want = " or ".join(str(x) for x in self.channels)
            raise UsageError(f"{path}: {self.name} files hold {want} channels, the image has {c}")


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
def _check_size(path: str, w: int, h: int, max_pixels: int) -> None:
    if w * h > max_pixels:
        raise InputFileError(
            f"{path}: a {w}x{h} image has {w * h} pixels, more than max_pixels={max_pixels}"
        )


def _read_oiio(path: str, max_pixels: int) -> tuple[NDArray[np.float32], dict[str, Any]]:
    oiio = _oiio()
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)  # channels as stored, no premultiplying
    inp = oiio.ImageInput.open(path, config)
    if inp is None:
        raise InputFileError(f"{path}: cannot read: {_one_line(oiio.geterror())}")
    try:
        spec = inp.spec()
        w, h, c = spec.width, spec.height, spec.nchannels
        _check_size(path, w, h * max(spec.depth, 1), max_pixels)
        if spec.depth > 1:
            raise InputFileError(f"{path}: volume images (depth {spec.depth}) are not supported")
        data = inp.read_image("float")
        err = inp.geterror()
        if data is None or err:
            raise InputFileError(f"{path}: cannot read pixels: {_one_line(err)}")
        attrs = {a.name: a.value for a in spec.extra_attribs}
        integer = spec.format.basetype not in (
            oiio.BASETYPE.FLOAT,
            oiio.BASETYPE.HALF,
            oiio.BASETYPE.DOUBLE,
        )
        alpha = spec.alpha_channel if spec.alpha_channel >= 0 else None
    finally:
        inp.close()
    px = np.asarray(data, dtype=np.float32).reshape(h, w, c)
    cs = str(attrs.get("oiio:ColorSpace", "")).lower()
    if integer and not (cs.startswith("lin") or "linear" in cs):
        px = _decode_ldr(px, alpha)
    return px, attrs


def _read_pfm(path: str, max_pixels: int) -> tuple[NDArray[np.float32], dict[str, Any]]:
    """Portable float map: ``PF`` (3 channels) / ``Pf`` (1), rows bottom → top, the sign
    of the scale gives the byte order (negative: little-endian)."""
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
        raw = f.read(need)
    if len(raw) < need:
        raise InputFileError(
            f"{path}: truncated PFM: {len(raw)} of {need} bytes of pixel data present"
        )
    px = np.frombuffer(raw, dtype="<f4" if scale < 0 else ">f4").reshape(h, w, c)
    return np.ascontiguousarray(px[::-1], dtype=np.float32), {}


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
    try:
        ok = out.open(path, spec) and out.write_image(np.ascontiguousarray(px))
        err = out.geterror()
        ok = out.close() and ok
        err = err or out.geterror()
        if not ok:
            raise RuntimeError(_one_line(err or oiio.geterror() or "OpenImageIO write failed"))
    finally:
        del out  # OIIO flushes some files only when the output object is destroyed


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


def _write_exr(path: str, px: NDArray, attrs: dict[str, Any], st: SampleType) -> None:
    """OpenEXR through the OpenEXR package (ZIP, scanlines); ``textureformat`` becomes
    OpenEXR's typed ``envmap`` attribute, like OIIO's own EXR writer does."""
    import OpenEXR

    envmaps = {
        "LatLong Environment": OpenEXR.ENVMAP_LATLONG,
        "CubeFace Environment": OpenEXR.ENVMAP_CUBE,
    }
    header: dict[str, Any] = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    for k, v in attrs.items():
        if k in _EXR_OWN:
            continue
        if k == "textureformat":
            if v in envmaps:
                header["envmap"] = envmaps[v]
        elif isinstance(v, (tuple, list, np.ndarray)):
            header[k] = np.asarray(v, dtype=np.float32).ravel()
        elif isinstance(v, (bool, np.bool_, int, np.integer)):
            header[k] = int(v)
        elif isinstance(v, (float, np.floating)):
            header[k] = float(v)
        else:
            header[k] = str(v)
    with OpenEXR.File(header, _exr_channels(px)) as f:
        f.write(path)


def _write_pfm(path: str, px: NDArray, attrs: dict[str, Any], st: SampleType) -> None:
    h, w, c = px.shape
    head = f"{'PF' if c == 3 else 'Pf'}\n{w} {h}\n-1.0\n".encode("ascii")
    with open(path, "wb") as f:
        f.write(head)
        f.write(np.ascontiguousarray(px[::-1], dtype="<f4").tobytes())


FORMATS: Registry[ImageFormat] = Registry("image format")
FORMATS.add(
    "exr",
    ImageFormat(
        "exr", "OpenEXR", (".exr",), ("float", "half"), AttributeCarrier(), _read_oiio, _write_exr
    ),
    "openexr",
)
FORMATS.add(
    "tiff",
    ImageFormat(
        "tiff",
        "TIFF, floating point",
        (".tif", ".tiff"),
        ("float", "half"),
        DescriptionCarrier(),
        _read_oiio,
        _write_oiio,
        None,
        (("compression", "zip"),),
    ),
    "tif",
)
FORMATS.add(
    "hdr",
    ImageFormat(
        "hdr",
        "Radiance RGBE",
        (".hdr", ".rgbe"),
        ("float",),
        SidecarCarrier(),
        _read_oiio,
        _write_oiio,
        (3,),
    ),
    "radiance",
)
FORMATS.add(
    "pfm",
    ImageFormat(
        "pfm",
        "portable float map",
        (".pfm",),
        ("float",),
        SidecarCarrier(),
        _read_pfm,
        _write_pfm,
        (1, 3),
    ),
)
FORMATS.add(
    "png",
    ImageFormat(
        "png",
        "PNG, sRGB",
        (".png",),
        ("uint8", "uint16"),
        SidecarCarrier(),
        _read_oiio,
        _write_oiio,
        (1, 2, 3, 4),
    ),
)
FORMATS.add(
    "jpeg",
    ImageFormat(
        "jpeg",
        "JPEG, sRGB",
        (".jpg", ".jpeg"),
        ("uint8",),
        SidecarCarrier(),
        _read_oiio,
        _write_oiio,
        (1, 3),
        (("compression", "jpeg:98"), ("jpeg:subsampling", "4:4:4")),
    ),
    "jpg",
)


def format_for_path(path: str) -> ImageFormat:
    """The format of a path, from its extension.

    Raises
    ------
    UsageError
        For an extension no format claims (the message lists the valid ones).
    """
    ext = os.path.splitext(os.fspath(path))[1].lower()
    for _, fmt in FORMATS.items():
        if ext in fmt.extensions:
            return fmt
    valid = " ".join(e for _, f in FORMATS.items() for e in f.extensions)
    raise UsageError(f"{path}: unknown image format {ext or '(no extension)'!r} (valid: {valid})")


def _reader_for(path: str) -> Reader:
    ext = os.path.splitext(path)[1].lower()
    for _, fmt in FORMATS.items():
        if ext in fmt.extensions:
            return fmt.reader
    with open(path, "rb") as f:  # unknown extension: PFM by its magic, else let OIIO sniff
        magic = f.read(2)
    return _read_pfm if magic in (b"PF", b"Pf") else _read_oiio


# -------------------------------------------------------------------------------------
# Pixel-level API
# -------------------------------------------------------------------------------------
def _check_readable(path: str) -> None:
    if not os.path.exists(path):
        raise InputFileError(f"{path}: no such file")
    if not os.path.isfile(path):
        raise InputFileError(f"{path}: not a regular file")
    if os.path.getsize(path) == 0:
        raise InputFileError(f"{path}: empty file (0 bytes)")


def read_image(
    path: str | os.PathLike, *, max_pixels: int = DEFAULT_MAX_PIXELS
) -> tuple[NDArray[np.float32], dict[str, Any]]:
    """Read an image as linear float32 pixels and its file attributes.

    Parameters
    ----------
    path : str or path-like
    max_pixels : int
        Refuse (before reading pixels) an image whose header declares more pixels.

    Returns
    -------
    pixels : ndarray, shape (H, W, C), float32
        Linear values; 8/16-bit files are sRGB-decoded (alpha is kept linear).
    attrs : dict
        File attributes as OIIO names them (empty for PFM).

    Raises
    ------
    InputFileError
        A missing, empty, truncated, unreadable or too large file; a one-line message
        naming the file and the reason.
    """
    p = os.fspath(path)
    if int(max_pixels) < 1:
        raise UsageError(f"max_pixels must be ≥ 1, got {max_pixels}")
    _check_readable(p)
    try:
        return _reader_for(p)(p, int(max_pixels))
    except EnvmapError:
        raise
    except (OSError, ValueError, RuntimeError) as e:
        raise InputFileError(f"{p}: cannot read: {_one_line(e)}") from e


def _same_file(a: str, b: str) -> bool:
    try:
        if os.path.exists(a) and os.path.exists(b):
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.realpath(a) == os.path.realpath(b)


def _check_target(path: str, force: bool, inputs: Iterable[str], what: str = "output") -> None:
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        raise OutputFileError(f"{path}: directory {d} does not exist")
    for inp in inputs:
        if _same_file(path, os.fspath(inp)):
            raise OutputFileError(f"{path}: refusing to overwrite the input file {inp}")
    if os.path.isdir(path):
        raise OutputFileError(f"{path}: is a directory")
    if what == "output" and os.path.lexists(path) and not force:
        raise OutputFileError(f"{path} exists; use --force (force=True) to overwrite it")


def _temp_path(path: str) -> str:
    """Create an empty, unique temporary file beside ``path`` with the same extension."""
    d = os.path.dirname(os.path.abspath(path))
    stem, ext = os.path.splitext(os.path.basename(path))
    for _ in range(100):
        tmp = os.path.join(d, f".{stem}.tmp-{secrets.token_hex(4)}{ext}")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise OutputFileError(f"{path}: cannot create a temporary file in {d}")


def _write_atomically(jobs: list[tuple[str, Callable[[str], None]]]) -> None:
    """Run ``write(tmp)`` for every ``(final path, write)``, then move all into place.

    On any failure every temporary file is removed and nothing is replaced.
    """
    temps: list[tuple[str, str]] = []
    final, tmp = (jobs[0][0] if jobs else ""), ""
    try:
        for final, write in jobs:
            tmp = _temp_path(final)
            temps.append((tmp, final))
            write(tmp)
        for tmp, final in temps:
            os.replace(tmp, final)
    except BaseException as e:
        for t, _ in temps:
            with contextlib.suppress(OSError):
                os.unlink(t)
        if isinstance(e, EnvmapError) or not isinstance(e, Exception):
            raise
        reason = _one_line(e).replace(tmp, final) if tmp else _one_line(e)
        raise OutputFileError(f"{final}: cannot write: {reason}") from e


def _as_image(pixels: ArrayLike) -> NDArray:
    a = np.asarray(pixels)
    if a.ndim == 2:
        a = a[..., None]
    if a.ndim != 3 or min(a.shape) < 1:
        raise UsageError(f"image pixels must have shape (H, W, C), got {a.shape}")
    if a.dtype.kind not in "fiub":
        raise UsageError(f"image pixels must be numeric, got dtype {a.dtype}")
    return a


def _stored(px: NDArray, fmt: ImageFormat, st: SampleType, path: str) -> NDArray:
    fmt.check_channels(px.shape[-1], path)
    if st.integer:
        return _encode_ldr(px, st)
    return np.ascontiguousarray(px, dtype=st.numpy)


def write_image(
    path: str | os.PathLike,
    pixels: ArrayLike,
    attrs: Mapping[str, Any] | None = None,
    *,
    dtype: str | None = None,
    force: bool = False,
    input_paths: Iterable[str | os.PathLike] = (),
) -> None:
    """Write linear pixels ``(H, W, C)`` to an image file, atomically.

    Parameters
    ----------
    path : str or path-like
        Output; its extension picks the format (see the module table).
    pixels : array_like, shape (H, W, C) or (H, W)
        Linear values (8/16-bit formats: sRGB-encoded, clipped to [0, 1], quantised).
    attrs : mapping, optional
        File attributes (OIIO names; strings, ints, floats, float sequences).
    dtype : {'float', 'half', 'uint8', 'uint16'}, optional
        Stored sample type; default the format's first (EXR/TIFF float, PNG uint8).
    force : bool
        Overwrite an existing file.
    input_paths : iterable of paths
        Files that must never be overwritten (the inputs of the command).

    Raises
    ------
    UsageError
        Unknown extension, a sample type or channel count the format cannot store.
    OutputFileError
        The file exists (and not ``force``), is an input, or cannot be written.
    """
    p = os.fspath(path)
    fmt = format_for_path(p)
    st = fmt.sample_type(dtype)
    px = _stored(_as_image(pixels), fmt, st, p)
    _check_target(p, force, [os.fspath(x) for x in input_paths])
    _write_atomically([(p, _writer_job(fmt, px, dict(attrs or {}), st))])


# -------------------------------------------------------------------------------------
# EnvMap level
# -------------------------------------------------------------------------------------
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


_TEXTURE_FORMATS = {"LatLong Environment": "latlong", "CubeFace Environment": "cubemap"}


def _named(get: Callable[[str], Any], name: str, where: str) -> str:
    """Canonical name of a registry entry named in a file (bad names: InputFileError)."""
    try:
        return str(get(name).name)
    except UsageError as e:
        raise InputFileError(f"{where}: in the envmap metadata: {e}") from None


def _square_projections() -> list[str]:
    return [
        n for n, p in projections.REGISTRY.items() if p.image_ndim == 2 and p.shape(4) == (4, 4)
    ]


def _infer_from_shape(path: str, shape: tuple[int, int]) -> tuple[str, str | None]:
    """Projection (and cube layout) from the image shape (CONVENTIONS §2)."""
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


def _read_faces(pattern: str, max_pixels: int) -> tuple[NDArray, dict[str, Any], str]:
    faces, attrs0 = [], {}
    for k, name in enumerate(_layouts.FACE_FILE_NAMES):
        p = pattern.replace(FACE_TOKEN, name)
        px, attrs = read_image(p, max_pixels=max_pixels)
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


_LOAD_OPTIONS = ("projection", "layout", "convention", "max_pixels")


def load(
    path: str | os.PathLike,
    projection: str | None = None,
    *,
    layout: str | None = None,
    convention: str | None = None,
    max_pixels: int = DEFAULT_MAX_PIXELS,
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
        The file cannot be read, or its shape does not fit the stated projection.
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
        pixels, attrs, first = _read_faces(p, max_pixels)
        where = first
    else:
        pixels, attrs = read_image(p, max_pixels=max_pixels)
        where = p
    fmeta = _file_meta(attrs, where) or _sidecar_meta(p) or {}

    # projection and layout: argument > envmap metadata > OpenEXR attribute > shape
    shape_layout = None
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
    proj = projections.get(proj_name)

    # convention: argument > envmap metadata > file attributes
    conv_name = conv_arg or (
        _named(_conventions.get, fmeta["convention"], where) if "convention" in fmeta else None
    )
    if conv_name is None:
        conv_name = _conventions.detect(attrs)
        if not _conventions.get(conv_name).applies_to(proj.name):
            conv_name = "envmap"
    conv = _conventions.get(conv_name).for_file(attrs)
    conv.rule(proj.name)  # UsageError if the convention does not cover this projection
    if proj.name == "latlong" and conv_arg is None and str(attrs.get("oiio:updirection")) == "z":
        raise InputFileError(
            f"{p}: a z-up lat-long (oiio:updirection=z) is not supported; pass convention= "
            "to read its pixels as they are"
        )

    if proj.name == "cubemap":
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
            data = _layouts.image_to_faces(pixels, lay)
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

    meta: dict[str, Any] = {"colorspace": fmeta.get("colorspace", "lin_rec709")}
    for k in ("world_from_probe", "scale", "provenance"):
        if k in fmeta:
            meta[k] = fmeta[k]
    em = conv.to_internal(EnvMap(data, proj, meta))
    extra = {"source": p, "convention": conv.name}
    if lay is not None:
        extra["layout"] = lay
    return em.with_meta(**extra)


def _meta_to_store(em: EnvMap, layout: str | None, convention: str) -> dict[str, Any]:
    """The metadata written with ``em`` (keys of :data:`PERSISTED_META` that are set)."""
    values = {
        "projection": em.projection.name,
        "layout": layout,
        "convention": convention,
        "colorspace": em.colorspace,
        **{k: em.meta.get(k) for k in ("world_from_probe", "scale", "provenance")},
    }
    return {k: values[k] for k in PERSISTED_META if values.get(k) is not None}


def save(
    em: EnvMap,
    path: str | os.PathLike,
    *,
    layout: str | None = None,
    convention: str | None = None,
    force: bool = False,
    dtype: str | None = None,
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
    dtype : {'float', 'half', 'uint8', 'uint16'}, optional
        Stored sample type (default per format: EXR/TIFF float, PNG uint8).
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
    conv = _conventions.get(convention if convention is not None else "envmap")
    lay = _layouts.get(layout).name if layout is not None else None
    proj = em.projection.name
    faces_path = FACE_TOKEN in p
    if proj == "cubemap":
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
    attrs = conv.attributes(proj)
    if proj == "latlong":
        attrs["oiio:updirection"] = "y"
    meta = _meta_to_store(em, lay, conv.name)
    if lay == "faces":
        images = [
            (p.replace(FACE_TOKEN, n), file_em.pixels[f], {**meta, "face": n})
            for f, n in enumerate(_layouts.FACE_FILE_NAMES)
        ]
    elif proj == "cubemap":
        images = [(p, _layouts.faces_to_image(file_em.pixels, lay), meta)]
    else:
        images = [(p, file_em.pixels, meta)]

    inputs = [os.fspath(x) for x in input_paths]
    jobs: list[tuple[str, Callable[[str], None]]] = []
    for out_path, px, md in images:
        stored = _stored(px, fmt, st, out_path)
        file_attrs = fmt.carrier.embed(attrs, md)
        _check_target(out_path, force, inputs)
        jobs.append((out_path, _writer_job(fmt, stored, file_attrs, st)))
    text = fmt.carrier.sidecar(meta)
    if text is not None:
        side = _sidecar_path(p)
        _check_target(side, True, inputs, what="sidecar")
        jobs.append((side, _text_job(text)))
    _write_atomically(jobs)
    return [j[0] for j in jobs]


def _writer_job(fmt: ImageFormat, px: NDArray, attrs: dict[str, Any], st: SampleType):
    settings = {**dict(fmt.write_attributes), **attrs}
    return lambda tmp: fmt.writer(tmp, px, settings, st)


def _text_job(text: str):
    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)

    return write


__all__ = [
    "DEFAULT_MAX_PIXELS",
    "FORMATS",
    "SAMPLE_TYPES",
    "ImageFormat",
    "format_for_path",
    "load",
    "read_image",
    "save",
    "write_image",
]
