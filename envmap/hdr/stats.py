"""Statistics of an environment map, all weighted by texel solid angle.

Texels count by their exact solid angle Ω (``em.solid_angle``, docs/conventions.md §2), never
one each: a lat-long's polar rows are tiny, a cube's face corners small.  Statistics run
over the *usable* texels: valid (inside the projection's domain) with every channel
finite; the non-finite and negative values are counted separately.

Luminance ``Y = w · RGB``: Rec. 709 weights (0.2126, 0.7152, 0.0722) for linear Rec. 709
maps (the default), the Y row of the RGB→XYZ matrix for other colour spaces
(:mod:`envmap.hdr.colour`); a one-channel map is its own luminance.

Percentiles are of the Ω-weighted distribution (:func:`weighted_percentiles`: the share
of the sphere's solid angle with a smaller value).  The dynamic range is robust —
``log2(p99.9 / p0.1)`` of the positive luminance — with the raw ``log2(max / min)`` of
the positive luminance beside it.  The sun (the brightest compact region) is found by
:func:`envmap.prefilter.sun.extract_sun`; :func:`sun_statistics` describes it.

:func:`statistics` returns all of it as a JSON-ready dict; the keys are documented in
``docs/colour.md``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..envmap import EnvMap
from ..errors import UsageError
from ..metrics import REC709_Y, flux

F64 = NDArray[np.float64]

#: percentiles of luminance reported by :func:`statistics` (key "p1" … "p99.9")
PERCENTILES = (1.0, 50.0, 99.0, 99.9)
#: the robust dynamic range is log2 of the ratio of these percentiles of positive Y
ROBUST_RANGE = (0.1, 99.9)


def weighted_percentiles(values: ArrayLike, weights: ArrayLike, q: Sequence[float]) -> F64:
    """Percentiles of ``values`` under ``weights`` (e.g. texel solid angles).

    Each value stands for its weight: the sorted values sit at the midpoints of their
    cumulative weight, ``c_k = (Σ_{j<k} w_j + w_k / 2) / Σ w``, and the ``p``-th
    percentile is the linear interpolation at ``p / 100`` (constant beyond the first
    and last midpoints).  With equal weights this is the Hazen plotting position.

    Parameters
    ----------
    values, weights : array_like
        Same shape; weights ≥ 0, not all 0.
    q : sequence of float
        Percentiles in [0, 100].

    Returns
    -------
    ndarray (len(q),) float64
    """
    qq = np.asarray(q, dtype=np.float64)
    if np.shape(values) != np.shape(weights):
        raise UsageError(
            f"values and weights differ in shape: {np.shape(values)} vs {np.shape(weights)}"
        )
    if np.any(qq < 0) or np.any(qq > 100):
        raise UsageError(f"percentiles must be in [0, 100], got {qq.tolist()}")
    v, w = _sort_weighted(values, weights)
    if v.size == 0:
        raise UsageError("weighted percentiles need at least one positive weight")
    return _interp_sorted(v, w, qq)


def _sort_weighted(values: ArrayLike, weights: ArrayLike) -> tuple[F64, F64]:
    """Values with positive weight, sorted, and their weights (float64, 1-D)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    w = np.asarray(weights, dtype=np.float64).ravel()
    keep = w > 0
    v, w = v[keep], w[keep]
    order = np.argsort(v)
    return v[order], w[order]


def _interp_sorted(v: F64, w: F64, q: ArrayLike) -> F64:
    """:func:`weighted_percentiles` of already sorted values (non-empty)."""
    c = (np.cumsum(w) - 0.5 * w) / np.sum(w)
    return np.interp(np.asarray(q, dtype=np.float64) / 100.0, c, v)


def luminance_weights(em: EnvMap) -> F64:
    """``(3,)`` weights of Y for ``em``'s colour space (Rec. 709 unless meta says
    otherwise; an unknown colour space name falls back to Rec. 709)."""
    from .colour import colour_space_of  # colour-science only for other spaces

    try:
        cs = colour_space_of(em)
    except UsageError:
        return REC709_Y.astype(np.float64)
    if cs.name == "lin_rec709":
        return REC709_Y.astype(np.float64)
    return cs.luminance_weights()


def luminance_map(em: EnvMap, weights: ArrayLike | None = None) -> F64:
    """Luminance, image shape, float64 (non-finite values → 0); see the module doc."""
    px = np.nan_to_num(em.pixels.astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    if em.channels < 3:
        return px[..., 0]
    w = luminance_weights(em) if weights is None else np.asarray(weights, dtype=np.float64)
    return px[..., :3] @ w


def usable_mask(em: EnvMap) -> NDArray[np.bool_]:
    """Valid texels whose channels are all finite, image shape."""
    return em.valid & np.all(np.isfinite(em.pixels), axis=-1)


def dynamic_range(y: ArrayLike, omega: ArrayLike) -> dict[str, float | None]:
    """Dynamic range of luminance ``y`` with texel weights ``omega`` (0 = not counted).

    Returns
    -------
    dict
        ``stops`` = log2(p99.9 / p0.1) of the Ω-weighted positive luminance,
        ``stops_raw`` = log2(max / min) of the positive luminance, ``low`` / ``high`` the
        two percentiles, ``positive_share`` the share of Ω with Y > 0.  ``None`` values
        when no texel is positive.
    """
    return _range_sorted(*_sort_weighted(y, omega))


def _range_sorted(v: F64, w: F64) -> dict[str, float | None]:
    """:func:`dynamic_range` of sorted values: the positive ones are a suffix."""
    i0 = int(np.searchsorted(v, 0.0, side="right"))
    total = float(np.sum(w))
    if i0 == v.size:
        return {"stops": None, "stops_raw": None, "low": None, "high": None, "positive_share": 0}
    vp, wp = v[i0:], w[i0:]
    lo, hi = _interp_sorted(vp, wp, ROBUST_RANGE)
    return {
        "stops": float(math.log2(hi / lo)),
        "stops_raw": float(math.log2(vp[-1] / vp[0])),
        "low": float(lo),
        "high": float(hi),
        "positive_share": float(np.sum(wp) / total),
    }


def sun_statistics(em: EnvMap, **extract_options: Any) -> dict[str, Any] | None:
    """The brightest compact region (:func:`~envmap.prefilter.sun.extract_sun`), or None.

    Returns
    -------
    dict or None
        ``direction`` (world frame, unit), ``elevation_deg`` (above the horizontal
        plane, +Y up), ``angular_radius_deg`` — radius of the uniform disk that has the
        peak's excess luminance and carries the region's excess flux,
        ``Ω_eq = Φ_Y / (Y_peak − Y_fill)``: exact for a disk wider than a texel, an upper
        bound when it is smaller — ``region_radius_deg`` (the cap of the region's solid
        angle), ``solid_angle_sr`` (of the region), ``flux`` (the light's excess flux per
        channel) and ``flux_share`` (its luminance flux over the map's).
    """
    from ..prefilter.sun import extract_sun

    light, residual = extract_sun(em, **extract_options)
    if light is None:
        return None
    wy = luminance_weights(em)
    y = luminance_map(em, wy) * em.valid
    k = np.unravel_index(int(np.argmax(y)), y.shape)
    y_fill = float(luminance_map(residual, wy)[k])
    phi = light.irradiance()
    phi_y = float(phi[:3] @ wy) if phi.size >= 3 else float(phi[0])
    total = float(np.sum(em.solid_angle * usable_mask(em) * y))
    excess_peak = float(y[k]) - y_fill
    omega_eq = min(phi_y / excess_peak, light.solid_angle) if excess_peak > 0 else 0.0

    def cap_radius(omega: float) -> float:
        return math.degrees(math.acos(max(-1.0, 1.0 - omega / (2 * math.pi))))

    d = light.direction
    return {
        "direction": [float(x) for x in d],
        "elevation_deg": math.degrees(math.asin(max(-1.0, min(1.0, float(d[1]))))),
        "angular_radius_deg": cap_radius(omega_eq),
        "region_radius_deg": cap_radius(light.solid_angle),
        "solid_angle_sr": light.solid_angle,
        "flux": [float(x) for x in phi],
        "flux_share": phi_y / total if total > 0 else None,
    }


def _pkey(p: float) -> str:
    return f"p{p:g}"


def statistics(em: EnvMap, *, sun: bool = True) -> dict[str, Any]:
    """Solid-angle-weighted statistics of a map, JSON-serialisable.

    Parameters
    ----------
    em : EnvMap
    sun : bool
        Also detect the sun (:func:`sun_statistics`); ``False`` leaves ``sun`` None.

    Returns
    -------
    dict
        Keys (``docs/colour.md``): ``mean``, ``min``, ``max`` (per channel, over usable
        texels; mean Ω-weighted); ``luminance`` {``mean``, ``min``, ``max``,
        ``percentiles`` {p1, p50, p99, p99.9}, ``weights``}; ``dynamic_range``
        (:func:`dynamic_range`); ``flux`` (per channel, Σ Ω L, non-finite as 0);
        ``flux_luminance``; ``solid_angle_sr`` (usable texels); ``nonfinite_count`` and
        ``negative_count`` (values among valid texels); ``sun`` (dict or None).
    """
    if not isinstance(em, EnvMap):
        raise UsageError(f"statistics needs an EnvMap, got {type(em).__name__}")
    px = em.pixels
    valid = em.valid
    finite = np.isfinite(px)
    use = valid & np.all(finite, axis=-1)
    om = em.solid_angle * use
    wy = luminance_weights(em)
    y = luminance_map(em, wy)
    n_use = int(np.count_nonzero(use))
    sw = float(np.sum(om))
    out: dict[str, Any] = {
        "channels": em.channels,
        "usable_texels": n_use,
        "solid_angle_sr": sw,
        "nonfinite_count": int(np.count_nonzero(~finite[valid])),
        "negative_count": int(np.count_nonzero(np.where(finite, px, 0.0)[valid] < 0)),
        "flux": [float(f) for f in flux(em)],
        "flux_luminance": float(np.sum(om * y)),
    }
    if n_use == 0 or not sw > 0:
        none_c = [None] * em.channels
        out.update(mean=none_c, min=none_c, max=none_c, sun=None)
        out["luminance"] = {
            "mean": None,
            "min": None,
            "max": None,
            "percentiles": {_pkey(p): None for p in PERCENTILES},
            "weights": wy.tolist(),
        }
        out["dynamic_range"] = dynamic_range(y, om)
        return out
    pu = px[use]
    ys, ws = _sort_weighted(y[use], em.solid_angle[use])  # one sort for all percentiles
    p0 = np.where(use[..., None], px, np.float32(0.0))
    out["mean"] = (np.tensordot(om, p0, axes=om.ndim) / sw).tolist()  # float64 sums
    out["min"] = [float(x) for x in pu.min(axis=0)]
    out["max"] = [float(x) for x in pu.max(axis=0)]
    pct = _interp_sorted(ys, ws, PERCENTILES)
    out["luminance"] = {
        "mean": float(np.sum(om * y) / sw),
        "min": float(ys[0]),
        "max": float(ys[-1]),
        "percentiles": {_pkey(p): float(v) for p, v in zip(PERCENTILES, pct, strict=True)},
        "weights": wy.tolist(),
    }
    out["dynamic_range"] = _range_sorted(ys, ws)
    out["sun"] = sun_statistics(em) if sun else None
    return out


__all__ = [
    "PERCENTILES",
    "ROBUST_RANGE",
    "dynamic_range",
    "luminance_map",
    "luminance_weights",
    "statistics",
    "sun_statistics",
    "usable_mask",
    "weighted_percentiles",
]
