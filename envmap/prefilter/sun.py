"""Sun extraction: split a bright, compact source out of a map as a directional light.

A sun 10⁵ × brighter than the sky makes a low-order SH expansion ring (negative
irradiance away from the sun) and aliases narrow prefiltering lobes.
:func:`extract_sun` removes the brightest compact region and returns it as a
:class:`DirectionalLight` plus a *residual* map whose region is filled with the sky
around it; :func:`irradiance_with_sun` adds the light back analytically to the SH
irradiance of the residual.

Region rule
-----------
With ``Y`` the Rec. 709 luminance over valid texels and ``k`` its arg-max, the
candidate texels are ``Y ≥ threshold · Y[k]``.  Candidates are grouped into connected
components in image space (:func:`scipy.ndimage.label`, 4-connectivity per face); the
region is the union of every component that has at least one texel within
``merge_angle`` of the peak texel's direction.  The angular test stitches the pieces
of a source that straddles the lat-long u-seam, the poles, or a cube-face edge.
``merge_angle`` defaults to 3 × the largest angle between the peak texel and its image
neighbours.

Flux bookkeeping
----------------
The region's texels are replaced in the residual by the solid-angle-weighted mean
``F`` of a ring of valid texels outside the region (angles from the region centroid
between the region's angular radius and that radius + 2 texels).  The light carries the
excess ``Φ_light = Σ_region Ω (L − F)``, so
``Φ_light + Φ_residual_region = Φ_original_region`` exactly (up to float32 storage of
the residual pixels).  The light (:class:`envmap.lights.DirectionalLight`, the same
type a shading scene uses) has ``solid_angle = Ω_region`` and ``C_L = Φ_light/π``, so
``irradiance() = Φ_light`` and ``radiance = Φ_light / Ω_region`` is the mean excess
radiance over the region.

Directions are in the world frame (``meta['world_from_probe']`` applied), like
:func:`envmap.prefilter.sh_project`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..envmap import EnvMap
from ..errors import UsageError
from ..lights import DirectionalLight
from ..metrics import luminance
from .sh import SH, sh_to_diffuse

F64 = NDArray[np.float64]

__all__ = ["DirectionalLight", "extract_sun", "irradiance_with_sun"]


def _image_axes(y: NDArray) -> tuple[int, int]:
    return (y.ndim - 2, y.ndim - 1)


def _texel_angle(dirs: F64, k: tuple[int, ...]) -> float:
    """Largest angle between the texel ``k`` and its image neighbours (radians)."""
    d0 = dirs[k]
    best = 0.0
    shape = dirs.shape[:-1]
    for ax in _image_axes(dirs[..., 0]):
        for step in (-1, 1):
            j = list(k)
            j[ax] += step
            if 0 <= j[ax] < shape[ax]:
                c = float(np.clip(dirs[tuple(j)] @ d0, -1.0, 1.0))
                best = max(best, math.acos(c))
    return best if best > 0 else math.sqrt(4 * math.pi / np.prod(shape))


def extract_sun(
    em: EnvMap,
    *,
    threshold: float = 0.01,
    max_solid_angle: float = 0.02,
    min_flux_share: float = 0.1,
    merge_angle: float | None = None,
) -> tuple[DirectionalLight | None, EnvMap]:
    """Split the brightest compact region of ``em`` out as a :class:`DirectionalLight`.

    Parameters
    ----------
    em : EnvMap
        Any projection.
    threshold : float
        Region texels have luminance ≥ ``threshold`` × the peak luminance (module doc).
    max_solid_angle : float
        A region larger than this (sr) is not compact: nothing is extracted.
    min_flux_share : float
        A region whose luminance flux ``Σ Ω Y`` is below this share of the map's is not
        a sun: nothing is extracted.
    merge_angle : float, optional
        Components within this angle (radians) of the peak join the region; default
        3 × the peak texel's angular size.

    Returns
    -------
    (DirectionalLight or None, EnvMap)
        The light and the residual map (region filled with the ring mean), or
        ``(None, em)`` when no compact, dominant region exists.
    """
    from scipy import ndimage

    if not isinstance(em, EnvMap):
        raise UsageError(f"extract_sun needs an EnvMap, got {type(em).__name__}")
    if not 0 < threshold <= 1:
        raise UsageError(f"threshold must be in (0, 1], got {threshold}")
    valid = em.valid
    omega = em.solid_angle * valid
    px = np.nan_to_num(em.pixels.astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    y = luminance(px) * valid
    k = np.unravel_index(int(np.argmax(y)), y.shape)
    ymax = float(y[k])
    total = float(np.sum(omega * y))
    if not ymax > 0 or not total > 0:
        return None, em
    dirs = em.directions()
    cand = (y >= threshold * ymax) & valid
    # 4-connectivity within each face (no links across the cube's face axis)
    struct = np.zeros((3,) * y.ndim, dtype=bool)
    centre = (1,) * y.ndim
    struct[centre] = True
    for ax in _image_axes(y):
        for s in (0, 2):
            idx = list(centre)
            idx[ax] = s
            struct[tuple(idx)] = True
    lab, _ = ndimage.label(cand, structure=struct)
    if merge_angle is None:
        merge_angle = 3.0 * _texel_angle(dirs, k)
    near = cand & ((dirs @ dirs[k]) >= math.cos(merge_angle))
    ids = np.unique(lab[near])
    region = np.isin(lab, ids[ids > 0])

    w_reg = omega * region
    solid = float(np.sum(w_reg))
    if solid > max_solid_angle:
        return None, em
    if float(np.sum(w_reg * y)) < min_flux_share * total:
        return None, em

    # centroid (map frame) and the ring of texels just outside the region
    c = np.tensordot(w_reg * y, dirs, axes=y.ndim)
    c /= np.linalg.norm(c)
    cosang = dirs @ c
    r_reg = float(np.arccos(np.clip(np.min(cosang[region]), -1.0, 1.0)))
    width = 2.0 * _texel_angle(dirs, k)
    ring = np.zeros_like(region)
    while not np.any(ring):
        ring = valid & ~region & (cosang >= math.cos(min(r_reg + width, math.pi)))
        width *= 2.0
    w_ring = omega * ring
    fill = np.tensordot(w_ring, px, axes=y.ndim) / float(np.sum(w_ring))

    excess = np.tensordot(w_reg, px - fill, axes=y.ndim)  # Φ_light (C,)
    res = em.pixels.copy()
    res[region] = fill.astype(res.dtype)
    direction = em.world_from_probe @ c
    light = DirectionalLight.from_radiance(direction, excess / solid, solid)
    prov = tuple(em.meta.get("provenance", ())) + (
        f"extract_sun(threshold={threshold}, Ω={solid:.4g} sr)",
    )
    return light, em.with_pixels(res, provenance=prov)


def irradiance_with_sun(
    sh_of_residual: SH, light: DirectionalLight | None, normals: ArrayLike
) -> F64:
    """Ē = E/π of the residual's SH plus the light's ``(radiance·Ω/π) · max(N·s, 0)``.

    ``normals (..., 3)`` world → ``(..., C)`` float64.  ``light`` None gives the SH term.
    """
    e = sh_to_diffuse(sh_of_residual, normals)
    if light is None:
        return e
    return e + light.diffuse(normals)
