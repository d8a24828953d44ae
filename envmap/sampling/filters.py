"""Reconstruction filters for resampling (a registry; CLI ``--filter``)."""

from __future__ import annotations

from dataclasses import dataclass

from ..registry import Registry

# OpenCV's interpolation flags (cv2.INTER_NEAREST / INTER_LINEAR / INTER_CUBIC), spelled
# out so that ``import envmap`` does not import OpenCV (DESIGN §5.8); a test checks them.
INTER_NEAREST, INTER_LINEAR, INTER_CUBIC = 0, 1, 2


@dataclass(frozen=True)
class Filter:
    """A resampling filter.

    Attributes
    ----------
    name : str
    description : str
    interpolation : int
        The ``cv2.remap`` interpolation flag used for each lookup.
    pad : int
        Atlas padding the kernel needs (its support radius in texels, rounded up).
    snap : bool
        Round coordinates to texel centres first (exact nearest-texel rule of
        docs/conventions.md §1.2, independent of OpenCV's rounding).
    footprint : bool
        Whether the filter integrates over the target texel's footprint
        (supersampling + source mip levels) instead of point-sampling its centre.
    """

    name: str
    description: str
    interpolation: int
    pad: int
    snap: bool = False
    footprint: bool = False


FILTERS: Registry[Filter] = Registry("filter")
FILTERS.add("nearest", Filter("nearest", "nearest texel", INTER_NEAREST, 1, snap=True), "point")
FILTERS.add("bilinear", Filter("bilinear", "bilinear, seam-aware", INTER_LINEAR, 2), "linear")
FILTERS.add(
    "bicubic",
    Filter("bicubic", "bicubic (may overshoot near HDR edges)", INTER_CUBIC, 3),
    "cubic",
)
FILTERS.add(
    "area",
    Filter(
        "area",
        "antialiasing: k×k supersampling of the target texel (k ≤ 4, from the footprint) "
        "over a solid-angle weighted source mip pyramid, trilinear",
        INTER_LINEAR,
        2,
        footprint=True,
    ),
    "antialias",
    "aa",
    "supersample",
)


def get(name: str | Filter) -> Filter:
    return name if isinstance(name, Filter) else FILTERS.get(name)
