"""Predicted memory footprint of a batch job, from the image header alone.

The batch scheduler (:mod:`envmap.batch.runner`) admits a job only while the predicted
footprints of the running jobs plus one worker overhead each fit in ``--max-memory``.
The prediction reads the header only (``oiio.ImageInput.open(path).spec()``; PFM's three
header tokens), never the pixels, so a file declaring 16384 × 8192 (or 10⁶ × 10⁶)
texels costs nothing to assess.

Model (bytes; ``P_in = W·H`` the declared input texels, ``C = max(3, channels)``;
``P_out`` the output texels the step will make):

* every step reads the input as float32 and keeps about two more float32 copies while
  decoding and applying the convention: ``READ·P_in·C·4`` with ``READ = 3``;
* ``convert``: per output texel the direction/uv grids and remap maps in float64 plus the
  output pixels, ``CONVERT_PER_TEXEL`` bytes;
* ``prefilter``: the per-level source cube maps and the method's float64 working set,
  ``PREFILTER_PER_TEXEL[method]`` bytes per input texel (it depends a lot on the method:
  ``spatial`` keeps sparse kernels, ``sh`` basis tables, ``brute`` chunked dot products),
  plus ``CONVERT_PER_TEXEL`` per level-0 texel;
* ``irradiance``: the SH projection of the input in float64 (basis values for 9–25
  coefficients in chunks): ``SH_PER_TEXEL`` bytes per input texel;
* ``preview``: a float64 copy and the 8-bit output, ``PREVIEW_PER_TEXEL`` per texel.

The constants were fitted to the peak resident memory (``ru_maxrss`` after the imports
subtracted) measured for 512 × 256 to 2048 × 1024 lat-long inputs (``docs/batch.md``,
"memory budget") and rounded up; they over- rather than under-estimate.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..errors import InputFileError

__all__ = ["WORKER_OVERHEAD", "Header", "predict", "read_header"]

#: resident memory of an idle worker with numpy, OpenCV and OpenImageIO imported (bytes)
WORKER_OVERHEAD = 200 * 2**20
READ = 3.0
CONVERT_PER_TEXEL = 48.0
#: prefilter bytes per input texel, by method (measured at N_0 = 64, 3 levels)
PREFILTER_PER_TEXEL = {
    "brute": 1500.0,
    "sh": 1100.0,
    "spatial": 6200.0,
    "fis": 1500.0,
    "auto": 1100.0,
}
SH_PER_TEXEL = 16.0
PREVIEW_PER_TEXEL = 24.0


@dataclass(frozen=True)
class Header:
    """What the header of an image declares: size, channels, stored bytes per sample."""

    width: int
    height: int
    channels: int
    bytes_per_sample: int = 4

    @property
    def texels(self) -> int:
        return int(self.width) * int(self.height)


def read_header(path: str) -> Header:
    """The declared size of an image, without reading its pixels.

    Raises
    ------
    InputFileError
        A missing, empty or unrecognisable file (one line naming it).
    """
    p = os.fspath(path)
    if not os.path.isfile(p):
        raise InputFileError(f"{p}: no such file" if not os.path.exists(p) else f"{p}: not a file")
    try:
        with open(p, "rb") as f:
            head = f.read(64)
    except OSError as e:
        raise InputFileError(f"{p}: cannot read: {e.strerror or e}") from None
    if not head:
        raise InputFileError(f"{p}: empty file (0 bytes)")
    if head[:2] in (b"PF", b"Pf"):
        tok = head.split()
        try:
            w, h = int(tok[1]), int(tok[2])
        except (IndexError, ValueError):
            raise InputFileError(f"{p}: not a PFM file (bad header)") from None
        return Header(w, h, 3 if head[:2] == b"PF" else 1, 4)
    import OpenImageIO as oiio

    try:
        inp = oiio.ImageInput.open(p)
        msg = "" if inp is not None else " ".join(str(oiio.geterror()).split())
    except UnicodeDecodeError:  # OIIO's text of a garbage header is not UTF-8
        inp, msg = None, "malformed bytes in the header"
    if inp is None:
        raise InputFileError(f"{p}: cannot read the header: {msg or 'unknown format'}")
    try:
        spec = inp.spec()
        return Header(
            int(spec.width),
            int(spec.height) * max(int(spec.depth), 1),
            int(spec.nchannels),
            int(spec.format.size()),
        )
    finally:
        inp.close()


def _read_bytes(h: Header) -> float:
    return READ * h.texels * max(3, h.channels) * 4


def _output_texels(projection: str, size: int | None, h: Header) -> float:
    from .. import projections

    proj = projections.get(projection)
    if size is None:  # auto size: about the input's texel density
        return float(h.texels) * 1.5
    return float(math.prod(proj.shape(int(size))))


def convert(h: Header, o: Mapping[str, Any]) -> float:
    return _read_bytes(h) + CONVERT_PER_TEXEL * _output_texels(o["to"], o.get("size"), h)


def prefilter(h: Header, o: Mapping[str, Any]) -> float:
    per = PREFILTER_PER_TEXEL.get(o["method"], max(PREFILTER_PER_TEXEL.values()))
    out = _output_texels(o["to"], o.get("size"), h)
    return _read_bytes(h) + per * h.texels + CONVERT_PER_TEXEL * out


def irradiance(h: Header, o: Mapping[str, Any]) -> float:
    return _read_bytes(h) + SH_PER_TEXEL * h.texels


def preview(h: Header, o: Mapping[str, Any]) -> float:
    return _read_bytes(h) + PREVIEW_PER_TEXEL * h.texels


def predict(step: Any, header: Header, options: Mapping[str, Any]) -> int:
    """Predicted peak bytes of ``step`` (a :class:`~envmap.batch.steps.Step`) on an
    input with ``header`` (not counting :data:`WORKER_OVERHEAD`)."""
    return int(step.footprint(header, options))
