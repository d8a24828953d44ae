"""View-dependent Blinn–Phong prefiltering: a table over N·V (docs/conventions.md §3.1, §3.3).

The Blinn–Phong lobe ``K(ω) = max(N·H, 0)^h``, ``H = normalize(ω + E)``, peaks at the
reflected direction ``R = 2(N·E)N − E`` but its shape depends on the view: at normal
incidence ``K = cos^h(θ/2)`` (θ from R), which the ``n = h/4`` Phong lobe matches to
second order (§3.3); at oblique views it narrows out of the plane of incidence.  The
*exact* prefiltered value,

``B_h(N, E) = ∫_{S²} L(ω) K(ω) dω / ∫_{S²} K dω``

(normalised like the prefiltered maps of §4.1, over the whole sphere, no horizon
gate), is a function of R, of ``μ = N·E`` **and** of the azimuth of the plane of
incidence about R — no table over (R, μ) alone can hold it for every environment.  The
table built here stores, per slice ``μ_k``, the map of the lobe's **rotational average
about R**, ``K̄_μ(θ) = (1/2π) ∮ K dψ`` (exact radial profile and exact normalisation
``∫ K̄ = ∫ K``; computed by a 256-point periodic trapezoid rule in ψ, spectrally
accurate), filtered by the symmetric cut-off integral of
:mod:`envmap.prefilter.cubesym`.  What it still misses is the lobe's anisotropy about R;
:func:`blinn_exact_at` is the exact integral for measuring that (docs/prefilter.md
tabulates it next to the ``h/4`` approximation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..envmap import EnvMap
from ..errors import UsageError
from .brute import _source
from .cubesym import RadialKernel, cube_filter

#: default N·V slices of a table
DEFAULT_SLICES = (1.0, 0.7, 0.4, 0.2, 0.1)
#: relative cut-off of the averaged lobe
DEFAULT_EPS = 1e-5
_PSI = 256
_GRID = 2048


def _lobe(h: float, mu: float, omega: NDArray) -> NDArray:
    """``max(N·H, 0)^h`` for N = +z, E in the xz-plane with N·E = μ, ``omega (..., 3)``."""
    e = np.array([math.sqrt(max(0.0, 1.0 - mu * mu)), 0.0, mu])
    s = omega + e
    norm = np.linalg.norm(s, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        nh = np.where(norm > 1e-12, s[..., 2] / norm, 0.0)
    return np.exp(h * np.log(np.maximum(nh, 1e-300))) * (nh > 0)


def _frame(mu: float, delta: float) -> tuple[NDArray, NDArray, NDArray]:
    """Axis ``D`` (R turned by δ toward N in the plane of incidence) and two normals."""
    st = math.sqrt(max(0.0, 1.0 - mu * mu))
    r = np.array([-st, 0.0, mu])
    e1 = np.array([mu, 0.0, st])  # in the plane of incidence, ⟂ R, toward N
    d = math.cos(delta) * r + math.sin(delta) * e1
    p = -math.sin(delta) * r + math.cos(delta) * e1
    return d, p, np.array([0.0, 1.0, 0.0])


def _dirs(mu: float, delta: float, s: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """Directions at ``s = sin(θ/2)`` (θ from D) × 256 azimuths: ``(S, Ψ, 3)``, and
    the frame."""
    d, p, q = _frame(mu, delta)
    theta = 2.0 * np.arcsin(np.clip(s, 0.0, 1.0))
    psi = (np.arange(_PSI) + 0.5) * (2.0 * math.pi / _PSI)
    ct, stt = np.cos(theta)[:, None, None], np.sin(theta)[:, None, None]
    w = ct * d + stt * (np.cos(psi)[None, :, None] * p + np.sin(psi)[None, :, None] * q)
    return w, d, p


def _profile_at(h: float, mu: float, s: NDArray, delta: float = 0.0) -> NDArray:
    """``K̄`` at ``s = sin(θ/2)``, θ from the axis D(δ), averaged over the azimuth."""
    w, _, _ = _dirs(mu, delta, s)
    return _lobe(h, mu, w).mean(axis=1)


def lobe_offset(h: float, mu: float) -> float:
    """Angle δ (rad) from R toward N of the lobe's mean direction ``∫ K ω dω``: at
    oblique views the Blinn lobe is skewed, and centring the table on its mean
    direction removes the first-order error of a lobe centred on R."""
    if mu >= 1.0:
        return 0.0
    s = np.linspace(0.0, 1.0, 1025)
    w, d, p = _dirs(mu, 0.0, s)
    k = _lobe(h, mu, w) * (4.0 * s)[:, None]  # dω = 2π sin θ dθ = 8π s ds (up to 2π/Ψ)
    m = np.einsum("sp,spc->c", k, w)
    return math.atan2(float(m @ p), float(m @ d))


@dataclass(frozen=True)
class BlinnProfile:
    """The rotationally averaged Blinn lobe ``K̄_μ`` on a grid of ``s = sin(θ/2)``."""

    h: float
    mu: float
    s: NDArray[np.float64]
    k: NDArray[np.float64]
    integral: float  #: ``∫_{S²} K dω`` (= ``8π ∫ K̄ s ds``)
    theta: float  #: cut-off angle about the axis (rad)
    delta: float = 0.0  #: axis = R turned by δ toward N (:func:`lobe_offset`)

    def __call__(self, c: NDArray) -> NDArray:
        """``K̄`` at cosines ``c = R·ω`` (linear interpolation in s; 0 beyond the grid)."""
        s = np.sqrt(np.clip(0.5 * (1.0 - c), 0.0, 1.0))
        return np.interp(s, self.s, self.k, right=0.0)


def blinn_profile(h: float, mu: float, eps: float = DEFAULT_EPS) -> BlinnProfile:
    """Tabulate ``K̄_μ`` — the lobe averaged about its mean direction, R turned by
    :func:`lobe_offset` toward N — for Blinn exponent ``h > 0`` and ``μ = N·E ∈ (0, 1]``
    (``K̄(0)`` need not be the maximum once δ ≠ 0)."""
    h, mu = float(h), float(mu)
    if not (math.isfinite(h) and h > 0):
        raise UsageError(f"the Blinn exponent must be finite and > 0, got {h}")
    if not 0.0 < mu <= 1.0:
        raise UsageError(f"N·V must be in (0, 1], got {mu}")
    delta = lobe_offset(h, mu)
    coarse = np.linspace(0.0, 1.0, 513)
    kc = _profile_at(h, mu, coarse, delta)
    above = np.flatnonzero(kc >= eps * 1e-3 * kc.max())
    s_max = min(1.0, coarse[min(above[-1] + 2, coarse.size - 1)])
    s = np.linspace(0.0, s_max, _GRID)
    k = _profile_at(h, mu, s, delta)
    integral = 8.0 * math.pi * float(np.trapezoid(k * s, s))
    keep = np.flatnonzero(k >= eps * k.max())
    theta = 2.0 * math.asin(min(1.0, s[min(keep[-1] + 1, s.size - 1)]))
    return BlinnProfile(h, mu, s, k, integral, theta, delta)


def blinn_kernel(h: float, mu: float, eps: float = DEFAULT_EPS) -> RadialKernel:
    """:func:`blinn_profile` as a :class:`~envmap.prefilter.cubesym.RadialKernel`."""
    p = blinn_profile(h, mu, eps)
    return RadialKernel(
        f"blinn h={h:g} N·V={mu:g}",
        lambda c, cmax: p(c),
        lambda cmax: np.zeros_like(cmax),
        p.integral,
        p.theta,
    )


@dataclass(frozen=True)
class BlinnTable:
    """Prefiltered Blinn–Phong maps per (N·V slice, exponent): ``maps[k][i]`` is the
    cube map for ``mu[k]`` and ``exponents[i]``."""

    mu: tuple[float, ...]
    exponents: tuple[float, ...]
    maps: tuple[tuple[EnvMap, ...], ...]
    delta: tuple[tuple[float, ...], ...]  #: lobe offset δ (rad) per (slice, exponent)

    def lookup(self, normals: ArrayLike, views: ArrayLike, exponent: float) -> NDArray[np.float32]:
        """Prefiltered radiance for unit ``normals`` and ``views`` (toward the eye)
        ``(..., 3)`` and Blinn material exponent ``h = exponent``: bilinear reads at
        R = 2(N·E)N − E in the bracketing slices, linear in N·V (clamped to the table's
        range) and in ``log2 h`` (clamped) → ``(..., C)``."""
        from ..sampling import sample

        n = np.asarray(normals, np.float64)
        e = np.asarray(views, np.float64)
        n, e = np.broadcast_arrays(n, e)
        lead = n.shape[:-1]
        n = n.reshape(-1, 3)
        e = e.reshape(-1, 3)
        mu = np.einsum("ij,ij->i", n, e)
        r = 2.0 * mu[:, None] * n - e
        tn = n - np.einsum("ij,ij->i", n, r)[:, None] * r  # in-plane, ⟂ R, toward N
        ln = np.linalg.norm(tn, axis=1)
        tn = np.where(ln[:, None] > 1e-12, tn / np.maximum(ln, 1e-300)[:, None], 0.0)
        mus = np.asarray(self.mu)
        order = np.argsort(mus)
        mus_s = mus[order]
        x = np.clip(mu, mus_s[0], mus_s[-1])
        j = np.clip(np.searchsorted(mus_s, x) - 1, 0, max(len(mus_s) - 2, 0))
        j1 = np.minimum(j + 1, len(mus_s) - 1)
        t = np.where(j1 > j, (x - mus_s[j]) / np.where(j1 > j, mus_s[j1] - mus_s[j], 1), 0.0)
        lh = np.log2(np.asarray(self.exponents))
        y = float(np.clip(math.log2(exponent), lh.min(), lh.max()))
        i0 = int(np.clip(np.searchsorted(lh, y) - 1, 0, max(len(lh) - 2, 0)))
        i1 = min(i0 + 1, len(lh) - 1)
        u = (y - lh[i0]) / (lh[i1] - lh[i0]) if i1 > i0 else 0.0
        out = np.zeros((n.shape[0], self.maps[0][0].channels))
        for kk, wk in ((j, 1.0 - t), (j1, t)):
            for ii, wi in ((i0, 1.0 - u), (i1, u)):
                if wi == 0.0:
                    continue
                for k in np.unique(kk):
                    sel = (kk == k) & (wk > 0)
                    if np.any(sel):
                        dk = self.delta[int(order[k])][ii]
                        axis = math.cos(dk) * r[sel] + math.sin(dk) * tn[sel]
                        val = sample(self.maps[int(order[k])][ii], axis).astype(np.float64)
                        out[sel] += (wk[sel] * wi)[:, None] * val
        return out.astype(np.float32).reshape(lead + (out.shape[-1],))


def build_blinn_table(
    em: EnvMap,
    exponents: ArrayLike,
    nv_slices: ArrayLike = DEFAULT_SLICES,
    size: int | None = None,
    *,
    eps: float = DEFAULT_EPS,
    normalization: str = "auto",
) -> BlinnTable:
    """One cube map of face ``size`` (default the input's equivalent) per N·V slice and
    Blinn exponent, filtered with the rotationally averaged exact lobe (module notes)
    from the input as a full-resolution cube map; ``normalization`` as
    :func:`~envmap.prefilter.prefilter_brute` (analytic: the profile's integral)."""
    hs = tuple(float(x) for x in np.atleast_1d(exponents))
    mus = tuple(float(x) for x in np.atleast_1d(nv_slices))
    if not hs or not mus:
        raise UsageError("build_blinn_table needs ≥ 1 exponent and ≥ 1 N·V slice")
    if len(set(hs)) != len(hs) or list(hs) != sorted(hs):
        raise UsageError(f"exponents must be increasing, got {hs}")
    n_in = max(2, int(round(math.sqrt(int(em.valid.sum()) / 6.0))))
    src = em if em.projection.name == "cubemap" else em.to("cubemap", size=n_in, filter="area")
    nt = src.size if size is None else int(size)
    if nt < 2 or nt % 2:
        raise UsageError(f"the table's face size must be even and ≥ 2, got {nt}")
    maps, deltas = [], []
    for mu in mus:
        row = []
        for h in hs:
            ker = blinn_kernel(h, mu, eps)
            px, mode, dev, _ = cube_filter(src, nt, ker, normalization)
            step = f"blinn table h={h:g} N·V={mu:g} normalization={mode} (dev {dev:.2g})"
            row.append(EnvMap(px, src.projection, {"provenance": (step,)}))
        maps.append(tuple(row))
        deltas.append(tuple(lobe_offset(h, mu) for h in hs))
    return BlinnTable(mus, hs, tuple(maps), tuple(deltas))


def blinn_exact_at(
    em: EnvMap,
    exponent: float,
    normals: ArrayLike,
    views: ArrayLike,
    normalization: str = "analytic",
) -> NDArray[np.float64]:
    """The exact ``B_h(N, E)`` (module notes; ``h = exponent``, the Blinn–Phong material
    exponent) by the discrete integral over every source
    texel, normalised by the lobe's own integral (``analytic``: :func:`blinn_profile`,
    accurate to the profile's quadrature) or by its discrete sum ``Σ Ω K``
    (``discrete``) → ``(T, C)`` float64."""
    if normalization not in ("analytic", "discrete"):
        raise UsageError(f"normalization must be analytic or discrete, got {normalization!r}")
    h = float(exponent)
    ds, omega, px = _source(em)
    n = np.asarray(normals, np.float64).reshape(-1, 3)
    e = np.asarray(views, np.float64).reshape(-1, 3)
    out = np.zeros((n.shape[0], px.shape[1]))
    norms: dict[float, float] = {}
    for t in range(n.shape[0]):
        mu = float(np.clip(n[t] @ e[t], 1e-6, 1.0))
        key = round(mu, 12)
        if key not in norms and normalization == "analytic":
            norms[key] = blinn_profile(h, mu).integral
        s = ds + e[t]
        nh = (s @ n[t]) / np.maximum(np.linalg.norm(s, axis=1), 1e-300)
        k = np.exp(h * np.log(np.maximum(nh, 1e-300))) * (nh > 0) * omega
        out[t] = (k @ px) / (norms[key] if normalization == "analytic" else k.sum())
    return out
