"""Colour spaces and chromatic adaptation of linear maps (exposure and white balance:
:mod:`envmap.hdr.adjust`, also exported by :mod:`envmap.hdr`).

Every envmap pixel is *linear* (scene-referred) RGB; a colour space here is a set of
primaries and a white point, never a transfer function.  :data:`COLOUR_SPACES` holds
linear Rec. 709 / sRGB, ACEScg (AP1), ACES2065-1 (AP0), Rec. 2020 and Display P3 with
their published chromaticities (table in ``docs/colour.md``); names match
case-insensitively with ``-`` = ``_``, aliases include ``srgb``, ``rec709``,
``linear_srgb``, ``aces``, ``aces2065-1``, ``lin_ap1``, ``lin_p3d65`` and
colour-science's names.

The matrices (normalised primary matrices and the von Kries-type chromatic adaptation,
Bradford by default) are computed by colour-science, imported lazily on first use
(``import envmap`` stays fast).  A map's colour space comes from ``meta`` —
``chromaticities`` (8 floats Rx, Ry, Gx, Gy, Bx, By, Wx, Wy, as in an EXR header) first,
then ``colorspace`` — else linear Rec. 709.  Only the first three channels are colour;
a fourth (alpha) passes through.

References
----------
SMPTE RP 177-1993, *Derivation of Basic Television Color Equations* (the RGB→XYZ
matrix from primaries).  Lam (1985) / Lindbloom, *Bradford chromatic adaptation*.
Kang et al. (2002), *Design of advanced color temperature control system for HDTV
applications*, J. Korean Phys. Soc. 41 (the Planckian locus approximation used for
``temperature``).
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..envmap import EnvMap
from ..errors import UsageError
from ..registry import Registry

F64 = NDArray[np.float64]

D65 = (0.3127, 0.3290)
ACES_WHITE = (0.32168, 0.33767)
#: chromaticities of two spaces are "the same" within this (the 4-5 digits published)
CHROMATICITY_TOLERANCE = 5e-4


@dataclass(frozen=True)
class ColourSpace:
    """Linear RGB colour space: primaries and white point (CIE 1931 xy).

    Attributes
    ----------
    name : str
        Canonical name (the value written to ``meta['colorspace']``).
    primaries : ((float, float), (float, float), (float, float))
        xy of the R, G and B primaries.
    whitepoint : (float, float)
        xy of the white point (RGB = (1, 1, 1)).
    description : str
        Standard it comes from.
    """

    name: str
    primaries: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    whitepoint: tuple[float, float]
    description: str = ""

    @property
    def chromaticities(self) -> tuple[float, ...]:
        """The 8 floats ``(Rx, Ry, Gx, Gy, Bx, By, Wx, Wy)`` of an EXR header."""
        return tuple(float(v) for p in (*self.primaries, self.whitepoint) for v in p)

    def rgb_colourspace(self) -> Any:
        """The colour-science ``RGB_Colourspace`` (linear, matrices derived)."""
        colour = _colour()
        return colour.RGB_Colourspace(
            self.name,
            np.array(self.primaries, dtype=np.float64),
            np.array(self.whitepoint, dtype=np.float64),
            use_derived_matrix_RGB_to_XYZ=True,
            use_derived_matrix_XYZ_to_RGB=True,
        )

    def matrix_rgb_to_xyz(self) -> F64:
        """Normalised primary matrix ``(3, 3)``: XYZ = M · RGB, white (1,1,1) → Y = 1."""
        return np.array(self.rgb_colourspace().matrix_RGB_to_XYZ, dtype=np.float64)

    def luminance_weights(self) -> F64:
        """The Y row of :meth:`matrix_rgb_to_xyz` ``(3,)``: ``Y = w · RGB``."""
        return self.matrix_rgb_to_xyz()[1].copy()


def _colour() -> Any:
    import colour  # leaf dependency, slow to import

    return colour


COLOUR_SPACES: Registry[ColourSpace] = Registry("colour space")
_P709 = ((0.64, 0.33), (0.30, 0.60), (0.15, 0.06))
_AP1 = ((0.713, 0.293), (0.165, 0.830), (0.128, 0.044))
_AP0 = ((0.7347, 0.2653), (0.0, 1.0), (0.0001, -0.0770))
_P2020 = ((0.708, 0.292), (0.170, 0.797), (0.131, 0.046))
_P3 = ((0.680, 0.320), (0.265, 0.690), (0.150, 0.060))
for _cs, _aliases in (
    (
        ColourSpace("lin_rec709", _P709, D65, "ITU-R BT.709-6 / IEC 61966-2-1 (sRGB)"),
        "srgb rec709 linear_srgb lin_srgb srgb_linear linear bt709 lin_rec709_scene "
        "|ITU-R BT.709|Linear Rec.709 (sRGB)",
    ),
    (
        ColourSpace("acescg", _AP1, ACES_WHITE, "AMPAS S-2014-004"),
        "lin_ap1 aces_cg ap1 lin_ap1_scene",
    ),
    (
        ColourSpace("aces2065_1", _AP0, ACES_WHITE, "SMPTE ST 2065-1"),
        "aces lin_ap0 ap0 lin_ap0_scene",
    ),
    (
        ColourSpace("rec2020", _P2020, D65, "ITU-R BT.2020-2"),
        "lin_rec2020 bt2020 lin_rec2020_scene|ITU-R BT.2020|Linear Rec.2020",
    ),
    (
        ColourSpace("display_p3", _P3, D65, "SMPTE EG 432-1"),
        "lin_p3d65 p3_d65 p3d65 lin_p3d65_scene|Display P3|Linear P3-D65",
    ),
):
    # aliases: space-separated words, then "|"-separated names that contain spaces
    _words, *_names = _aliases.split("|")
    COLOUR_SPACES.add(_cs.name, _cs, *_words.split(), *_names)

ColourSpaceLike = str | ColourSpace | Sequence[float]


# -------------------------------------------------------------------------------------
# Resolving colour spaces
# -------------------------------------------------------------------------------------
def colour_space_from_chromaticities(chromaticities: ArrayLike) -> ColourSpace:
    """The registered space with these 8 chromaticities (within
    :data:`CHROMATICITY_TOLERANCE`), else an unnamed ``custom`` :class:`ColourSpace`.

    Raises
    ------
    UsageError
        Not 8 finite numbers.
    """
    c = np.asarray(chromaticities, dtype=np.float64).ravel()
    if c.size != 8 or not np.all(np.isfinite(c)):
        raise UsageError(
            f"chromaticities must be 8 finite numbers (Rx, Ry, Gx, Gy, Bx, By, Wx, Wy), "
            f"got {np.asarray(chromaticities).tolist()!r}"
        )
    for _, cs in COLOUR_SPACES.items():
        if np.max(np.abs(np.asarray(cs.chromaticities) - c)) <= CHROMATICITY_TOLERANCE:
            return cs
    t = [float(v) for v in c]
    return ColourSpace(
        "custom", ((t[0], t[1]), (t[2], t[3]), (t[4], t[5])), (t[6], t[7]), "chromaticities"
    )


def get_colour_space(space: ColourSpaceLike) -> ColourSpace:
    """A :class:`ColourSpace` from a registered name or alias, a :class:`ColourSpace`,
    or 8 chromaticities.

    Raises
    ------
    UsageError
        Unknown name (the message lists the valid ones and the closest match).
    """
    if isinstance(space, ColourSpace):
        return space
    if isinstance(space, str):
        return COLOUR_SPACES.get(space)
    return colour_space_from_chromaticities(space)


def colour_space_of(em: EnvMap) -> ColourSpace:
    """The colour space of ``em``: ``meta['chromaticities']``, else
    ``meta['colorspace']``, else linear Rec. 709."""
    ch = em.meta.get("chromaticities")
    if ch is not None:
        return colour_space_from_chromaticities(ch)
    name = em.meta.get("colorspace")
    if name is None:
        return COLOUR_SPACES.get("lin_rec709")
    try:
        return COLOUR_SPACES.get(str(name))
    except UsageError as e:
        raise UsageError(f"the map's meta colorspace: {e}; pass source=") from None


def _lookup(name: str, table: Any, kind: str) -> Any:
    """``table[name]`` for a colour-science table, or UsageError with the closest key."""
    if name in table:
        return table[name]
    close = difflib.get_close_matches(name, list(table), n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise UsageError(f"unknown {kind} {name!r}{hint} (valid: {', '.join(table)})")


def _white_xy(white: str | ArrayLike) -> F64:
    """xy of a white given as xy or a colour-science illuminant name (D65, D60, ACES …)."""
    if isinstance(white, str):
        ills = _colour().CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]
        return np.array(_lookup(white, ills, "illuminant"), dtype=np.float64)
    xy = np.asarray(white, dtype=np.float64).ravel()
    if xy.size != 2 or not np.all(np.isfinite(xy)) or not 0 < xy[1]:
        raise UsageError(f"a white point is xy with y > 0, got {np.asarray(white).tolist()!r}")
    return xy


def _check_transform(transform: str) -> str:
    _lookup(transform, _colour().CHROMATIC_ADAPTATION_TRANSFORMS, "chromatic adaptation")
    return transform


# -------------------------------------------------------------------------------------
# Matrices
# -------------------------------------------------------------------------------------
def conversion_matrix(
    source: ColourSpaceLike, target: ColourSpaceLike, adaptation: str | None = "Bradford"
) -> F64:
    """``(3, 3)`` matrix ``M`` with ``RGB_target = M · RGB_source``.

    ``adaptation`` is a colour-science chromatic adaptation transform (``'Bradford'``,
    ``'CAT02'``, ``'Von Kries'`` …) applied when the white points differ, or ``None``
    (XYZ passed through: the source white does not map to the target white).
    """
    src, dst = get_colour_space(source), get_colour_space(target)
    cat = _check_transform(adaptation) if adaptation is not None else None
    m = _colour().matrix_RGB_to_RGB(src.rgb_colourspace(), dst.rgb_colourspace(), cat)
    return np.array(m, dtype=np.float64)


def chromatic_adaptation_matrix(
    source_white: str | ArrayLike,
    target_white: str | ArrayLike | None = None,
    *,
    space: ColourSpaceLike = "lin_rec709",
    transform: str = "Bradford",
) -> F64:
    """``(3, 3)`` RGB-domain von Kries adaptation from ``source_white`` to
    ``target_white`` (default: the space's white) in ``space``:
    ``RGB_from_XYZ · CAT · XYZ_from_RGB``, CAT from colour-science.

    Whites are xy pairs or illuminant names (``'D65'``, ``'D60'``, ``'D50'`` …); both are
    taken at Y = 1, so the luminance of the white is kept.
    """
    colour = _colour()
    cs = get_colour_space(space)
    xy_s = _white_xy(source_white)
    xy_t = np.asarray(cs.whitepoint) if target_white is None else _white_xy(target_white)
    cat = colour.adaptation.matrix_chromatic_adaptation_VonKries(
        colour.xy_to_XYZ(xy_s), colour.xy_to_XYZ(xy_t), _check_transform(transform)
    )
    m = cs.matrix_rgb_to_xyz()
    return np.linalg.solve(m, cat @ m)


def _apply_matrix(em: EnvMap, m: F64, **meta: Any) -> EnvMap:
    """``em`` with ``m`` applied to its first three channels (float64, chunked)."""
    if em.channels < 3:
        raise UsageError(f"colour operations need ≥ 3 channels, the map has {em.channels}")
    src = em.pixels.reshape(-1, em.channels)
    out = np.empty(src.shape, dtype=np.float32)
    step = 1 << 20  # texels per chunk: bounds the float64 temporary to 24 MiB
    for i in range(0, src.shape[0], step):
        blk = src[i : i + step]
        out[i : i + step, :3] = blk[:, :3].astype(np.float64) @ m.T
        out[i : i + step, 3:] = blk[:, 3:]
    return em.with_pixels(out.reshape(em.pixels.shape), **meta)


def _prov(em: EnvMap, step: str) -> tuple[str, ...]:
    return tuple(em.meta.get("provenance", ())) + (step,)


# -------------------------------------------------------------------------------------
# Operations on maps
# -------------------------------------------------------------------------------------
def convert_colour_space(
    em: EnvMap,
    to: ColourSpaceLike,
    *,
    source: ColourSpaceLike | None = None,
    adaptation: str | None = "Bradford",
) -> EnvMap:
    """Convert a linear map to another colour space.

    Parameters
    ----------
    em : EnvMap
        ≥ 3 channels (a 4th, alpha, passes through).
    to : str, ColourSpace or 8 floats
        Target space (:data:`COLOUR_SPACES` name or alias, or chromaticities).
    source : str, ColourSpace or 8 floats, optional
        Space of ``em``; default :func:`colour_space_of` (meta chromaticities, else meta
        colorspace, else linear Rec. 709).
    adaptation : str or None
        Chromatic adaptation transform when the white points differ (colour-science
        name, default Bradford); ``None`` keeps XYZ (no adaptation).

    Returns
    -------
    EnvMap
        New pixels ``M · RGB`` (:func:`conversion_matrix`); ``meta`` colorspace and
        chromaticities set to the target's, a provenance step added.
    """
    if not isinstance(em, EnvMap):
        raise UsageError(f"convert_colour_space needs an EnvMap, got {type(em).__name__}")
    src = colour_space_of(em) if source is None else get_colour_space(source)
    dst = get_colour_space(to)
    meta = {"colorspace": dst.name, "chromaticities": dst.chromaticities}
    if src.chromaticities == dst.chromaticities:
        return em.with_meta(**meta)
    m = conversion_matrix(src, dst, adaptation)
    step = f"convert_colour_space({src.name} → {dst.name}, adaptation={adaptation})"
    return _apply_matrix(em, m, **meta, provenance=_prov(em, step))


__all__ = [
    "COLOUR_SPACES",
    "ColourSpace",
    "chromatic_adaptation_matrix",
    "colour_space_from_chromaticities",
    "colour_space_of",
    "conversion_matrix",
    "convert_colour_space",
    "get_colour_space",
]
