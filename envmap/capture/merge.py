"""Bracketed exposures → one HDR image (OpenCV's ``photo`` module).

A bracket is the same view shot at several exposure times ``t_k`` with a camera whose
response ``f`` maps sensor exposure ``X = E·t`` (E = scene radiance) to 8-bit codes
``Z = f(E·t)``.  Recovering ``g = ln f⁻¹`` from the brackets and averaging
``ln E = g(Z) − ln t`` over the well-exposed brackets gives E up to one global scale.

Methods (:data:`MERGE_METHODS`, CLI ``--method``):

* ``debevec`` — response by Debevec & Malik's least-squares fit with a smoothness term
  (SIGGRAPH 1997, ``cv2.createCalibrateDebevec``), hat-weighted merge
  (``cv2.createMergeDebevec``).
* ``robertson`` — response and radiance by Robertson, Borman & Stevenson's iterative
  maximum-likelihood estimate (ICIP 1999, ``cv2.createCalibrateRobertson`` /
  ``cv2.createMergeRobertson``).
* ``mertens`` — exposure fusion (Mertens, Kautz & Van Reeth, Pacific Graphics 2007,
  ``cv2.createMergeMertens``): **not HDR radiance** — a display-referred image, roughly in
  ``[0, 1]``, that needs no exposure times and no response; for previews only.

Alignment (``align=True``): median threshold bitmaps (Ward 2003, ``cv2.createAlignMTB``),
integer-pixel shifts of each image to the middle one of the bracket.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputFileError, UsageError
from ..registry import Registry

log = logging.getLogger(__name__)

__all__ = [
    "MERGE_METHODS",
    "Bracket",
    "MergeMethod",
    "MergeResult",
    "align_brackets",
    "merge_brackets",
    "read_bracket",
    "response_csv",
    "write_merge",
]


@dataclass(frozen=True)
class Bracket:
    """One exposure: raw 8-bit codes and the exposure time read from the file.

    Attributes
    ----------
    codes : ndarray, shape (H, W, 3), uint8
        Pixel codes as stored (RGB order, no sRGB decoding: the response is recovered).
    exposure_time : float or None
        EXIF ``ExposureTime`` in seconds, ``None`` where the file has none.
    path : str
    """

    codes: NDArray[np.uint8]
    exposure_time: float | None
    path: str = ""


def read_bracket(path: str | os.PathLike) -> Bracket:
    """Read an 8-bit photo as raw codes and its EXIF exposure time (via OIIO).

    Parameters
    ----------
    path : str or path-like
        An 8-bit image (JPEG, PNG, 8-bit TIFF …); grey images are repeated to three
        channels and an alpha channel is dropped.

    Raises
    ------
    InputFileError
        Missing/unreadable file, or not 8 bits per sample (the response recovery works
        on the 256 codes of an 8-bit image); a one-line message naming the file.
    """
    from ..hdr.formats import _check_readable

    p = os.fspath(path)
    _check_readable(p)
    import OpenImageIO as oiio  # leaf dependency

    inp = oiio.ImageInput.open(p)
    if inp is None:
        raise InputFileError(f"{p}: cannot read: {' '.join(oiio.geterror().split())}")
    try:
        spec = inp.spec()
        if spec.format != oiio.UINT8:
            raise InputFileError(
                f"{p}: has {spec.format} samples; bracket merging needs 8-bit images "
                "(JPEG, PNG or 8-bit TIFF straight from the camera)"
            )
        data = inp.read_image(0, 0, 0, spec.nchannels, oiio.UINT8)
        err = inp.geterror()
        if data is None or err:
            raise InputFileError(f"{p}: cannot read pixels: {' '.join(str(err).split())}")
        t = spec.get_float_attribute("ExposureTime", 0.0)
        alpha = spec.alpha_channel
    finally:
        inp.close()
    px = np.asarray(data, dtype=np.uint8).reshape(spec.height, spec.width, spec.nchannels)
    colour = [i for i in range(px.shape[-1]) if i != alpha]
    px = px[..., colour]
    if px.shape[-1] == 1:
        px = np.repeat(px, 3, axis=-1)
    elif px.shape[-1] != 3:
        raise InputFileError(f"{p}: has {px.shape[-1]} colour channels, expected 1 or 3")
    return Bracket(np.ascontiguousarray(px), float(t) if t > 0 else None, p)


# -------------------------------------------------------------------------------------
# Methods
# -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MergeMethod:
    """A merge method: response recovery + merge, both on BGR uint8 images.

    Attributes
    ----------
    name : str
    calibrate : callable or None
        ``(images, times) → response (256, 1, 3) float32`` (``None``: no response).
    merge : callable
        ``(images, times, response) → (H, W, 3) float32``.
    radiance : bool
        True when the result is linear radiance up to scale (False for fusion).
    needs_times : bool
    """

    name: str
    calibrate: Callable[[list, NDArray], NDArray] | None
    merge: Callable[[list, NDArray, NDArray | None], NDArray]
    radiance: bool = True
    needs_times: bool = True
    description: str = ""


MERGE_METHODS: Registry[MergeMethod] = Registry("merge method")


def _cv2() -> Any:
    import cv2  # leaf dependency

    return cv2


def _fill_response(resp: NDArray) -> NDArray:
    """Codes that never occur get no estimate from Robertson's algorithm (0/0 = NaN);
    interpolate them in log space from their neighbours (extrapolate at the ends)."""
    out = np.array(resp, dtype=np.float32)
    codes = np.arange(out.shape[0])
    for c in range(out.shape[-1]):
        col = out[:, 0, c].astype(np.float64)
        ok = np.isfinite(col) & (col > 0)
        if ok.all() or ok.sum() < 2:
            continue
        out[:, 0, c] = np.exp(np.interp(codes, codes[ok], np.log(col[ok])))
    return out


def _debevec_calibrate(images: list, times: NDArray, samples: int = 200, smoothness=10.0):
    from threadpoolctl import threadpool_limits

    # OpenCV solves the least-squares system with its OpenBLAS LAPACK, whose result
    # depends on the BLAS thread count (3e-4 relative here): one thread, so the response
    # — and every merge — is the same whatever `--threads` or the caller's pools say
    cv2 = _cv2()  # loaded first: its OpenBLAS must exist when the limit is set
    with threadpool_limits(limits=1, user_api="blas"):
        return cv2.createCalibrateDebevec(samples, smoothness, False).process(images, times)


def _robertson_calibrate(images: list, times: NDArray):
    return _fill_response(_cv2().createCalibrateRobertson().process(images, times))


MERGE_METHODS.add(
    "debevec",
    MergeMethod(
        "debevec",
        _debevec_calibrate,
        lambda im, t, r: _cv2().createMergeDebevec().process(im, t, r),
        description="Debevec & Malik 1997 response (least squares, smoothness), hat-weighted merge",
    ),
)
MERGE_METHODS.add(
    "robertson",
    MergeMethod(
        "robertson",
        _robertson_calibrate,
        lambda im, t, r: _cv2().createMergeRobertson().process(im, t, r),
        description="Robertson et al. 1999 iterative maximum-likelihood response and merge",
    ),
)
MERGE_METHODS.add(
    "mertens",
    MergeMethod(
        "mertens",
        None,
        lambda im, t, r: _cv2().createMergeMertens().process(im),
        radiance=False,
        needs_times=False,
        description="Mertens et al. 2007 exposure fusion: display-referred LDR, NOT radiance",
    ),
    "fusion",
)


@dataclass(frozen=True)
class MergeResult:
    """What :func:`merge_brackets` returns.

    Attributes
    ----------
    pixels : ndarray, shape (H, W, 3), float32
        Linear radiance up to one global scale (``radiance``), else the fused image.
    response : ndarray, shape (256, 3), float32, or None
        Recovered ``f⁻¹``: relative exposure ``E·t`` of each code per channel (RGB),
        normalised by OpenCV (code 128 ≈ 1); ``None`` for fusion.
    shifts : ndarray, shape (K, 2), int
        ``(dx, dy)`` pixel shift applied to each image (zeros without alignment).
    method : str
    radiance : bool
    """

    pixels: NDArray[np.float32]
    response: NDArray[np.float32] | None
    shifts: NDArray[np.int64] = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    method: str = "debevec"
    radiance: bool = True


def _check_stack(images: Sequence[ArrayLike], names: Sequence[str]) -> list[NDArray]:
    out = []
    for k, im in enumerate(images):
        a = np.asarray(im)
        where = names[k] if k < len(names) and names[k] else f"image {k}"
        if a.dtype != np.uint8 or a.ndim != 3 or a.shape[-1] != 3:
            raise UsageError(f"{where}: need (H, W, 3) uint8 codes, got {a.shape} {a.dtype}")
        if out and a.shape != out[0].shape:
            raise InputFileError(
                f"{where}: is {a.shape[1]}x{a.shape[0]}, the first image "
                f"{out[0].shape[1]}x{out[0].shape[0]}; a bracket needs one size"
            )
        out.append(np.ascontiguousarray(a[..., ::-1]))  # RGB → BGR for OpenCV
    return out


def align_brackets(
    bgr: list[NDArray], max_bits: int | None = None
) -> tuple[list[NDArray], NDArray]:
    """Shift each image onto the middle one of the bracket (Ward's MTB, ``cv2.AlignMTB``).

    Parameters
    ----------
    bgr : list of ndarray (H, W, 3) uint8
    max_bits : int, optional
        Pyramid depth: shifts up to ``2**max_bits − 1`` pixels are found.  Default
        ``clip(floor(log2(min(H, W)/8)), 1, 6)``: the coarsest level keeps ≥ 8 pixels
        (deeper pyramids of small images give wild shifts).

    Returns
    -------
    aligned : list of ndarray
        Shifted images (uncovered borders replicate the nearest edge, as OpenCV does).
    shifts : ndarray, shape (K, 2), int
        ``(dx, dy)`` applied to each image (the middle one: 0, 0).
    """
    cv2 = _cv2()
    if max_bits is None:
        side = min(bgr[0].shape[:2])
        max_bits = int(np.clip(np.floor(np.log2(max(side, 1) / 8.0)), 1, 6))
    mtb = cv2.createAlignMTB(int(max_bits), 4, False)
    pivot = len(bgr) // 2
    grey = [cv2.cvtColor(im, cv2.COLOR_BGR2GRAY) for im in bgr]
    aligned, shifts = [], []
    for k, im in enumerate(bgr):
        s = (0, 0)
        if k != pivot:
            s = tuple(int(v) for v in mtb.calculateShift(grey[pivot], grey[k]))
        shifts.append(s)
        aligned.append(im if s == (0, 0) else mtb.shiftMat(im, s))
    return aligned, np.asarray(shifts, dtype=np.int64)


def merge_brackets(
    images: Sequence[ArrayLike],
    times: ArrayLike | None = None,
    method: str = "debevec",
    *,
    align: bool = False,
    names: Sequence[str] = (),
) -> MergeResult:
    """Merge a bracket of 8-bit exposures into one image.

    Parameters
    ----------
    images : sequence of array_like, each (H, W, 3) uint8
        Raw codes in RGB order (e.g. :attr:`Bracket.codes`), at least two.
    times : array_like (K,), optional
        Exposure times in seconds (any common unit: only ratios matter for the shape of
        the response; the radiance scale is ``1/unit``).  Required unless the method is
        fusion.
    method : str
        A :data:`MERGE_METHODS` name.
    align : bool
        Shift the images onto the middle one first (:func:`align_brackets`).
    names : sequence of str
        Names of the images for error messages.

    Returns
    -------
    MergeResult
    """
    m = MERGE_METHODS.get(method)
    if len(images) < 2:
        raise UsageError(f"merging needs at least 2 exposures, got {len(images)}")
    bgr = _check_stack(images, names)
    t = None
    if m.needs_times:
        if times is None:
            raise UsageError(f"method {m.name} needs the exposure times")
        t = np.asarray(times, dtype=np.float64).ravel()
        if t.size != len(bgr):
            raise UsageError(f"{len(bgr)} images but {t.size} exposure times")
        if not np.all(np.isfinite(t) & (t > 0)):
            raise UsageError(f"exposure times must be positive, got {t.tolist()}")
        if np.unique(t).size < 2:
            raise UsageError("the exposure times are all equal: nothing to recover a response from")
        t = t.astype(np.float32)
    shifts = np.zeros((len(bgr), 2), dtype=np.int64)
    if align:
        bgr, shifts = align_brackets(bgr)
        log.info("merge: alignment shifts (dx, dy): %s", shifts.tolist())
    resp = m.calibrate(bgr, t) if m.calibrate is not None else None
    out = m.merge(bgr, t if t is not None else np.ones(len(bgr), np.float32), resp)
    pix = np.ascontiguousarray(np.asarray(out, dtype=np.float32)[..., ::-1])
    response = None if resp is None else np.asarray(resp, np.float32)[:, 0, ::-1].copy()
    return MergeResult(pix, response, shifts, m.name, m.radiance)


def response_csv(response: ArrayLike) -> str:
    """The recovered response as CSV text: ``code,r,g,b`` rows, codes 0–255."""
    r = np.asarray(response, dtype=np.float64)
    rows = ["code,r,g,b"] + [f"{k},{v[0]:.8g},{v[1]:.8g},{v[2]:.8g}" for k, v in enumerate(r)]
    return "\n".join(rows) + "\n"


def write_merge(
    result: MergeResult,
    path: str | os.PathLike,
    *,
    response_path: str | os.PathLike | None = None,
    force: bool = False,
    input_paths: Sequence[str | os.PathLike] = (),
) -> None:
    """Write a merged image (and optionally its response as CSV), atomically together.

    Raises
    ------
    UsageError
        Unknown output extension, or a response asked of a method that has none.
    OutputFileError
        An output exists (without ``force``), is an input, or cannot be written.
    """
    from ..hdr.atomic import _check_target, _text_job, _write_atomically
    from ..hdr.formats import _as_image, _stored, _writer_job, format_for_path

    p = os.fspath(path)
    inputs = [os.fspath(x) for x in input_paths]
    fmt = format_for_path(p)
    st = fmt.sample_type(None)
    px = _stored(_as_image(result.pixels), fmt, st, p)
    attrs = {
        "ImageDescription": f"envmap merge: {result.method} of {len(result.shifts)} exposures"
        + ("" if result.radiance else " (exposure fusion, not radiance)")
    }
    jobs = [(p, _writer_job(fmt, px, attrs, st))]
    _check_target(p, force, inputs)
    if response_path is not None:
        if result.response is None:
            raise UsageError(f"method {result.method} recovers no camera response")
        rp = os.fspath(response_path)
        _check_target(rp, force, inputs + [p])
        jobs.append((rp, _text_job(response_csv(result.response))))
    _write_atomically(jobs)
