"""Exposure and white balance of linear maps (split from :mod:`envmap.hdr.colour`).

White balance adapts a chosen white — the solid-angle weighted mean of a region, or a
correlated colour temperature on the Planckian locus — to the colour space's white
point with a von Kries transform (Bradford by default, colour-science, imported lazily).

References
----------
Lam (1985) / Lindbloom, *Bradford chromatic adaptation*.  Kang et al. (2002), *Design of
advanced color temperature control system for HDTV applications*, J. Korean Phys. Soc.
41 (the Planckian locus approximation used for ``temperature``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..envmap import EnvMap
from ..errors import UsageError
from .colour import _apply_matrix, _check_transform, _colour, _prov, colour_space_of


def region_mask(em: EnvMap, direction: ArrayLike, radius_deg: float) -> NDArray[np.bool_]:
    """Valid texels within ``radius_deg`` of ``direction`` (world frame, like
    :func:`envmap.prefilter.sun.extract_sun`), image shape."""
    d = np.asarray(direction, dtype=np.float64).reshape(-1)
    n = float(np.linalg.norm(d)) if d.size == 3 else 0.0
    if not n > 0 or not np.isfinite(n):
        raise UsageError(f"region direction must be a non-zero 3-vector, got {d.tolist()!r}")
    if not 0 < float(radius_deg) <= 180:
        raise UsageError(f"region radius must be in (0, 180] degrees, got {radius_deg}")
    local = em.world_from_probe.T @ (d / n)  # world → map frame
    cos = em.directions() @ local
    return em.valid & (cos >= math.cos(math.radians(float(radius_deg))))


def _region(em: EnvMap, region: Any) -> NDArray[np.bool_]:
    if region is None:
        return em.valid
    if isinstance(region, np.ndarray) and region.dtype == bool:
        if region.shape != em.shape:
            raise UsageError(f"region mask has shape {region.shape}, the map {em.shape}")
        return region & em.valid
    if isinstance(region, (tuple, list)) and len(region) == 2:
        return region_mask(em, region[0], region[1])
    raise UsageError("region must be None, (direction, radius_deg) or a boolean mask")


def white_balance(
    em: EnvMap,
    *,
    region: Any = None,
    temperature: float | None = None,
    adaptation: str = "Bradford",
) -> EnvMap:
    """Neutralise a white: the mean colour of a region, or a colour temperature.

    The white ``W`` (XYZ) is adapted to the space's white point of the same luminance
    with a von Kries transform (Bradford by default, colour-science); after it the
    solid-angle-weighted mean of ``region`` is exactly neutral (R = G = B = its Y).

    Parameters
    ----------
    em : EnvMap
        ≥ 3 channels, in :func:`colour_space_of` ``(em)``.
    region : None, (direction (3,), radius_deg) or bool mask (image shape)
        Texels whose Ω-weighted mean colour is the white: a cone about a world-frame
        direction, or a mask.  ``None`` (and no temperature): the whole map (grey world).
    temperature : float, optional
        Correlated colour temperature (K, 1667 … 25000) of the light to neutralise,
        on the Planckian locus (Kang et al. 2002).  Not with ``region``.
    adaptation : str
        colour-science chromatic adaptation transform.

    Raises
    ------
    UsageError
        Both ``region`` and ``temperature``; an empty region; a region whose mean colour
        has a non-positive channel; a temperature out of range.
    """
    if not isinstance(em, EnvMap):
        raise UsageError(f"white_balance needs an EnvMap, got {type(em).__name__}")
    colour = _colour()
    cs = colour_space_of(em)
    m = cs.matrix_rgb_to_xyz()
    if temperature is not None:
        if region is not None:
            raise UsageError("white_balance takes region or temperature, not both")
        t = float(temperature)
        if not 1667.0 <= t <= 25000.0:
            raise UsageError(f"temperature must be in 1667 … 25000 K, got {temperature}")
        xyz_w = colour.xy_to_XYZ(colour.temperature.CCT_to_xy_Kang2002(t))
        what = f"{t:g} K"
    else:
        mask = _region(em, region)
        if em.channels < 3:
            raise UsageError(f"white balance needs ≥ 3 channels, the map has {em.channels}")
        rgb = em.pixels[..., :3].astype(np.float64)
        w = em.solid_angle * (mask & np.all(np.isfinite(rgb), axis=-1))
        if not np.sum(w) > 0:
            raise UsageError("the white-balance region contains no valid texel")
        mean = np.tensordot(w, rgb, axes=w.ndim) / np.sum(w)
        if not np.all(mean > 0):
            raise UsageError(
                f"the white-balance region's mean colour {mean.tolist()} has a channel ≤ 0"
            )
        xyz_w = m @ mean
        what = f"region mean {np.round(mean, 6).tolist()}"
    xyz_r = colour.xy_to_XYZ(np.asarray(cs.whitepoint)) * xyz_w[1]
    cat = colour.adaptation.matrix_chromatic_adaptation_VonKries(
        xyz_w, xyz_r, _check_transform(adaptation)
    )
    rgb_m = np.linalg.solve(m, cat @ m)
    step = f"white_balance({what}, {adaptation})"
    return _apply_matrix(em, rgb_m, provenance=_prov(em, step))


def expose(em: EnvMap, stops: float) -> EnvMap:
    """Multiply the colour channels by ``2**stops`` (alpha, channel 4 / 2, untouched)."""
    if not isinstance(em, EnvMap):
        raise UsageError(f"expose needs an EnvMap, got {type(em).__name__}")
    s = float(stops)
    if not math.isfinite(s):
        raise UsageError(f"exposure must be a finite number of stops, got {stops}")
    k = 2.0**s
    px = em.pixels.astype(np.float64)
    colour_ch = [i for i in range(em.channels) if i != {2: 1, 4: 3}.get(em.channels)]
    px[..., colour_ch] *= k
    return em.with_pixels(px.astype(np.float32), provenance=_prov(em, f"expose({s:+g} EV)"))


__all__ = ["expose", "region_mask", "white_balance"]
