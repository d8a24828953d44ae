"""Error metrics of docs/conventions.md §6 (solid-angle weighted, over valid texels)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import UsageError

if TYPE_CHECKING:
    from .envmap import EnvMap

REC709_Y = np.array([0.2126, 0.7152, 0.0722])


def luminance(pixels: ArrayLike) -> NDArray[np.float64]:
    """Rec. 709 luminance ``Y`` of linear RGB ``(..., 3+)``; one channel passes through."""
    p = np.asarray(pixels, dtype=np.float64)
    if p.shape[-1] >= 3:
        return p[..., :3] @ REC709_Y
    return p[..., 0]


def _weights(em: EnvMap) -> NDArray[np.float64]:
    return em.solid_angle * em.valid


def flux(em: EnvMap) -> NDArray[np.float64]:
    """``Φ = Σ Ω_i L_i`` per channel over valid texels (float64, sr · radiance;
    :meth:`EnvMap.flux`, non-finite texels count 0)."""
    return em.flux()


def _pair(a: EnvMap, b: EnvMap) -> tuple[NDArray, NDArray, NDArray]:
    if a.projection != b.projection or a.shape != b.shape:
        raise UsageError(
            f"metrics need maps on the same grid: {a.projection.name}{a.shape} vs "
            f"{b.projection.name}{b.shape}"
        )
    w = _weights(a) * b.valid
    return w, a.pixels.astype(np.float64), b.pixels.astype(np.float64)


def rel_rmse(a: EnvMap | ArrayLike, b: EnvMap | ArrayLike, weights: ArrayLike | None = None):
    """Solid-angle-weighted relative RMSE ``sqrt(Σ Ω (A−B)² / Σ Ω B²)`` per channel.

    ``a`` and ``b`` are maps on the same grid, or arrays with explicit ``weights``
    (image shape).  Returns ``(C,)`` float64.
    """
    from .envmap import EnvMap

    if isinstance(a, EnvMap) and isinstance(b, EnvMap):
        w, pa, pb = _pair(a, b)
    else:
        if weights is None:
            raise UsageError("rel_rmse on arrays needs weights (texel solid angles)")
        w = np.asarray(weights, dtype=np.float64)
        pa = np.asarray(a, dtype=np.float64)
        pb = np.asarray(b, dtype=np.float64)
    num = np.tensordot(w, (pa - pb) ** 2, axes=w.ndim)
    den = np.tensordot(w, pb**2, axes=w.ndim)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.sqrt(num / den)


def rel_rmse_luminance(a: EnvMap, b: EnvMap) -> float:
    """:func:`rel_rmse` on Rec. 709 luminance."""
    w, pa, pb = _pair(a, b)
    ya, yb = luminance(pa), luminance(pb)
    return float(np.sqrt(np.sum(w * (ya - yb) ** 2) / np.sum(w * yb**2)))


def flux_error(a: EnvMap, b: EnvMap) -> NDArray[np.float64]:
    """``|Φ_A − Φ_B| / |Φ_B|`` per channel (grids may differ)."""
    fa, fb = flux(a), flux(b)
    return np.abs(fa - fb) / np.abs(fb)


def srgb_encode(c: ArrayLike) -> NDArray[np.float64]:
    """IEC 61966-2-1 transfer function (docs/conventions.md §6.3)."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(np.maximum(c, 0), 1 / 2.4) - 0.055)


def srgb_decode(c: ArrayLike) -> NDArray[np.float64]:
    """Inverse of :func:`srgb_encode`."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, np.power((np.maximum(c, 0) + 0.055) / 1.055, 2.4))


def psnr(a: EnvMap, b: EnvMap, ev: float = 0.0, bits8: bool = False) -> float:
    """PSNR (dB) of tone-mapped LDR ``sRGB(clamp(2^EV x, 0, 1))`` over valid texels."""
    _, pa, pb = _pair(a, b)
    v = a.valid & b.valid

    def t(x: NDArray) -> NDArray:
        y = srgb_encode(np.clip(x * 2.0**ev, 0.0, 1.0))
        return np.round(255 * y) / 255 if bits8 else y

    mse = float(np.mean((t(pa[v]) - t(pb[v])) ** 2))
    return float("inf") if mse == 0 else 10.0 * np.log10(1.0 / mse)


def peak_direction(em: EnvMap) -> NDArray[np.float64]:
    """Peak direction ``normalize(Σ_S Ω Y d)`` over the connected texels around the
    arg-max with ``Y ≥ ½ max Y`` (docs/conventions.md §6.4; connectivity in image space)."""
    from scipy import ndimage

    y = luminance(em.pixels) * em.valid
    y = np.nan_to_num(y, nan=0.0)
    k = np.unravel_index(int(np.argmax(y)), y.shape)
    lab, _ = ndimage.label(y >= 0.5 * y[k])
    s = lab == lab[k]
    w = (em.solid_angle * y * s)[..., None]
    c = np.sum(w * em.directions(), axis=tuple(range(y.ndim)))
    return c / np.linalg.norm(c)


def peak_angle_error(a: EnvMap, b: EnvMap) -> float:
    """Angle in degrees between the peak directions of two maps (any grids)."""
    from .geometry import angle_between

    return float(np.degrees(angle_between(peak_direction(a), peak_direction(b))))
