"""The notebook display hooks of :class:`~envmap.EnvMap`, attached by ``envmap/__init__``.

They live here, not in ``envmap/envmap.py``, because the preview needs the tone mapper,
which itself imports :class:`~envmap.EnvMap`: a method importing it would close an
import cycle.  This module imports nothing at load time; the work is in
:mod:`envmap.view.notebook`, loaded on first display.
"""

from __future__ import annotations

from typing import Any


def envmap_repr_png(self: Any) -> tuple[bytes, dict[str, Any]]:
    """``EnvMap._repr_png_``: a small tone-mapped PNG and its alt text
    (:func:`envmap.view.notebook.envmap_repr_png`)."""
    from .notebook import envmap_repr_png as make

    return make(self)
