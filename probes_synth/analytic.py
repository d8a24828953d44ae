"""Analytic test environments and texel-average rendering into any projection.

The core's ground truth: a radiance function ``L(d)`` known in closed form at every
direction, rendered directly into a projection as **texel averages** (stratified
supersampling of each texel's footprint, weighted by the projection's solid-angle
density, so each texel holds ``(1/Ω) ∫_texel L dω`` up to the sampling error).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from envmap import EnvMap, projections
from envmap.geometry import normalize
from envmap.projections.base import Projection

Radiance = Callable[[NDArray[np.float64]], NDArray[np.float64]]


@dataclass(frozen=True)
class Patch:
    """A coloured spherical cap: centre direction, angular radius (degrees), RGB."""

    centre: tuple[float, float, float]
    radius_deg: float
    rgb: tuple[float, float, float]


@dataclass(frozen=True)
class SkySunPatches:
    """Analytic sky + sun + coloured patches (the core demo / test probe).

    Sky: a smooth vertical gradient from ``horizon`` (y = 0) to ``zenith`` (y = 1),
    a darker ``ground`` below with a soft transition; sun: a uniform disk of angular
    radius ``sun_radius_deg`` and radiance ``sun_rgb`` about ``sun_dir``; patches:
    uniform caps with hard edges at the six axis directions (orientation checks).
    All values are linear Rec. 709 radiance.
    """

    zenith: tuple[float, float, float] = (0.25, 0.45, 1.0)
    horizon: tuple[float, float, float] = (0.9, 0.85, 0.8)
    ground: tuple[float, float, float] = (0.18, 0.15, 0.12)
    sun_dir: tuple[float, float, float] = (0.35, 0.6, 0.55)
    sun_radius_deg: float = 3.0
    sun_rgb: tuple[float, float, float] = (60.0, 55.0, 45.0)
    patches: tuple[Patch, ...] = (
        Patch((1, 0, 0), 12.0, (1.0, 0.1, 0.1)),
        Patch((-1, 0, 0), 12.0, (0.1, 1.0, 0.1)),
        Patch((0, 0, 1), 12.0, (0.1, 0.1, 1.0)),
        Patch((0, 0, -1), 12.0, (1.0, 1.0, 0.1)),
        Patch((0, 1, 0), 10.0, (1.0, 0.1, 1.0)),
        Patch((0, -1, 0), 10.0, (0.1, 1.0, 1.0)),
    )

    def __call__(self, d: ArrayLike) -> NDArray[np.float64]:
        """Radiance ``(..., 3)`` arriving from unit directions ``d (..., 3)``."""
        d = normalize(np.asarray(d, dtype=np.float64))
        y = d[..., 1:2]
        z, h, g = (
            np.asarray(c, dtype=np.float64) for c in (self.zenith, self.horizon, self.ground)
        )
        t = np.clip(y, 0.0, 1.0)
        sky = h + (z - h) * np.sqrt(t)
        # soft transition below the horizon (smooth over 0 > y > −0.1)
        s = np.clip(-y / 0.1, 0.0, 1.0)
        s = s * s * (3 - 2 * s)
        out = sky * (1 - s) + g * s
        if self.sun_radius_deg > 0:
            sd = normalize(np.asarray(self.sun_dir, dtype=np.float64))
            cos_sun = np.cos(np.radians(self.sun_radius_deg))
            out = np.where((d @ sd)[..., None] >= cos_sun, np.asarray(self.sun_rgb), out)
        for p in self.patches:
            c = normalize(np.asarray(p.centre, dtype=np.float64))
            inside = (d @ c)[..., None] >= np.cos(np.radians(p.radius_deg))
            out = np.where(inside, np.asarray(p.rgb), out)
        return out

    def flux(self) -> NDArray[np.float64]:
        """∫ L dω per channel by dense quadrature (independent of any projection)."""
        return integrate_sphere(self)


def integrate_sphere(fn: Radiance, size: int = 2048) -> NDArray[np.float64]:
    """∫ fn dω over the sphere with a ``n × 2n`` midpoint rule in (cos θ, φ), ``n = size``
    (equal-area cells; error O(1/n) at hard edges)."""
    n = int(size)
    mu = 1.0 - (np.arange(n) + 0.5) * (2.0 / n)
    phi = (np.arange(2 * n) + 0.5) * (np.pi / n)
    acc = 0.0
    for row in np.array_split(np.arange(n), 16):
        m = mu[row][:, None]
        s = np.sqrt(1 - m * m)
        d = np.stack(np.broadcast_arrays(s * np.cos(phi), m, s * np.sin(phi)), axis=-1)
        acc = acc + fn(d).sum(axis=(0, 1))
    return acc * (4.0 * np.pi / (2 * n * n))


def radiance(fn: Radiance, dirs: ArrayLike, chunk: int = 1 << 18) -> NDArray[np.float64]:
    """Radiance of an analytic environment at given directions.

    The direction-level entry point of the analytic scenes (:class:`SkySunPatches`, or
    any ``fn``): what :func:`render` and independent renderers (the tests' geometry
    oracle) evaluate at their own texel sample directions.

    Parameters
    ----------
    fn : callable
        Radiance of unit directions ``(..., 3)`` → ``(..., C)``.
    dirs : (..., 3) array_like
        Unit directions (world frame, +Y up, F = +Z), in chunks of ``chunk`` rows.

    Returns
    -------
    (..., C) ndarray, float64
    """
    d = np.asarray(dirs, dtype=np.float64)
    flat = d.reshape(-1, 3)
    vals = [np.asarray(fn(flat[i : i + chunk]), np.float64) for i in range(0, flat.shape[0], chunk)]
    out = np.concatenate(vals, axis=0) if vals else np.zeros((0, 1))
    return out.reshape(d.shape[:-1] + out.shape[-1:])


def render(
    fn: Radiance,
    to: str | Projection,
    size: int,
    samples_per_axis: int = 8,
    rotation: ArrayLike | None = None,
    chunk: int = 1 << 18,
) -> EnvMap:
    """Render ``fn`` into projection ``to`` at ``size`` as texel averages.

    Parameters
    ----------
    fn : callable
        Radiance of unit directions ``(..., 3)`` → ``(..., C)``.
    to : str or Projection
        Target projection.
    size : int
        Target height in texels (as :func:`envmap.convert`).
    samples_per_axis : int
        ``K``: samples per texel axis, ``K²`` stratified samples per texel in total
        (regular grid), each
        weighted by the solid-angle density ``dω/(du dv)`` at its position, so the
        texel gets its solid-angle average; samples outside the valid domain get
        weight 0 (a disk rim texel averages its part inside the disk).
    rotation : (3, 3) array, optional
        Content rotation: the map holds ``fn(Q⁻¹ d)``.
    """
    proj = projections.get(to)
    shape = proj.check_shape(proj.shape(size))
    uv0 = proj.texel_uv(shape).reshape(-1, 2)
    gh, gw = proj.uv_grid_shape(shape)
    k = samples_per_axis
    offs = (np.arange(k) + 0.5) / k - 0.5
    q = None if rotation is None else np.asarray(rotation, dtype=np.float64)
    acc = None
    wsum = np.zeros(uv0.shape[0])
    for oy in offs:
        for ox in offs:
            uv = uv0 + np.array([ox / gw, oy / gh])
            d, valid = proj.uv_to_dir(uv)
            w = np.where(valid, proj.uv_density(uv), 0.0)
            if q is not None:
                d = d @ q
            vals = radiance(fn, d, chunk)
            acc = vals * w[:, None] if acc is None else acc + vals * w[:, None]
            wsum += w
    with np.errstate(invalid="ignore", divide="ignore"):
        px = np.where(wsum[:, None] > 0, acc / wsum[:, None], 0.0)
    px = np.where(proj.valid_mask(shape).reshape(-1, 1), px, 0.0)
    return EnvMap(px.reshape(shape + (px.shape[-1],)), proj, {"provenance": ("synthetic",)})


DEFAULT_PROBE = SkySunPatches()
