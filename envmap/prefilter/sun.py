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

Several suns
------------
:func:`extract_suns` repeats :func:`extract_sun` on the residual while the next
brightest compact region (``Ω ≤ max_solid_angle``) still holds at least
``min_flux_share`` of the *original* map's luminance flux, at most ``max_suns`` times
(default 4).  With the default share 0.1 a map holds at most 9 such suns anyway.
With ``disk="peak"`` (what :func:`envmap.prefilter.build_mipchain` uses) each sun's solid
angle is re-estimated as that of a uniform disk of the same flux and the region's peak
excess radiance, ``Ω = Y(E⊥)/Y(L_peak − F)`` (never above ``Ω_region``): the region
includes every texel the disk's rim touches, so ``Ω_region`` overstates a resolved
disk (a 3° sun in a 64 × 128 lat-long: 4.05° from the region, 3.1° from the peak).
A sun smaller than a texel keeps about one texel's solid angle either way.

Lobe integral over a sun's cap
------------------------------
A sun is modelled as a uniform cap of solid angle ``Ω`` (angular radius
``ρ = acos(1 − Ω/2π)``, :func:`cap_radius`) and radiance ``L = E⊥/Ω``.  For a radial
filter kernel ``k(R·ω)`` normalised over the sphere, :func:`sun_lobe_integral` returns
``∫_cap k(R·ω) dω`` (so the filtered sun is ``L`` times it).  In polar coordinates
``θ`` about ``R`` (β the angle between ``R`` and the sun's centre) the circle of radius
``θ`` lies inside the cap over an azimuth ``2φ(θ)``, with
``cos φ = 1 − 2 sin((ρ + θ − β)/2) sin((ρ − θ + β)/2) / (sin θ sin β)`` (spherical law of
cosines written without cancellation), so

``∫_cap k dω = K(ρ − β) + ∫_{|β−ρ|}^{min(β+ρ, θ_k)} k(cos θ) 2φ(θ) sin θ dθ``

where ``K(θ₀)`` is the kernel's closed-form mass within ``θ₀`` (the full circles, only
when ``β < ρ``; Phong ``1 − cos^{n+1} θ₀``, GGX :func:`~envmap.prefilter.ggx.ggx_kernel_integral`)
and ``θ_k`` is where the kernel's remaining mass is below 1e-13 (Phong; π/2 for GGX).
The remaining 1-D integral has square-root end points (``φ`` → π or 0); the substitution
``θ = a + (b − a)(1 − cos u)/2`` removes them and a fixed Gauss–Legendre rule of
:data:`SUN_QUADRATURE_POINTS` = 64 nodes in ``u ∈ [0, π]`` evaluates it.  Against a
brute-force 2-D integral over the cap (tests/test_chain_sun.py) its error is ≤ 1e-4 of
the value (or of 1e-6 × the sun's whole flux, where the value is smaller) for Phong
``n ≤ 2048`` and GGX ``α ≥ 1e-3``, for caps up to the largest accepted
(``Ω = 0.02`` sr, ρ = 4.57°).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..envmap import EnvMap
from ..errors import UsageError
from ..lights import DirectionalLight
from ..metrics import luminance
from .sh import SH, sh_to_diffuse

F64 = NDArray[np.float64]

__all__ = [
    "DirectionalLight",
    "SUN_KERNELS",
    "cap_radius",
    "extract_sun",
    "extract_suns",
    "irradiance_with_sun",
    "sun_lobe_integral",
]

#: the largest solid angle (sr) :func:`extract_sun` accepts by default (``max_solid_angle``)
MAX_SUN_SOLID_ANGLE = 0.02
#: at most this many suns are split out by :func:`extract_suns` by default
MAX_SUNS = 4
#: Gauss–Legendre nodes of :func:`sun_lobe_integral` (error ≤ 1e-4 relative, module doc)
SUN_QUADRATURE_POINTS = 64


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
    max_solid_angle: float = MAX_SUN_SOLID_ANGLE,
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


def extract_suns(
    em: EnvMap,
    *,
    max_suns: int = MAX_SUNS,
    min_flux_share: float = 0.1,
    disk: str = "region",
    **options: Any,
) -> tuple[tuple[DirectionalLight, ...], EnvMap]:
    """Split up to ``max_suns`` compact bright regions out of ``em`` (module doc).

    Parameters
    ----------
    em : EnvMap
    max_suns : int
        At most this many suns (≥ 1).
    min_flux_share : float
        Each sun's region holds at least this share of ``em``'s luminance flux (not of
        the residual's).
    disk : str
        ``region``: each light's solid angle is its region's (:func:`extract_sun`);
        ``peak``: that of a uniform disk of the same flux at the region's peak excess
        radiance (module doc).
    **options
        ``threshold``, ``max_solid_angle``, ``merge_angle`` of :func:`extract_sun`.

    Returns
    -------
    (tuple of DirectionalLight, EnvMap)
        The suns (world frame, brightest region first) and the residual map; ``((), em)``
        when there is none.
    """
    if disk not in ("region", "peak"):
        raise UsageError(f"disk must be 'region' or 'peak', got {disk!r}")
    if int(max_suns) < 1:
        raise UsageError(f"max_suns must be ≥ 1, got {max_suns}")
    if not isinstance(em, EnvMap):
        raise UsageError(f"extract_suns needs an EnvMap, got {type(em).__name__}")

    def flux(m: EnvMap) -> float:
        px = np.nan_to_num(m.pixels.astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        return float(np.sum(m.solid_angle * m.valid * luminance(px)))

    total = flux(em)
    suns: list[DirectionalLight] = []
    residual = em
    while len(suns) < int(max_suns) and total > 0:
        left = flux(residual)
        if not left > 0:
            break
        share = min(1.0, float(min_flux_share) * total / left)
        light, nxt = extract_sun(residual, min_flux_share=share, **options)
        if light is None:
            break
        suns.append(_peak_disk(light, residual, nxt) if disk == "peak" else light)
        residual = nxt
    return tuple(suns), residual


def _peak_disk(light: DirectionalLight, before: EnvMap, after: EnvMap) -> DirectionalLight:
    """``light`` with the solid angle of a uniform disk of the same flux and the region's
    peak excess radiance: ``Ω = Y(E⊥) / Y(L_peak − fill)`` (≤ Ω_region)."""
    from dataclasses import replace

    exc = before.pixels.astype(np.float64) - after.pixels.astype(np.float64)
    y = luminance(np.nan_to_num(exc)) * before.valid
    k = np.unravel_index(int(np.argmax(y)), y.shape)
    y_peak = float(y[k])
    flux = light.irradiance()
    y_flux = float(luminance(flux[None, :])[0]) if flux.size >= 3 else float(flux[0])
    if not (y_peak > 0 and y_flux > 0):
        return light
    omega = min(light.solid_angle, y_flux / y_peak)
    return replace(light, color=light.color, solid_angle=omega)


def cap_radius(solid_angle: ArrayLike) -> NDArray[np.float64] | float:
    """Angular radius ``ρ = acos(1 − Ω/2π)`` (radians) of a cap of ``solid_angle`` Ω (sr)."""
    om = np.clip(np.asarray(solid_angle, dtype=np.float64), 0.0, 4.0 * math.pi)
    r = 2.0 * np.arcsin(np.sqrt(om / (4.0 * math.pi)))  # = acos(1 − Ω/2π), stable for small Ω
    return float(r) if r.ndim == 0 else r


class _PhongKernel:
    """Normalised Phong kernel ``(n+1)/(2π) max(c, 0)^n`` (one exponent per direction)."""

    def __init__(self, n: F64):
        self.n = np.asarray(n, dtype=np.float64)

    def value(self, c: F64) -> F64:
        n = self.n[:, None] if self.n.ndim else self.n
        with np.errstate(divide="ignore"):
            return (n + 1.0) / (2.0 * math.pi) * np.exp(n * np.log(np.maximum(c, 0.0)))

    def mass_within(self, theta: F64) -> F64:
        c = np.cos(np.minimum(theta, math.pi / 2))
        return -np.expm1((self.n + 1.0) * np.log(np.maximum(c, 1e-300)))

    def support(self) -> F64:
        # the mass beyond θ_k is cos^{n+1} θ_k = 1e-13
        return np.arccos(np.exp(math.log(1e-13) / (self.n + 1.0)))


class _GGXKernel:
    """Karis' split-sum GGX kernel ``K_α / ∫K_α`` (:mod:`envmap.prefilter.ggx`), one α per
    direction; α below 1e-6 is a mirror (handled by :func:`sun_lobe_integral`)."""

    def __init__(self, alpha: F64):
        from .ggx import ggx_kernel_integral

        self.alpha = np.asarray(alpha, dtype=np.float64)
        self._a = np.maximum(self.alpha, 1e-6)
        self.total = np.empty(self._a.shape)
        for a in np.unique(self._a):
            self.total[self._a == a] = float(ggx_kernel_integral(float(a)))

    def value(self, c: F64) -> F64:
        a2 = (self._a**2)[:, None]
        x = 0.5 * (1.0 + c)
        d = a2 / (math.pi * (x * (a2 - 1.0) + 1.0) ** 2)
        return d * np.maximum(c, 0.0) / 4.0 / self.total[:, None]

    def mass_within(self, theta: F64) -> F64:
        from .ggx import ggx_kernel_integral

        c = np.cos(np.minimum(theta, math.pi / 2))
        out = np.empty(c.shape)
        for a in np.unique(self._a):  # the closed form takes one α at a time
            sel = self._a == a
            out[sel] = ggx_kernel_integral(float(a), c[sel])
        return out / self.total

    def support(self) -> F64:
        return np.full(self._a.shape, math.pi / 2)


#: kernel kind (:attr:`envmap.prefilter.lobes.Lobe.kind`) → kernel class taking the
#: per-direction parameter (Phong exponent ``n`` or GGX ``α``)
SUN_KERNELS = {"phong": _PhongKernel, "ggx": _GGXKernel}


def sun_lobe_integral(
    dirs: ArrayLike,
    sun_direction: ArrayLike,
    solid_angle: float,
    parameter: ArrayLike,
    kind: str = "phong",
    points: int = SUN_QUADRATURE_POINTS,
) -> F64:
    """``∫_cap k(R·ω) dω`` of a normalised radial kernel over a sun's cap (module doc).

    Parameters
    ----------
    dirs : (..., 3) array_like
        Unit lobe axes ``R``.
    sun_direction : (3,) array_like
        Unit direction of the cap's centre (same frame as ``dirs``).
    solid_angle : float
        Ω of the cap (sr); its radius is :func:`cap_radius` (Ω).
    parameter : array_like
        Kernel parameter per direction (broadcast to ``dirs.shape[:-1]``): the Phong
        exponent ``n`` (``kind="phong"``) or GGX ``α`` (``kind="ggx"``; α < 1e-6: a
        mirror, 1 inside the cap and 0 outside).
    kind : str
        ``phong`` or ``ggx`` (:data:`SUN_KERNELS`).
    points : int
        Gauss–Legendre nodes.

    Returns
    -------
    (...,) float64
        The kernel's mass over the cap, in [0, 1]; times the sun's radiance it is the
        filtered sun.
    """
    if kind not in SUN_KERNELS:
        raise UsageError(f"unknown sun kernel {kind!r} (valid: {', '.join(SUN_KERNELS)})")
    d = np.asarray(dirs, dtype=np.float64)
    lead = d.shape[:-1]
    d = d.reshape(-1, 3)
    s = np.asarray(sun_direction, dtype=np.float64).reshape(3)
    s = s / np.linalg.norm(s)
    rho = float(cap_radius(solid_angle))
    par = np.broadcast_to(np.asarray(parameter, dtype=np.float64), lead).reshape(-1)
    out = np.zeros(d.shape[0])
    if rho <= 0 or d.shape[0] == 0:
        return out.reshape(lead)
    # β from the chord |R − s| (accurate for small angles)
    beta = 2.0 * np.arcsin(np.clip(0.5 * np.linalg.norm(d - s, axis=1), 0.0, 1.0))
    mirror = (kind == "ggx") & (par < 1e-6)
    if np.any(mirror):
        out[mirror] = (beta[mirror] <= rho).astype(np.float64)
    rest = np.flatnonzero(~mirror)
    if rest.size == 0:
        return out.reshape(lead)
    b_, p_ = beta[rest], par[rest]
    kern = SUN_KERNELS[kind](p_)
    full = np.where(b_ < rho, kern.mass_within(np.maximum(rho - b_, 0.0)), 0.0)
    lo = np.abs(b_ - rho)
    hi = np.minimum(np.minimum(b_ + rho, math.pi / 2), kern.support())
    x, w = np.polynomial.legendre.leggauss(int(points))
    u = 0.5 * math.pi * (x + 1.0)  # nodes in [0, π]
    wu = 0.5 * math.pi * w
    span = np.maximum(hi - lo, 0.0)[:, None]
    th = lo[:, None] + span * 0.5 * (1.0 - np.cos(u))[None, :]
    jac = span * 0.5 * np.sin(u)[None, :]
    sb = np.sin(b_)[:, None]
    st = np.sin(th)
    with np.errstate(divide="ignore", invalid="ignore"):
        num = 2.0 * np.sin(0.5 * (rho + th - b_[:, None])) * np.sin(0.5 * (rho - th + b_[:, None]))
        cphi = 1.0 - num / (st * sb)
    phi = np.arccos(np.clip(np.nan_to_num(cphi, nan=1.0), -1.0, 1.0))
    part = np.sum(kern.value(np.cos(th)) * 2.0 * phi * st * jac * wu[None, :], axis=1)
    out[rest] = full + np.where(span[:, 0] > 0, part, 0.0)
    return np.clip(out, 0.0, 1.0).reshape(lead)
