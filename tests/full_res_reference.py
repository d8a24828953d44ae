"""Full-resolution lobe integrals over a map's texels: the independent reference of the
chain tests (``test_chain_sun``, ``test_chain_blend``, ``test_chain_fullres``).

Written from docs/conventions.md §3.1 and §4.1 (the normalised Phong lobe) and Karis 2013
(the split-sum GGX kernel) with numpy only: the only envmap values used are the map's own
texel directions, solid angles and validity."""

from __future__ import annotations

import math

import numpy as np


def texels(em):
    """``(px (k, C), om (k,), d (k, 3))`` float64 of the texels with a solid angle > 0."""
    px = em.pixels.reshape(-1, em.channels).astype(np.float64)
    om = (em.solid_angle * em.valid).reshape(-1)
    d = em.directions().reshape(-1, 3).astype(np.float64)
    keep = om > 0
    return px[keep], om[keep], d[keep]


def phong_reference(em, dirs, n, chunk=512):
    """``((n+1)/2π) Σ Ω L max(R·d, 0)^n`` over the texels of ``em`` at ``dirs (m, 3)``;
    ``n`` a scalar or one exponent per direction → ``(m, C)`` float64."""
    px, om, d = texels(em)
    dirs = np.asarray(dirs, dtype=np.float64)
    n = np.broadcast_to(np.asarray(n, dtype=np.float64), (len(dirs),))
    out = np.zeros((len(dirs), px.shape[1]))
    for i in range(0, len(dirs), chunk):
        c = np.maximum(dirs[i : i + chunk] @ d.T, 0.0)
        nn = n[i : i + chunk, None]
        with np.errstate(divide="ignore"):
            w = (nn + 1.0) / (2.0 * math.pi) * np.exp(nn * np.log(c)) * om  # 0^n = 0, n > 0
        out[i : i + chunk] = w @ px
    return out


def ggx_kernel(c, alpha):
    """Karis' split-sum kernel ``D(h)·max(c, 0)/4`` with ``(n·h)² = (1 + c)/2``
    (Karis 2013), unnormalised, at ``c = R·ω``."""
    a2 = alpha * alpha
    x = 0.5 * (1.0 + c)
    return a2 / (math.pi * (x * (a2 - 1.0) + 1.0) ** 2) * np.maximum(c, 0.0) / 4.0


def mean_radiance(em):
    """Solid-angle mean radiance ``(C,)`` over the sphere."""
    om = em.solid_angle * em.valid
    return np.tensordot(om, em.pixels.astype(np.float64), axes=om.ndim) / (4.0 * math.pi)


def rel_error(got, ref, floor):
    """Per direction, the largest channel's ``|got − ref| / max(ref, floor)``."""
    return (np.abs(got - ref) / np.maximum(ref, floor)).max(axis=1)


def cap_midpoint(s, omega, n_t):
    """Points ``(k, 3)`` and weights ``(k,)`` of the midpoint rule over the spherical cap
    of solid angle ``omega`` about the unit vector ``s``, in the cap's own polar
    coordinates (θ' about s, φ' around it; ``n_t × 2n_t`` points): smooth there, since
    the cap's rim is a coordinate line."""
    rho = math.acos(1.0 - omega / (2.0 * math.pi))
    t = (np.arange(n_t) + 0.5) / n_t * rho
    p = (np.arange(2 * n_t) + 0.5) / (2 * n_t) * 2.0 * math.pi
    s = np.asarray(s, dtype=np.float64)
    a = np.cross(s, [0.3, 0.1, 0.9])
    a /= np.linalg.norm(a)
    b = np.cross(s, a)
    tt, pp = np.meshgrid(t, p, indexing="ij")
    w = (np.sin(tt) * (rho / n_t) * (math.pi / n_t)).reshape(-1)
    pts = (np.cos(tt)[..., None] * s + np.sin(tt)[..., None]
           * (np.cos(pp)[..., None] * a + np.sin(pp)[..., None] * b)).reshape(-1, 3)  # fmt: skip
    return pts, w
