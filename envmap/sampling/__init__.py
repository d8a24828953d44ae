"""Texel lookup, seam-aware atlases, footprint filtering and any → any resampling."""

from .filters import FILTERS, Filter
from .mip import downsample2, mip_pyramid
from .resample import MAP_CACHE, auto_size, convert, prepare, sample

__all__ = [
    "FILTERS",
    "MAP_CACHE",
    "Filter",
    "auto_size",
    "convert",
    "downsample2",
    "mip_pyramid",
    "prepare",
    "sample",
]
