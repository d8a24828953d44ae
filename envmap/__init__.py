"""envmap — light probes and environment maps.

Public API::

    import envmap
    em = envmap.load("probe.exr")                 # EnvMap (pixels + projection + meta)
    cube = envmap.convert(em, "cubemap", size=512, filter="area")
    envmap.save(cube, "probe_cube.exr", layout="hcross")

Frame: right-handed, +Y up, forward F = +Z (``docs/conventions.md``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .errors import EnvmapError, InputFileError, OutputFileError, UsageError

if TYPE_CHECKING:
    from .envmap import EnvMap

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


#: subpackages loaded on first attribute access: ``import envmap`` imports neither numpy
#: nor any algorithm (issue 18; ``tests/test_lazy_imports.py``)
_SUBPACKAGES = (
    "projections",
    "sampling",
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
#: curated functions (and the EnvMap class) of those subpackages: name → (module, attribute)
_FUNCTIONS = {
    "EnvMap": (".envmap", "EnvMap"),
    "convert": (".sampling.resample", "convert"),
    "sample": (".sampling.resample", "sample"),
    "sh": (".prefilter.sh", "sh_project"),
    "shade": (".shading.render", "render"),
    "statistics": (".hdr.stats", "statistics"),
    "tonemap": (".hdr.tonemap", "tonemap"),
}
#: curated registries: name → (module, attribute)
_VALUES = {"FILTERS": (".sampling.filters", "FILTERS")}


def __getattr__(name: str) -> Any:
    # heavy subpackages load on first use: ``envmap.prefilter(em, ...)`` builds a MipChain
    import importlib

    if name in _SUBPACKAGES:
        return importlib.import_module(f".{name}", __name__)
    if name in _FUNCTIONS or name in _VALUES:
        module, attr = _FUNCTIONS.get(name) or _VALUES[name]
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
