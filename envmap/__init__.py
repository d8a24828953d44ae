"""envmap — light probes and environment maps.

Public API::

    import envmap
    em = envmap.load("probe.exr")                 # EnvMap (pixels + projection + meta)
    cube = envmap.convert(em, "cubemap", size=512, filter="area")
    envmap.save(cube, "probe_cube.exr", layout="hcross")

Frame: right-handed, +Y up, forward F = +Z (``docs/conventions.md``).
"""

from __future__ import annotations

from typing import Any

from . import projections
from .envmap import EnvMap
from .errors import EnvmapError, InputFileError, OutputFileError, UsageError
from .sampling import FILTERS, convert, sample
from .view.reprs import envmap_repr_png as _envmap_repr_png

EnvMap._repr_png_ = _envmap_repr_png  # notebook display (envmap/view/reprs.py says why here)

__version__ = "0.1.0"


def load(path: Any, projection: Any = None, **options: Any) -> EnvMap:
    """Read an environment map; see :func:`envmap.hdr.io.load`."""
    from .hdr.io import load as _load

    return _load(path, projection, **options)


def save(em: EnvMap, path: Any, **options: Any) -> list[str]:
    """Write an environment map atomically; returns the files written (images, then the
    sidecar if any); see :func:`envmap.hdr.io.save`."""
    from .hdr.io import save as _save

    return _save(em, path, **options)


#: subpackages loaded on first attribute access (``import envmap`` stays fast)
_SUBPACKAGES = (
    "prefilter",
    "metrics",
    "hdr",
    "layouts",
    "conventions",
    "shading",
    "capture",
    "batch",
    "bench",
    "progress",
    "export",
)
#: curated functions of those subpackages: name → (module, attribute)
_FUNCTIONS = {
    "sh": (".prefilter.sh", "sh_project"),
    "shade": (".shading.render", "render"),
    "statistics": (".hdr.stats", "statistics"),
    "tonemap": (".hdr.tonemap", "tonemap"),
}


def __getattr__(name: str) -> Any:
    # heavy subpackages load on first use: ``envmap.prefilter(em, ...)`` builds a MipChain
    import importlib

    if name in _SUBPACKAGES:
        return importlib.import_module(f".{name}", __name__)
    if name in _FUNCTIONS:
        module, attr = _FUNCTIONS[name]
        return getattr(importlib.import_module(module, __name__), attr)
    raise AttributeError(f"module 'envmap' has no attribute {name!r}")


__all__ = [
    "FILTERS",
    "EnvMap",
    "EnvmapError",
    "InputFileError",
    "OutputFileError",
    "UsageError",
    "__version__",
    "convert",
    "export",
    "load",
    "metrics",
    "prefilter",
    "projections",
    "sample",
    "save",
    "sh",
    "shade",
    "shading",
    "statistics",
    "tonemap",
]
