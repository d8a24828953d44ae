"""HDR images: file I/O (:mod:`.io`, :mod:`.formats`, :mod:`.exr`), value policies
(:mod:`.policy`), colour spaces, white balance and exposure (:mod:`.colour`),
solid-angle weighted statistics (:mod:`.stats`) and tone mapping (:mod:`.tonemap`).
Merging brackets is :mod:`envmap.capture.merge`."""

from .adjust import expose, white_balance
from .colour import COLOUR_SPACES, convert_colour_space
from .io import load, read_image, save, write_image
from .policy import check_values
from .stats import statistics
from .tonemap import TONEMAPS, to_srgb8, tonemap, write_preview

__all__ = [
    "COLOUR_SPACES",
    "TONEMAPS",
    "check_values",
    "convert_colour_space",
    "expose",
    "load",
    "read_image",
    "save",
    "statistics",
    "to_srgb8",
    "tonemap",
    "white_balance",
    "write_image",
    "write_preview",
]
