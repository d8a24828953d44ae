"""Image formats and the pixel-level API: :func:`read_image` / :func:`write_image`.

Pixels are ``(H, W, C)`` float32 with the file attributes as OpenImageIO names them.
The codecs are in :mod:`envmap.hdr.codecs`: OpenImageIO (EXR is written with the
OpenEXR package so that every attribute, ``oiio:updirection`` included, reaches the
file; PFM has a small exact codec of its own because OIIO 3.2's PFM reader does not flip
rows).  8/16-bit formats are sRGB: decoded to linear on read, encoded, clipped and
quantised on write; an alpha channel (2 or 4 channels) is kept linear and stored as given
(never premultiplied or divided).

Formats (by extension):

========  ==================  ========================  ==========================
format    extensions          sample types (default)    envmap metadata stored in
========  ==================  ========================  ==========================
exr       .exr                float, half, uint32       ``envmap:*`` attributes
tiff      .tif .tiff          float, half (float)       ``ImageDescription`` (JSON)
hdr       .hdr .rgbe          RGBE (3 channels)         sidecar ``OUT.envmap.json``
pfm       .pfm                float (1 or 3 channels)   sidecar
png       .png                uint8, uint16 (uint8)     sidecar
jpeg      .jpg .jpeg          uint8 (1 or 3 channels),  sidecar
                              half: Ultra HDR (3)
========  ==================  ========================  ==========================

The envmap metadata and its carriers are described in :mod:`envmap.hdr.metadata`;
projections, layouts and conventions (``load`` / ``save``) in :mod:`envmap.hdr.io`.

Every write is atomic (:mod:`envmap.hdr.atomic`); nothing is left behind when it fails.
Inputs are never overwritten, existing outputs only with ``force=True``.
"""

from __future__ import annotations

import errno
import logging
import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import EnvmapError, InputFileError, UsageError
from ..registry import Registry
from .atomic import _check_target, _one_line, _write_atomically, size_bounded
from .codecs import (
    _alpha_index,
    _encode_ldr,
    _read_jpeg,
    _read_oiio,
    _read_pfm,
    _write_jpeg,
    _write_oiio,
    _write_pfm,
)
from .exr import EXR_COMPRESSIONS, _write_exr
from .metadata import AttributeCarrier, DescriptionCarrier, MetaCarrier, SidecarCarrier

#: images whose header declares more pixels are refused before any pixel is read
DEFAULT_MAX_PIXELS = 2**28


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
#: EXR UINT channels: plain unsigned integers (rounded, clipped at 0), not sRGB codes
SAMPLE_TYPES.add("uint32", SampleType("uint32", "uint32", "uint", False), "uint", "u32")


#: ``reader(path, max_pixels, part, channels) -> (pixels, attrs)``
Reader = Callable[[str, int, Any, Any], tuple[NDArray[np.float32], dict[str, Any]]]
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
    compressions: tuple[str, ...] = ()  # names the compression= option accepts
    native_meta: tuple[str, ...] = ()  # meta keys also written as the format's own attribute
    magic: tuple[bytes, ...] = ()  # file starts checked before reading (where OIIO is lenient)
    #: upper bound of file bytes per stored pixel byte (incompressible data, codec overhead)
    size_factor: float = 1.1

    def compression(self, name: str | None) -> dict[str, Any]:
        """Write attributes for a ``compression`` option (``None``: the format's default).

        Raises
        ------
        UsageError
            A compression this format does not have.
        """
        if name is None:
            return {}
        n = str(name).lower()
        if n not in self.compressions:
            have = ", ".join(self.compressions) or "none (fixed by the format)"
            raise UsageError(f"{self.name} files have no {name!r} compression (valid: {have})")
        return {"compression": n}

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


FORMATS: Registry[ImageFormat] = Registry("image format")
FORMATS.add(
    "exr",
    ImageFormat(
        "exr",
        "OpenEXR",
        (".exr",),
        ("float", "half", "uint32"),
        AttributeCarrier(),
        _read_oiio,
        _write_exr,
        compressions=EXR_COMPRESSIONS,
        native_meta=("chromaticities",),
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
        ("zip", "none", "lzw", "packbits"),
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
        magic=(b"#?",),  # "#?RADIANCE" / "#?RGBE"; OIIO 3.2 reads a file without it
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
        "JPEG, sRGB; half: Ultra HDR gain-map JPEG",
        (".jpg", ".jpeg"),
        ("uint8", "half"),
        SidecarCarrier(),
        _read_jpeg,
        _write_jpeg,
        (1, 3),
        (("compression", "jpeg:98"), ("jpeg:subsampling", "4:4:4")),
        size_factor=2.0,  # quality 98, 4:4:4: noise can exceed the raw 8-bit size
    ),
    "jpg",
)


def _read_ibl_cube(path: str, max_pixels: int, part: Any, channels: Any):
    # KTX2 / DDS / KTX1 cubes written by envmap.export: level ``part`` (default 0)
    from ..export.readback import read_for_load

    return read_for_load(path, max_pixels, part, channels)


def _write_ibl_cube(path: str, px: NDArray, attrs: dict[str, Any], st: SampleType) -> None:
    raise UsageError(f"{path}: cube textures with mip levels are written by envmap.export "
                     "(CLI: envmap export), not by save")  # fmt: skip


for _name, _desc, _ext, _magic in (
    ("ktx2", "KTX 2.0 cube map (envmap.export)", ".ktx2", b"\xabKTX 20"),
    ("dds", "DirectDraw Surface DX10 cube map (envmap.export)", ".dds", b"DDS "),
    ("ktx1", "KTX 1.1 cube map (envmap.export)", ".ktx", b"\xabKTX 11"),
):
    FORMATS.add(_name, ImageFormat(_name, _desc, (_ext,), ("half", "float"), AttributeCarrier(),
                                   _read_ibl_cube, _write_ibl_cube, magic=(_magic,)))  # fmt: skip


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
            if fmt.magic:
                with open(path, "rb") as f:
                    head = f.read(max(len(m) for m in fmt.magic))
                if not any(head.startswith(m) for m in fmt.magic):
                    raise InputFileError(
                        f"{path}: not a {fmt.description} file (starts with {head!r})"
                    )
            return fmt.reader
    with open(path, "rb") as f:  # unknown extension: PFM by its magic, else let OIIO sniff
        magic = f.read(2)
    return _read_pfm if magic in (b"PF", b"Pf") else _read_oiio


# -------------------------------------------------------------------------------------
# Pixel-level API
# -------------------------------------------------------------------------------------
def _check_readable(path: str) -> None:
    if not os.path.exists(path):
        try:
            os.stat(path)
        except OSError as e:
            if e.errno == errno.ELOOP:
                raise InputFileError(f"{path}: a loop of symbolic links") from None
            if os.path.lexists(path):
                raise InputFileError(f"{path}: a broken symbolic link") from None
        raise InputFileError(f"{path}: no such file")
    if not os.path.isfile(path):
        raise InputFileError(f"{path}: not a regular file")
    if os.path.getsize(path) == 0:
        raise InputFileError(f"{path}: empty file (0 bytes)")


def read_image(
    path: str | os.PathLike,
    *,
    max_pixels: int = DEFAULT_MAX_PIXELS,
    part: int | str | None = None,
    channels: str | Iterable[str] | None = None,
) -> tuple[NDArray[np.float32], dict[str, Any]]:
    """Read an image as linear float32 pixels and its file attributes.

    Parameters
    ----------
    path : str or path-like
    max_pixels : int
        Refuse (before reading pixels) an image whose header declares more pixels.
    part : int or str, optional
        Part of a multi-part EXR (OIIO subimage): index or name; default the first.
        Of a MIP-mapped file level 0 is read.
    channels : str or sequence of str, optional
        Channels to read: a layer name (``"diffuse"`` → ``diffuse.R/G/B/A``) or channel
        names (``"R,G,B"``); default chosen by :func:`~envmap.hdr.codecs.select_channels`
        (RGB(A), a single RGB layer, Y(A), …).  UINT channels keep integer values.

    Returns
    -------
    pixels : ndarray, shape (H, W, C), float32
        Linear values; 8/16-bit files are sRGB-decoded (alpha is kept linear).
    attrs : dict
        File attributes as OIIO names them; ``_envmap_channels`` names the channels
        read.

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
        return _reader_for(p)(p, int(max_pixels), part, channels)
    except EnvmapError:
        raise
    except UnicodeDecodeError:  # OIIO's text of a garbage header is not UTF-8
        raise InputFileError(
            f"{p}: cannot read: not a valid {os.path.splitext(p)[1][1:].upper() or 'image'} "
            "file (its header holds malformed bytes)"
        ) from None
    except (OSError, ValueError, RuntimeError, TypeError, IndexError, KeyError, OverflowError) as e:
        raise InputFileError(f"{p}: cannot read: {_one_line(e)}") from e


log = logging.getLogger("envmap")


def _warn_clipped(px: NDArray, fmt: ImageFormat, st: SampleType, path: str) -> None:
    """Warn when colour values above 1 are about to clip in an integer (sRGB) file,
    with the share of colour values affected (alpha is not counted)."""
    a = _alpha_index(px.shape[-1])
    colour = np.asarray(px)[..., [i for i in range(px.shape[-1]) if i != a]]
    over = int(np.count_nonzero(colour > 1.0))
    if over:
        log.warning(
            "%s: %d of %d colour values (%.2f%%) are above 1 and clip to white in this "
            "%s %s file; write .exr or .hdr to keep them, or tone-map first",
            path,
            over,
            colour.size,
            100.0 * over / colour.size,
            st.name,
            fmt.name,
        )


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
        _warn_clipped(px, fmt, st, path)
        return _encode_ldr(px, st)
    if np.dtype(st.numpy).kind == "u":  # plain unsigned integers
        top = float(np.iinfo(st.numpy).max)
        x = np.nan_to_num(np.asarray(px, dtype=np.float64), nan=0.0, posinf=top, neginf=0.0)
        return np.round(np.clip(x, 0.0, top)).astype(st.numpy)
    return np.ascontiguousarray(px, dtype=st.numpy)


def write_image(
    path: str | os.PathLike,
    pixels: ArrayLike,
    attrs: Mapping[str, Any] | None = None,
    *,
    dtype: str | None = None,
    compression: str | None = None,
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
    dtype : {'float', 'half', 'uint32', 'uint8', 'uint16'}, optional
        Stored sample type; default the format's first (EXR/TIFF float, PNG uint8).
    compression : str, optional
        EXR: zip (default), none, rle, zips, piz, pxr24, b44, b44a, dwaa, dwab, zstd,
        htj2k256, htj2k32, lj2k; TIFF: zip (default), none, lzw, packbits.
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
    comp = fmt.compression(compression)
    px = _stored(_as_image(pixels), fmt, st, p)
    _check_target(p, force, [os.fspath(x) for x in input_paths])
    _write_atomically([(p, _writer_job(fmt, px, {**dict(attrs or {}), **comp}, st))])


def size_bound(fmt: ImageFormat, px: NDArray, attrs: Mapping[str, Any]) -> int:
    """Upper bound of the bytes ``fmt`` writes for stored pixels ``px`` ``(H, W, C)``:
    ``size_factor`` × the pixel bytes, 16 bytes per row (offset tables, row headers) and
    the attributes' text."""
    meta = sum(len(str(k)) + len(str(v)) for k, v in attrs.items())
    return int(px.nbytes * fmt.size_factor) + 16 * int(px.shape[0]) + 2 * meta


def _writer_job(fmt: ImageFormat, px: NDArray, attrs: dict[str, Any], st: SampleType):
    settings = {**dict(fmt.write_attributes), **attrs}

    def job(tmp: str) -> None:
        fmt.writer(tmp, px, settings, st)

    return size_bounded(job, size_bound(fmt, px, settings))


__all__ = [
    "DEFAULT_MAX_PIXELS",
    "FORMATS",
    "SAMPLE_TYPES",
    "ImageFormat",
    "SampleType",
    "format_for_path",
    "read_image",
    "write_image",
]
