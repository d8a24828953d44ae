"""The :class:`EnvMap` value: pixels and their projection travel together."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import projections
from .errors import UsageError
from .projections.base import Projection

#: The functions :class:`EnvMap`'s convenience methods delegate to, added by the modules
#: that define them, so that the value never imports the algorithms built on it (they
#: import it: no import cycle, tests/test_import_structure.py).
DELEGATES: dict[str, Callable[..., Any]] = {}
#: the module that adds each delegate, imported on the first call that needs it
#: (``import envmap`` loads no algorithm and not numpy's dependants: issue 18)
DELEGATE_MODULES = {"convert": "envmap.sampling.resample", "repr_png": "envmap.view.notebook"}


def _delegate(name: str) -> Callable[..., Any]:
    """The function of :data:`DELEGATES` called ``name``, its module loaded if needed."""
    if name not in DELEGATES:
        import importlib

        importlib.import_module(DELEGATE_MODULES[name])
    return DELEGATES[name]


#: metadata keys with a defined meaning (others are carried along untouched)
KNOWN_META = {
    "colorspace": "colour space of the pixel values (default 'lin_rec709')",
    "world_from_probe": "3×3 rotation Q (to world): L_world(d) = L_map(Q⁻¹ d)",
    "scale": "multiplier that turns pixel values into radiance units",
    "provenance": "list of strings, one per processing step",
    "source": "path of the file the map was read from",
    "convention": "pixel/orientation convention the file was read with",
    "layout": "cube layout the file was read from",
}


class EnvMap:
    """An immutable environment map.

    Parameters
    ----------
    pixels : array_like
        ``(H, W, C)`` for single-image projections, ``(6, N, N, C)`` for ``cubemap``
        (faces +X, −X, +Y, −Y, +Z, −Z); a missing channel axis is added (C = 1).
        Stored as read-only float32; any channel count (alpha included).
    projection : str or Projection
        A registered projection name or instance.
    meta : mapping, optional
        Metadata; see :data:`KNOWN_META`.  ``world_from_probe`` is stored as a 3×3
        tuple of tuples.

    Notes
    -----
    Nothing mutates an ``EnvMap``: methods return new values.  Radiance is in whatever
    linear units the pixels carry (``meta['scale']`` converts them).
    """

    __slots__ = ("_pixels", "_projection", "_meta", "_derived")

    def __init__(
        self,
        pixels: ArrayLike,
        projection: str | Projection,
        meta: Mapping[str, Any] | None = None,
    ) -> None:
        proj = projections.get(projection)
        arr = np.asarray(pixels)
        if arr.dtype.kind not in "fiub":
            raise UsageError(f"EnvMap pixels must be numeric, got dtype {arr.dtype}")
        if arr.ndim == proj.image_ndim:
            arr = arr[..., None]
        if arr.ndim != proj.image_ndim + 1:
            raise UsageError(
                f"{proj.name}: pixels of shape {arr.shape} need {proj.image_ndim} image axes "
                "and a channel axis"
            )
        proj.check_shape(arr.shape[:-1])
        if arr.shape[-1] < 1:
            raise UsageError("EnvMap pixels have no channels")
        if arr.dtype == np.float32 and not arr.flags.writeable and arr.flags.c_contiguous:
            out = arr  # already an immutable float32 array: share it
        else:
            out = np.array(arr, dtype=np.float32, order="C", copy=True)
            out.setflags(write=False)
        md = dict(meta or {})
        if "world_from_probe" in md and md["world_from_probe"] is not None:
            q = np.asarray(md["world_from_probe"], dtype=np.float64)
            if q.shape != (3, 3):
                raise UsageError(f"world_from_probe must be 3×3, got shape {q.shape}")
            md["world_from_probe"] = tuple(tuple(float(x) for x in row) for row in q)
        if "provenance" in md:
            md["provenance"] = tuple(md["provenance"])
        self._pixels = out
        self._projection = proj
        self._meta = MappingProxyType(md)
        self._derived: dict[Any, Any] = {}  # caches of values derived from the pixels

    def derived(self, key: Any, make: Any) -> Any:
        """Internal cache of values computed from the (immutable) pixels, e.g. sampling
        atlases; ``make()`` is called on a miss.  Only the most recent few are kept."""
        v = self._derived.get(key)
        if v is None:
            v = make()
            if len(self._derived) >= 12:
                self._derived.pop(next(iter(self._derived)))
            self._derived[key] = v
        return v

    def derived_keys(self) -> tuple:
        """The keys of :meth:`derived` values held now."""
        return tuple(self._derived)

    # -- read-only properties ------------------------------------------------------------
    @property
    def pixels(self) -> NDArray[np.float32]:
        """Read-only float32 pixels ``(..., C)``."""
        return self._pixels

    @property
    def projection(self) -> Projection:
        return self._projection

    @property
    def meta(self) -> Mapping[str, Any]:
        return self._meta

    @property
    def shape(self) -> tuple[int, ...]:
        """Image shape without the channel axis (``(H, W)`` or ``(6, N, N)``)."""
        return tuple(self._pixels.shape[:-1])

    @property
    def channels(self) -> int:
        return int(self._pixels.shape[-1])

    @property
    def size(self) -> int:
        """Height in texels (cube: face size), the ``size`` of :func:`envmap.convert`."""
        return self._projection.size_of(self.shape)

    @property
    def solid_angle(self) -> NDArray[np.float64]:
        """Exact texel solid angles (sr), image shape, float64."""
        return self._projection.texel_solid_angle(self.shape)

    @property
    def valid(self) -> NDArray[np.bool_]:
        return self._projection.valid_mask(self.shape)

    def directions(self, dtype: type = np.float64) -> NDArray[np.floating]:
        """Texel-centre directions in the map frame, ``shape + (3,)``."""
        return self._projection.texel_dirs(self.shape, dtype)[0]

    @property
    def world_from_probe(self) -> NDArray[np.float64]:
        q = self._meta.get("world_from_probe")
        return np.eye(3) if q is None else np.array(q, dtype=np.float64)

    @property
    def colorspace(self) -> str:
        return str(self._meta.get("colorspace", "lin_rec709"))

    # -- derived values ------------------------------------------------------------------
    def with_pixels(self, pixels: ArrayLike, **meta: Any) -> EnvMap:
        """Same projection and metadata (updated by ``meta``), new pixels."""
        md = dict(self._meta)
        md.update(meta)
        return EnvMap(pixels, self._projection, md)

    def with_meta(self, **meta: Any) -> EnvMap:
        """Same pixels (shared, not copied), metadata updated; ``None`` removes a key."""
        md = dict(self._meta)
        for k, v in meta.items():
            if v is None:
                md.pop(k, None)
            else:
                md[k] = v
        return EnvMap(self._pixels, self._projection, md)

    def add_provenance(self, step: str) -> EnvMap:
        return self.with_meta(provenance=tuple(self._meta.get("provenance", ())) + (step,))

    def to(self, to: str | Projection, **kwargs: Any) -> EnvMap:
        """Shorthand for :func:`envmap.convert` ``(self, to, **kwargs)`` (``to``: the
        target projection)."""
        return _delegate("convert")(self, to, **kwargs)

    def flux(self) -> NDArray[np.float64]:
        """``Σ Ω_i L_i`` per channel over valid texels (≈ ∫ L dω), float64
        (:func:`envmap.metrics.flux`)."""
        w = self.solid_angle * self.valid
        p = np.nan_to_num(self.pixels.astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        return np.tensordot(w, p, axes=w.ndim)

    def _repr_png_(self) -> tuple[bytes, dict[str, Any]]:
        """Notebook display: a small tone-mapped PNG and its alt text
        (:func:`envmap.view.notebook.envmap_repr_png`, loaded on first display)."""
        return _delegate("repr_png")(self)

    def __repr__(self) -> str:
        return (
            f"EnvMap({self._projection.name}, shape={self.shape}, channels={self.channels}, "
            f"colorspace={self.colorspace!r})"
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, EnvMap):
            return NotImplemented
        return (
            self._projection == other._projection
            and self._pixels.shape == other._pixels.shape
            and bool(np.array_equal(self._pixels, other._pixels, equal_nan=True))
            and dict(self._meta) == dict(other._meta)
        )

    __hash__ = None  # type: ignore[assignment]


def _wrap_owned(pixels: np.ndarray, projection: Projection, meta: Mapping[str, Any]) -> EnvMap:
    """Internal: an EnvMap around a freshly made float32 C-contiguous array that nobody
    else holds (no copy; the array is frozen)."""
    pixels.setflags(write=False)
    return EnvMap(pixels, projection, meta)
