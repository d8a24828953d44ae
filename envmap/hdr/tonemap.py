"""Tone mapping for previews: scene-linear HDR → display-linear [0, 1] → 8-bit sRGB.

``tonemap(x, method, exposure=EV, white=w)`` scales by ``2**EV`` and applies a curve
from :data:`TONEMAPS` (``x`` linear Rec. 709; an :class:`~envmap.EnvMap` in another
colour space is converted first).  NaN and negative values display as 0, +∞ as the
curve's limit.

=================  ==================================================================
name (aliases)     curve ``f(x)`` per channel unless stated, output clipped to [0, 1]
=================  ==================================================================
clamp              ``x / w`` (``w`` = white, default 1)
reinhard           ``x (1 + x / w²) / (1 + x)``; ``w`` = white maps to 1; without a
                   white ``x / (1 + x)`` (the w → ∞ limit).  Reinhard et al. 2002, eq. 4
reinhard_luminance the same curve on Y (Rec. 709), RGB scaled by ``f(Y) / Y``
aces_narkowicz     ``x (2.51 x + 0.03) / (x (2.43 x + 0.59) + 0.14)``: Narkowicz's fit
(filmic, aces)     of the ACES RRT + Rec. 709 ODT, "pre-exposed" (1 → 0.80; unexposed:
                   ``f(0.6 x)``).  Narkowicz 2016
aces_hill          Hill's fit: ``v = A x``, ``(v (v + 0.0245786) − 0.000090537) /
(aces_fitted)      (v (0.983729 v + 0.4329510) + 0.238081)``, then ``B ·``; A = sRGB →
                   AP1 with the RRT's saturation, B = AP1 → sRGB with the ODT's
                   (matrices :data:`HILL_INPUT`, :data:`HILL_OUTPUT`).  Hill 2016
=================  ==================================================================

:func:`to_srgb8` encodes display-linear values with the IEC 61966-2-1 transfer function
(docs/conventions.md §6.3) and quantises to 8 bits; :func:`write_preview` writes a PNG/JPEG
atomically (cube maps as a cross).

References
----------
Reinhard, Stark, Shirley, Ferwerda (2002), *Photographic tone reproduction for digital
images*, SIGGRAPH.  K. Narkowicz (2016-01-06), *ACES Filmic Tone Mapping Curve*,
knarkowicz.wordpress.com.  S. Hill (2016), ``ACES.hlsl`` in MJP's BakingLab
(github.com/TheRealMJP/BakingLab), fitted to the ACES RRT + sRGB ODT.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..envmap import EnvMap
from ..errors import UsageError
from ..metrics import REC709_Y, srgb_encode
from ..registry import Registry

F64 = NDArray[np.float64]
log = logging.getLogger("envmap")

#: Hill's input matrix (linear sRGB → AP1 with the RRT saturation), row major
HILL_INPUT = np.array(
    [[0.59719, 0.35458, 0.04823], [0.07600, 0.90834, 0.01566], [0.02840, 0.13383, 0.83777]]
)
#: Hill's output matrix (AP1 with the ODT saturation → linear sRGB), row major
HILL_OUTPUT = np.array(
    [[1.60475, -0.53108, -0.07367], [-0.10208, 1.10813, -0.00605], [-0.00327, -0.07276, 1.07602]]
)
#: +∞ is replaced by this before a curve (every curve is at its limit there)
_BIG = 1e30


@dataclass(frozen=True)
class ToneMapper:
    """A tone curve: ``curve(x, white)`` maps scene-linear ``(..., C)`` float64 (≥ 0,
    finite) to display-linear values (clipped to [0, 1] afterwards)."""

    name: str
    curve: Callable[[F64, float | None], F64]
    takes_white: bool
    description: str


TONEMAPS: Registry[ToneMapper] = Registry("tone mapper")


def _clamp(x: F64, white: float | None) -> F64:
    return x / (1.0 if white is None else white)


def _reinhard(x: F64, white: float | None) -> F64:
    if white is None:
        return x / (1.0 + x)
    return x * (1.0 + x / (white * white)) / (1.0 + x)


def _reinhard_luminance(x: F64, white: float | None) -> F64:
    if x.shape[-1] < 3:
        return _reinhard(x, white)
    y = x[..., :3] @ REC709_Y
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(y > 0, _reinhard(y, white) / y, 0.0)
    return x * scale[..., None]


def _aces_narkowicz(x: F64, white: float | None) -> F64:
    return x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14)


def _hill_fit(v: F64) -> F64:
    return (v * (v + 0.0245786) - 0.000090537) / (v * (0.983729 * v + 0.4329510) + 0.238081)


def _aces_hill(x: F64, white: float | None) -> F64:
    if x.shape[-1] < 3:  # grey: both matrices have unit row sums up to 5e-5
        return _hill_fit(x)
    v = x[..., :3] @ HILL_INPUT.T
    return _hill_fit(v) @ HILL_OUTPUT.T


TONEMAPS.add("clamp", ToneMapper("clamp", _clamp, True, "clip(x / white)"), "clip")
TONEMAPS.add(
    "reinhard",
    ToneMapper("reinhard", _reinhard, True, "Reinhard 2002 global operator, per channel"),
)
TONEMAPS.add(
    "reinhard_luminance",
    ToneMapper(
        "reinhard_luminance", _reinhard_luminance, True, "Reinhard 2002 on Rec. 709 luminance"
    ),
    "reinhard_y",
)
TONEMAPS.add(
    "aces_narkowicz",
    ToneMapper("aces_narkowicz", _aces_narkowicz, False, "Narkowicz 2016 ACES fit"),
    "filmic",
    "aces",
    "aces_fit",
)
TONEMAPS.add(
    "aces_hill",
    ToneMapper("aces_hill", _aces_hill, False, "Hill 2016 ACES RRT+ODT fit with matrices"),
    "aces_fitted",
)


def _scene_rgb(pixels_or_em: EnvMap | ArrayLike) -> F64:
    """Colour channels (3, or 1 for grey; alpha dropped) as linear Rec. 709 float64."""
    if isinstance(pixels_or_em, EnvMap):
        em = pixels_or_em
        if em.channels >= 3:
            from .colour import colour_space_of, convert_colour_space

            try:
                if colour_space_of(em).name != "lin_rec709":
                    em = convert_colour_space(em, "lin_rec709")
            except UsageError as e:
                log.warning("preview: %s; showing the values as linear Rec. 709", e)
        px = em.pixels
    else:
        px = np.asarray(pixels_or_em)
        if px.ndim == 0 or px.dtype.kind not in "fiub":
            raise UsageError(f"tonemap needs numeric pixels (..., C), got {px.dtype} {px.shape}")
    c = px.shape[-1]
    x = px[..., :3] if c >= 3 else px[..., :1]
    return np.asarray(x, dtype=np.float64)


def tonemap(
    pixels_or_em: EnvMap | ArrayLike,
    method: str = "filmic",
    *,
    exposure: float = 0.0,
    white: float | None = None,
) -> NDArray[np.float32]:
    """Tone-map scene-linear values for display.

    Parameters
    ----------
    pixels_or_em : EnvMap or array_like (..., C)
        Linear values (arrays: Rec. 709).  3+ channels give RGB (alpha dropped);
        1 or 2 give one grey channel.
    method : str
        A :data:`TONEMAPS` name or alias (module table).
    exposure : float
        Exposure in stops: values are scaled by ``2**exposure`` first.
    white : float, optional
        The (exposed) value that maps to 1, for ``clamp`` and the ``reinhard`` curves.

    Returns
    -------
    ndarray (..., 3) or (..., 1), float32
        Display-linear values in [0, 1] (encode with :func:`to_srgb8`).

    Raises
    ------
    UsageError
        Unknown method (with the closest name), ``white`` for a curve without one, a
        non-finite exposure or a non-positive white.
    """
    tm = TONEMAPS.get(method)
    if white is not None:
        if not tm.takes_white:
            raise UsageError(f"tone mapper {tm.name!r} has no white point (drop white=)")
        if not (math.isfinite(float(white)) and float(white) > 0):
            raise UsageError(f"white must be a positive number, got {white}")
        white = float(white)
    if not math.isfinite(float(exposure)):
        raise UsageError(f"exposure must be a finite number of stops, got {exposure}")
    x = _scene_rgb(pixels_or_em) * 2.0 ** float(exposure)
    x = np.nan_to_num(x, nan=0.0, posinf=_BIG, neginf=0.0)
    np.maximum(x, 0.0, out=x)
    with np.errstate(over="ignore"):
        y = tm.curve(x, white)
    return np.clip(y, 0.0, 1.0).astype(np.float32)


def to_srgb8(display_linear: ArrayLike) -> NDArray[np.uint8]:
    """8-bit sRGB codes ``round(255 · sRGB(clip(x, 0, 1)))`` (IEC 61966-2-1)."""
    x = np.clip(np.nan_to_num(np.asarray(display_linear, dtype=np.float64), nan=0.0), 0, 1)
    return np.round(np.clip(srgb_encode(x), 0.0, 1.0) * 255.0).astype(np.uint8)


PREVIEW_FORMATS = ("png", "jpeg")


def preview_image(
    em: EnvMap,
    *,
    exposure: float = 0.0,
    method: str = "filmic",
    white: float | None = None,
    layout: str | None = None,
) -> NDArray[np.float32]:
    """Display-linear preview image ``(H, W, 3 or 1)`` of ``em``: the projection's image
    as it is, a cube map in ``layout`` (default ``hcross``; unused cells black), tone
    mapped by :func:`tonemap` with ``method`` (:data:`TONEMAPS`), ``exposure`` and
    ``white``.  Invalid texels are black."""
    from .. import layouts

    disp = tonemap(em, method, exposure=exposure, white=white)
    disp = np.where(em.valid[..., None], disp, np.float32(0.0))
    if em.projection.image_ndim == 3:
        lay = layouts.get(layout if layout is not None else "hcross").name
        if lay == "faces":
            raise UsageError("a preview is one image: use a cross or strip layout, not faces")
        disp = layouts.faces_to_image(disp, lay)
    elif layout is not None:
        raise UsageError(f"layout applies to cube maps, not to {em.projection.name}")
    return np.ascontiguousarray(disp, dtype=np.float32)


def write_preview(
    em: EnvMap,
    path: str | os.PathLike,
    *,
    exposure: float = 0.0,
    method: str = "filmic",
    force: bool = False,
    white: float | None = None,
    layout: str | None = None,
) -> str:
    """Write an 8-bit sRGB preview (PNG or JPEG) of ``em``, atomically.

    Parameters
    ----------
    em : EnvMap
    path : str or path-like
        ``.png``, ``.jpg`` or ``.jpeg``.
    exposure, method, white
        As :func:`tonemap` (``method``: a name of :data:`TONEMAPS`).
    force : bool
        Overwrite an existing file (never the map's own source file).
    layout : str, optional
        Cube layout (default ``hcross``).

    Returns
    -------
    str
        The path written.

    Raises
    ------
    UsageError
        Not PNG/JPEG, an unknown tone mapper or layout.
    OutputFileError
        The file exists (without ``force``), is the input, or cannot be written.
    """
    from .formats import format_for_path, write_image

    if not isinstance(em, EnvMap):
        raise UsageError(f"write_preview needs an EnvMap, got {type(em).__name__}")
    p = os.fspath(path)
    fmt = format_for_path(p)
    if fmt.name not in PREVIEW_FORMATS:
        raise UsageError(f"{p}: a preview is PNG or JPEG, not {fmt.name}")
    TONEMAPS.get(method)  # fail on a bad name before any work
    img = preview_image(em, exposure=exposure, method=method, white=white, layout=layout)
    src = em.meta.get("source")
    # write_image sRGB-encodes and quantises exactly as to_srgb8 does
    write_image(p, img, {}, dtype="uint8", force=force, input_paths=[src] if src else [])
    return p


__all__ = [
    "HILL_INPUT",
    "HILL_OUTPUT",
    "PREVIEW_FORMATS",
    "TONEMAPS",
    "ToneMapper",
    "preview_image",
    "to_srgb8",
    "tonemap",
    "write_preview",
]
