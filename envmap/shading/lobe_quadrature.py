"""Exact, horizon-gated specular lobe integrals by a deterministic ring quadrature.

The reflectance integral of docs/conventions.md §5.1 stops at the surface's horizon,
``∫_{N·ω>0}``; a prefiltered chain holds the lobe over the whole sphere.  This module
computes, per shading point, the parts a chain cannot:

* :func:`phong_below_horizon` — the part of the normalised Phong lobe about ``R`` below
  the horizon, ``((n+1)/2π) ∫_{N·ω<0} L (R·ω)₊ⁿ dω``, to subtract from a chain lookup;
* :func:`blinn_gated` — the literal Blinn–Phong integral ``(1/π) ∫_{N·ω>0} L (N·H)ʰ dω``,
  ``H = normalize(ω + E)``: view dependent and anisotropic about ``R``, so no radial
  chain holds it;
* :func:`blinn_sun` — the same integrand over a sun's cap (the sun is not in the map).

Method.  Directions are written in polar coordinates ``(θ, φ)`` about the lobe's own
axis ``A`` — ``R`` for Phong, ``N`` for Blinn–Phong, whose lobe is radial in the half
vector ``H`` (``ω = 2(E·H)H − E``, ``dω = 4 (E·H) dH``) — with ``φ = 0`` toward ``N``
(Phong) or ``E`` (Blinn).  The horizon ``N·ω = 0`` then cuts every ring ``θ`` in one arc
``cos φ ≷ c(θ)``, known in closed form:

* Phong: ``N·ω = μ cos θ + √(1−μ²) sin θ cos φ`` (``μ = N·R``), ``c = −μ cot θ / √(1−μ²)``;
  rings start crossing at ``θ = asin μ``, R's elevation;
* Blinn: ``N·ω = 2 (E·H) cos θ − μ`` (``μ = N·E``), ``c = −(μ/√(1−μ²)) cot 2θ``; rings
  are whole up to ``θ_p = (π/2 − α)/2`` and empty from ``θ_z = (π/2 + α)/2``
  (``cos α = μ``).

So each ring's arc is integrated by Gauss–Legendre nodes between its exact ends (whole
rings by the periodic trapezoid rule, spectrally accurate), and ``θ`` by Gauss–Legendre
nodes after ``θ = a + (b − a)(1 − cos u)/2`` (the arcs open like a square root at the
piece ends; the substitution removes that singularity, as in
:func:`envmap.prefilter.sun.sun_lobe_integral`).  The lobe is cut at ``cos^h θ = ε``
(:data:`EPS`).  ``L`` is read bilinearly from a copy of the map whose texels are at
most a quarter of the lobe's half width (:func:`level_for`), so the nodes, about as
far apart, neither alias texel detail nor blur the lobe.

Accuracy (measured, docs/shading.md): ≤ 1e-4 relative on smooth maps with the default
node counts.  Cost: ``n_θ × n_φ`` bilinear reads per point and piece, only at points
whose lobe reaches the horizon (Phong) or at every point (Blinn).

References
----------
Blinn, "Models of light reflection for computer synthesized pictures", SIGGRAPH 1977
(the half-vector lobe); Walter et al., "Microfacet models for refraction through rough
surfaces", EGSR 2007 (the ``dω = 4 (ω·H) dH`` Jacobian).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]
Read = Callable[[F64], F64]

#: relative lobe cut-off ``cos^h θ = ε``
EPS = 1e-7
#: default nodes in θ and φ per piece
N_THETA = 16
N_PHI = 16
#: points per chunk (memory: chunk × n_θ × n_φ × 3 float64)
CHUNK = 1024


def _gauss(n: int) -> tuple[F64, F64]:
    """Gauss–Legendre nodes and weights on [−1, 1]."""
    return np.polynomial.legendre.leggauss(int(n))


def _theta_rule(lo: F64, hi: F64, n: int) -> tuple[F64, F64]:
    """Nodes ``(m, n)`` and weights ``(m, n)`` on ``[lo, hi]`` per point, after
    ``θ = lo + (hi − lo)(1 − cos u)/2``, ``u`` Gauss–Legendre on [0, π]."""
    x, w = _gauss(n)
    u = 0.5 * math.pi * (x + 1.0)
    span = np.maximum(hi - lo, 0.0)[:, None]
    th = lo[:, None] + span * 0.5 * (1.0 - np.cos(u))[None, :]
    return th, span * 0.5 * np.sin(u)[None, :] * (0.5 * math.pi * w)[None, :]


def _cutoff(h: float) -> float:
    """``θ`` where ``cos^h θ = ε`` (≤ π/2)."""
    return float(math.acos(min(1.0, EPS ** (1.0 / h))))


def _ring_sum(
    read: Read,
    to_omega: Callable[[F64], F64],
    frame: tuple[F64, F64, F64],
    th: F64,
    wth: F64,
    centre: F64,
    half: F64,
    n_phi: int,
    periodic: bool,
) -> F64:
    """``Σ_θ w_θ Σ_φ w_φ J L(ω(θ, φ))`` for points ``(m,)``: ``th, wth (m, k)`` the θ
    nodes (weights carry the lobe), arcs ``centre ± half (m, k)`` in φ; ``to_omega``
    maps the ring nodes ``(m, k, p, 3)`` to ``(ω, J)``: the directions read and the
    Jacobian per node ``(m, k, p)`` (None: 1)."""
    axis, t1, t2 = frame
    if periodic:  # whole rings: trapezoid, spectrally accurate for periodic integrands
        x = np.arange(n_phi) * (2.0 / n_phi) - 1.0
        wx = np.full(n_phi, 2.0 / n_phi)
    else:
        x, wx = _gauss(n_phi)
    phi = centre[..., None] + half[..., None] * x  # (m, k, p)
    wphi = half[..., None] * wx
    st, ct = np.sin(th)[..., None, None], np.cos(th)[..., None, None]
    ring = (
        np.cos(phi)[..., None] * t1[:, None, None, :]
        + np.sin(phi)[..., None] * t2[:, None, None, :]
    )
    u = ct * axis[:, None, None, :] + st * ring
    om, jac = to_omega(u)
    val = read(om.reshape(-1, 3)).reshape(om.shape[:-1] + (-1,))
    w = wth[..., None] * wphi
    if jac is not None:
        w = w * jac
    return np.einsum("mkp,mkpc->mc", w, val)


def _tangent(axis: F64, toward: F64) -> tuple[F64, F64, F64]:
    """Unit ``t1`` ⟂ axis in the plane of (axis, toward), pointing toward ``toward``
    (any ⟂ unit where they are parallel), ``t2 = axis × t1``, and ``sin`` of their angle."""
    from ..raytrace import orthonormal_frame

    c = np.einsum("ij,ij->i", axis, toward)
    t = toward - c[:, None] * axis
    s = np.linalg.norm(t, axis=1)
    fallback, _ = orthonormal_frame(axis)
    ok = s > 1e-9
    t1 = np.where(ok[:, None], t / np.where(ok, s, 1.0)[:, None], fallback)
    return t1, np.cross(axis, t1), np.where(ok, s, 0.0)


def phong_below_horizon(
    read: Read,
    dirs: F64,
    normals: F64,
    lobe_exponent: float,
    n_theta: int = N_THETA,
    n_phi: int = N_PHI,
) -> F64:
    """``((n+1)/2π) ∫_{N·ω<0} L(ω) max(R·ω, 0)ⁿ dω`` ``(m, C)`` float64.

    Parameters
    ----------
    read : callable
        ``L`` at unit directions ``(k, 3)`` → ``(k, C)``.
    dirs, normals : (m, 3) float64
        Unit lobe axes ``R`` (the reflected eye vector) and surface normals, ``N·R ≥ 0``.
    lobe_exponent : float
        The lobe's Phong exponent ``n``.
    n_theta, n_phi : int
        Gauss–Legendre nodes in θ and along each ring's arc.

    Returns
    -------
    (m, C) float64
        Zero at points whose cut-off cone stays above the horizon.
    """
    r, n = dirs, float(lobe_exponent)
    m = len(r)
    mu = np.clip(np.einsum("ij,ij->i", normals, r), 0.0, 1.0)
    tc = _cutoff(n)
    need = np.flatnonzero(np.arcsin(mu) < tc)
    probe = read(r[:1]) if m else np.zeros((0, 3))
    out = np.zeros((m, probe.shape[-1]))
    norm = (n + 1.0) / (2.0 * math.pi)
    for i in range(0, need.size, CHUNK):
        sel = need[i : i + CHUNK]
        ax, nn, mm = r[sel], normals[sel], mu[sel]
        t1, t2, a = _tangent(ax, nn)
        th, wth = _theta_rule(np.arcsin(mm), np.full(len(sel), tc), n_theta)
        with np.errstate(divide="ignore", invalid="ignore"):
            c = -mm[:, None] / np.tan(th) / a[:, None]
        phi0 = np.arccos(np.clip(np.nan_to_num(c, nan=-1.0, neginf=-1.0), -1.0, 1.0))
        wth = wth * norm * np.cos(th) ** n * np.sin(th)
        out[sel] = _ring_sum(read, lambda u: (u, None), (ax, t1, t2), th, wth,
                             np.full_like(th, math.pi), math.pi - phi0, n_phi, False)  # fmt: skip
    return out


def blinn_gated(
    read: Read,
    normals: F64,
    views: F64,
    exponent: float,
    n_theta: int = N_THETA,
    n_phi: int = N_PHI,
) -> F64:
    """``(1/π) ∫_{N·ω>0} L(ω) max(N·H, 0)ʰ dω`` ``(m, C)`` float64, ``H = normalize(ω+E)``
    (the literal Blinn–Phong lobe, no normalisation), over the half vector about ``N``.

    Parameters
    ----------
    read : callable
        ``L`` at unit directions ``(k, 3)`` → ``(k, C)``.
    normals, views : (m, 3) float64
        Unit normals and unit directions toward the eye, ``N·E > 0``.
    exponent : float
        The material's Blinn–Phong exponent ``h``.
    n_theta, n_phi : int
        Gauss–Legendre nodes in θ and along each ring's arc (whole rings: trapezoid).
    """
    h = float(exponent)
    m = len(normals)
    probe = read(normals[:1]) if m else np.zeros((0, 3))
    out = np.zeros((m, probe.shape[-1]))
    tc = _cutoff(h)
    for i in range(0, m, CHUNK):
        sl = slice(i, i + CHUNK)
        nn, ee = normals[sl], views[sl]
        mu = np.clip(np.einsum("ij,ij->i", nn, ee), 1e-9, 1.0)
        t1, t2, s = _tangent(nn, ee)
        alpha = np.arccos(mu)
        tp = np.minimum(0.5 * (0.5 * math.pi - alpha), tc)  # whole rings up to θ_p
        tz = np.minimum(0.5 * (0.5 * math.pi + alpha), tc)  # no ring beyond θ_z

        def piece(lo: F64, hi: F64, whole: bool, ee=ee, mu=mu, s=s, frame=(nn, t1, t2)) -> F64:
            th, wth = _theta_rule(lo, hi, n_theta)
            wth = wth * np.cos(th) ** h * np.sin(th) / math.pi  # × 4 E·H per node
            if whole:
                half = np.full_like(th, math.pi)
            else:
                with np.errstate(divide="ignore", invalid="ignore"):
                    c = -(mu / np.maximum(s, 1e-300))[:, None] / np.tan(2.0 * th)
                half = np.arccos(np.clip(np.nan_to_num(c, nan=1.0), -1.0, 1.0))
            return _ring_sum(read, lambda u: _reflect_about(u, ee), frame, th, wth,
                             np.zeros_like(th), half, n_phi, whole)  # fmt: skip

        out[sl] = piece(np.zeros_like(tp), tp, True) + piece(tp, tz, False)
    return out


def _reflect_about(hv: F64, views: F64) -> tuple[F64, F64]:
    """``ω = 2 (E·H) H − E`` for half vectors ``hv (m, k, p, 3)`` and views ``(m, 3)``,
    with the Jacobian ``dω/dH = 4 (E·H)`` (Walter et al. 2007, eq. 14)."""
    eh = np.einsum("mkpi,mi->mkp", hv, views)
    return 2.0 * eh[..., None] * hv - views[:, None, None, :], 4.0 * np.maximum(eh, 0.0)


#: rings × points per ring of the sun's cap rule (:func:`blinn_sun`)
CAP_RINGS = 12
CAP_PHI = 24
#: finer cap rule (each way) where the surface's horizon crosses the cap
HORIZON_REFINE = 4


def cap_rule(direction: F64, solid_angle: float, rings: int = CAP_RINGS,
             per_ring: int = CAP_PHI) -> F64:  # fmt: skip
    """Equal-area midpoint rule over a spherical cap: points ``(rings · per_ring, 3)``,
    each of weight ``Ω / (rings · per_ring)`` (midpoints in ``cos θ'`` and ``φ'`` about
    the cap's centre)."""
    from ..raytrace import orthonormal_frame

    s = np.asarray(direction, dtype=np.float64).reshape(1, 3)
    s = s / np.linalg.norm(s)
    cos_r = 1.0 - solid_angle / (2.0 * math.pi)
    ct = 1.0 - (1.0 - cos_r) * (np.arange(rings) + 0.5) / rings
    ph = 2.0 * math.pi * (np.arange(per_ring) + 0.5) / per_ring
    ct, ph = np.meshgrid(ct, ph, indexing="ij")
    st = np.sqrt(np.maximum(1.0 - ct * ct, 0.0))
    t1, t2 = orthonormal_frame(s)
    d = (st * np.cos(ph))[..., None] * t1 + (st * np.sin(ph))[..., None] * t2 + ct[..., None] * s
    return d.reshape(-1, 3)


def blinn_sun(
    normals: F64, views: F64, exponent: float, sun_direction: F64, solid_angle: float
) -> F64:
    """``(1/π) ∫_{cap ∩ N·ω>0} max(N·H, 0)ʰ dω`` ``(m,)`` float64 over a sun's cap by
    :func:`cap_rule` (each point gated; times the sun's radiance it is the sun's literal
    Blinn–Phong specular).  Points whose half vector toward the sun is farther than the
    lobe's cut-off (plus a margin of four cap radii) from ``N`` get 0 without the sum.
    ``normals, views (m, 3)`` unit; ``exponent`` the Blinn–Phong ``h``; ``sun_direction
    (3,)`` unit; ``solid_angle`` the cap's Ω (sr)."""
    h = float(exponent)
    m = len(normals)
    out = np.zeros(m)
    rho = math.acos(1.0 - solid_angle / (2.0 * math.pi))
    s = np.asarray(sun_direction, dtype=np.float64)
    hs = views + s
    hs /= np.maximum(np.linalg.norm(hs, axis=1, keepdims=True), 1e-300)
    near = np.einsum("ij,ij->i", normals, hs) > math.cos(min(_cutoff(h) + 4.0 * rho, math.pi))
    idx = np.flatnonzero(near)
    if idx.size == 0:
        return out
    # the horizon cuts (or grazes) the cap where |N·s| < 2 sin ρ: a rule HORIZON_REFINE×
    # finer there (the gate is a step inside the cap, first order in the node spacing)
    cut = np.abs(normals[idx] @ s) < 2.0 * math.sin(rho)
    for part, k in ((idx[~cut], 1), (idx[cut], HORIZON_REFINE)):
        d = cap_rule(s, solid_angle, CAP_RINGS * k, CAP_PHI * k)
        w = solid_angle / len(d) / math.pi
        step = max(1, CHUNK // k**2)
        for i in range(0, part.size, step):
            sel = part[i : i + step]
            nn, ee = normals[sel], views[sel]
            hv = d[None, :, :] + ee[:, None, :]
            hv /= np.maximum(np.linalg.norm(hv, axis=-1, keepdims=True), 1e-300)
            nh = np.maximum(np.einsum("mki,mi->mk", hv, nn), 0.0)
            up = (d @ nn.T).T > 0
            with np.errstate(under="ignore"):
                out[sel] = w * np.sum(np.where(up, nh**h, 0.0), axis=1)
    return out
