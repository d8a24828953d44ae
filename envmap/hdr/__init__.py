"""HDR image I/O (and, later, colour, tone mapping, statistics and merging)."""

from .io import load, read_image, save, write_image

__all__ = ["load", "read_image", "save", "write_image"]
