"""Real spherical harmonics: basis, projection, irradiance, windows (docs/conventions.md §4.3–4.6).

Basis (MUST, §4.3): real SH **without** the Condon–Shortley phase, written in world
components with polar axis world +Z, linear index ``k = l² + l + m``; for l ≤ 2 it is
exactly the table of §4.3 (and three.js ``SphericalHarmonics3``).

References
----------
R. Ramamoorthi, P. Hanrahan, "An Efficient Representation for Irradiance Environment
Maps", SIGGRAPH 2001.  N. Schaeffer, "Efficient spherical harmonic transforms aimed at
pseudospectral numerical simulations", G³ 14 (2013) — normalised Legendre recurrence.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..envmap import EnvMap
from ..errors import UsageError
from ..registry import Registry

F64 = NDArray[np.float64]
BASIS = "envmap"
_CHUNK = 1 << 16  # texels per block of the generic projection (bounded memory)


def n_coeffs(order: int) -> int:
    """Number of coefficients ``(L + 1)²`` of an order-``L`` expansion."""
    return (int(order) + 1) ** 2


def _check_order(order: int) -> int:
    if int(order) != order or order < 0:
        raise UsageError(f"SH order must be an integer ≥ 0, got {order!r}")
    return int(order)


def _unit(dirs: ArrayLike) -> F64:
    d = np.asarray(dirs, dtype=np.float64)
    if d.shape[-1:] != (3,):
        raise UsageError(f"directions must have a last axis of 3, got shape {d.shape}")
    n = np.sqrt(np.einsum("...i,...i->...", d, d))
    with np.errstate(invalid="ignore", divide="ignore"):
        bad = ~np.isfinite(n) | (n == 0)
        return np.where(bad[..., None], np.nan, d / np.where(bad, 1.0, n)[..., None])


def sh_basis(dirs: ArrayLike, order: int) -> F64:
    """Real SH ``Y_k(d)``, ``k = l² + l + m``, for ``l ≤ order`` (docs/conventions.md §4.3).

    Parameters
    ----------
    dirs : array_like, ``(..., 3)``
        World directions (normalised here; zero or non-finite rows give NaN).
    order : int
        Maximum band ``L`` (any L ≥ 0).

    Returns
    -------
    ndarray, ``(..., (L + 1)²)`` float64
        Orthonormal on the sphere, no Condon–Shortley phase, polar axis +Z.

    Notes
    -----
    ``Y_lm = √2 · P̄_l^m(z)/sin^mθ · Re((x + i y)^m)`` (m > 0; ``Im`` for −m, no √2 at
    m = 0), with the sin-free normalised associated Legendre functions from the stable
    three-term recurrence of Schaeffer (2013); ``(x + iy)^m`` by complex multiplication,
    so no trigonometry and no pole singularity.
    """
    order = _check_order(order)
    d = _unit(dirs)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    out = np.empty(d.shape[:-1] + (n_coeffs(order),), dtype=np.float64)
    cm, sm = np.ones_like(x), np.zeros_like(x)  # Re, Im of (x + iy)^m
    pmm = 1.0 / math.sqrt(4.0 * math.pi)  # P̄_m^m / sin^m θ (a constant)
    for m in range(order + 1):
        if m > 0:
            cm, sm = cm * x - sm * y, sm * x + cm * y
            pmm *= math.sqrt((2 * m + 1) / (2 * m))
        scale = 1.0 if m == 0 else math.sqrt(2.0)
        p_prev = np.zeros_like(z)
        p_cur = np.full_like(z, pmm)
        for l in range(m, order + 1):  # noqa: E741 - l is the band index
            if l == m + 1:
                p_prev, p_cur = p_cur, math.sqrt(2 * m + 3) * z * p_cur
            elif l > m + 1:
                a = math.sqrt((4 * l * l - 1) / (l * l - m * m))
                b = math.sqrt(((l - 1) ** 2 - m * m) / (4 * (l - 1) ** 2 - 1))
                p_prev, p_cur = p_cur, a * (z * p_cur - b * p_prev)
            base = l * l + l
            if m == 0:
                out[..., base] = p_cur
            else:
                out[..., base + m] = scale * p_cur * cm
                out[..., base - m] = scale * p_cur * sm
    out[np.isnan(z)] = np.nan  # Y_00 is a constant: propagate invalid inputs explicitly
    return out


def band_of(order: int) -> NDArray[np.int64]:
    """Band ``l`` of every coefficient index ``k``, shape ``((L + 1)²,)``."""
    return np.repeat(np.arange(order + 1), 2 * np.arange(order + 1) + 1)


# ------------------------------------------------------------------------------------
# the SH value
# ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SH:
    """Immutable SH expansion of a (multi-channel) function on the sphere.

    Parameters
    ----------
    coeffs : array_like, ``((L + 1)², C)``
        Coefficients ``L_lm`` in index order ``k = l² + l + m`` (float64, read-only copy;
        a 1-D array is taken as C = 1).
    order : int
        ``L``.
    basis : str
        Basis tag; only ``"envmap"`` (docs/conventions.md §4.3) is defined.
    """

    coeffs: F64
    order: int
    basis: str = BASIS

    def __post_init__(self) -> None:
        order = _check_order(self.order)
        c = np.array(self.coeffs, dtype=np.float64, copy=True)
        if c.ndim == 1:
            c = c[:, None]
        if c.ndim != 2 or c.shape[0] != n_coeffs(order):
            raise UsageError(
                f"SH coefficients of order {order} need shape ({n_coeffs(order)}, C), "
                f"got {np.shape(self.coeffs)}"
            )
        if self.basis != BASIS:
            raise UsageError(f"unknown SH basis {self.basis!r} (valid: {BASIS!r})")
        c.setflags(write=False)
        object.__setattr__(self, "coeffs", c)
        object.__setattr__(self, "order", order)

    @property
    def channels(self) -> int:
        return int(self.coeffs.shape[1])

    def scaled_bands(self, factors: ArrayLike) -> SH:
        """New SH with band ``l`` multiplied by ``factors[l]`` (``L + 1`` values)."""
        f = np.asarray(factors, dtype=np.float64)
        if f.shape != (self.order + 1,):
            raise UsageError(f"need {self.order + 1} band factors, got shape {f.shape}")
        return SH(self.coeffs * f[band_of(self.order)][:, None], self.order, self.basis)


# ------------------------------------------------------------------------------------
# projection  L_lm = Σ_i Ω_i L_i Y_lm(d_i)
# ------------------------------------------------------------------------------------
def _project_generic(em: EnvMap, order: int) -> F64:
    """Any projection, chunked over flat texels (memory ∝ chunk · (L + 1)²)."""
    proj, shape = em.projection, em.shape
    w = (em.solid_angle * em.valid).reshape(-1)
    px = em.pixels.reshape(-1, em.channels)
    q = em.world_from_probe
    rotate = not np.array_equal(q, np.eye(3))
    acc = np.zeros((n_coeffs(order), em.channels), dtype=np.float64)
    for lo in range(0, w.size, _CHUNK):
        hi = min(lo + _CHUNK, w.size)
        d = proj.texel_dirs_block(shape, lo, hi, np.float64)
        if rotate:
            d = d @ q.T  # map frame → world frame
        wl = px[lo:hi].astype(np.float64) * w[lo:hi, None]
        keep = w[lo:hi] > 0
        acc += sh_basis(d[keep], order).T @ wl[keep]
    return acc


def _project_latlong(em: EnvMap, order: int) -> F64:
    """Separable lat-long path: per row, ``Y_k(θ_j, λ)`` is a trigonometric polynomial
    of degree ≤ L in the longitude λ, so ``Σ_i Y_k(d_ji) L_ji`` only needs the 2L + 1
    Fourier sums ``G_jm = Σ_i F_m(λ_i) L_ji`` (one matrix product).  The Fourier
    coefficients of ``Y_k`` on row j come from an exact DFT of 2L + 1 samples."""
    h, w = em.shape
    m = 2 * order + 1
    # column Fourier table F (W, M): 1, cos λ, sin λ, …, cos Lλ, sin Lλ
    lam = np.pi * (1.0 - 2.0 * (np.arange(w) + 0.5) / w)
    ks = np.arange(1, order + 1)
    f = np.empty((w, m))
    f[:, 0] = 1.0
    f[:, 1::2] = np.cos(np.outer(lam, ks))
    f[:, 2::2] = np.sin(np.outer(lam, ks))
    # per-row Fourier coefficients of the basis: A (H, n, M) via DFT of M samples
    lam_s = 2.0 * np.pi * np.arange(m) / m
    dft = np.empty((m, m))
    dft[:, 0] = 1.0 / m
    dft[:, 1::2] = np.cos(np.outer(lam_s, ks)) * (2.0 / m)
    dft[:, 2::2] = np.sin(np.outer(lam_s, ks)) * (2.0 / m)
    theta = np.pi * (np.arange(h) + 0.5) / h
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    d = np.stack(np.broadcast_arrays(st * np.sin(lam_s), ct, st * np.cos(lam_s)), axis=-1)
    ys = sh_basis(d, order)  # (H, M, n)
    omega = em.solid_angle[:, 0]
    a = np.einsum("jsk,sm,j->jmk", ys, dft, omega)  # (H, M, n), Ω folded in
    # Fourier sums of the pixels, row blocks cast to float64 (bounded memory)
    c = em.channels
    acc = np.zeros((n_coeffs(order), c), dtype=np.float64)
    rows = max(1, _CHUNK * 4 // w)
    for j0 in range(0, h, rows):
        j1 = min(j0 + rows, h)
        blk = np.ascontiguousarray(em.pixels[j0:j1].transpose(0, 2, 1), dtype=np.float64)
        g = (blk.reshape(-1, w) @ f).reshape(j1 - j0, c, m)  # (rows, C, M)
        acc += a[j0:j1].reshape(-1, a.shape[2]).T @ g.transpose(0, 2, 1).reshape(-1, c)
    return acc


def _latlong_ok(em: EnvMap) -> bool:
    return em.projection.name == "latlong" and np.array_equal(em.world_from_probe, np.eye(3))


#: projection methods: name → (applicable(em), kernel(em, order))
SH_METHODS: Registry[tuple[Callable[[EnvMap], bool], Callable[[EnvMap, int], F64]]] = Registry(
    "SH projection method"
)
SH_METHODS.add("generic", (lambda em: True, _project_generic), "chunked")
SH_METHODS.add("latlong_separable", (_latlong_ok, _project_latlong), "separable")


def sh_project(em: EnvMap, order: int = 2, method: str = "auto") -> SH:
    """Project an environment map onto real SH: ``L_lm = Σ_i Ω_i L_i Y_lm(d_i)``.

    Parameters
    ----------
    em : EnvMap
        Any projection; exact texel solid angles Ω_i (sr) over valid texels; directions
        are taken to the world frame with ``meta['world_from_probe']``.
    order : int
        Maximum band L.
    method : str
        ``"auto"`` (the separable lat-long path when it applies, else generic),
        or a name of :data:`SH_METHODS`.

    Returns
    -------
    SH
        ``((L + 1)², C)`` coefficients in radiance · sr units, float64.
    """
    order = _check_order(order)
    if not isinstance(em, EnvMap):
        raise UsageError(f"sh_project needs an EnvMap, got {type(em).__name__}")
    if method == "auto":
        kernel = next(k for name, (ok, k) in reversed(SH_METHODS.items()) if ok(em))
    else:
        ok, kernel = SH_METHODS.get(method)
        if not ok(em):
            raise UsageError(f"SH projection method {method!r} does not apply to {em!r}")
    return SH(kernel(em, order), order)


# ------------------------------------------------------------------------------------
# evaluation, irradiance, zonal convolution
# ------------------------------------------------------------------------------------
def sh_evaluate(sh: SH, dirs: ArrayLike) -> F64:
    """``f(d) = Σ_k c_k Y_k(d)`` at world directions ``(..., 3)`` → ``(..., C)`` float64."""
    d = np.asarray(dirs, dtype=np.float64)
    out = np.empty(d.shape[:-1] + (sh.channels,), dtype=np.float64)
    flat, fo = d.reshape(-1, 3), out.reshape(-1, sh.channels)
    for lo in range(0, flat.shape[0], _CHUNK):
        fo[lo : lo + _CHUNK] = sh_basis(flat[lo : lo + _CHUNK], sh.order) @ sh.coeffs
    return out


def irradiance_band_factors(order: int) -> F64:
    """Clamped-cosine coefficients ``Â_l``, l = 0 … L (R&H 2001; docs/conventions.md §4.4).

    ``Â_0 = π``, ``Â_1 = 2π/3``, odd l > 1: 0, even l:
    ``2π (−1)^{l/2−1} l! / ((l+2)(l−1) 2^l ((l/2)!)²)`` (``l!/((l/2)!)² = C(l, l/2)``
    evaluated in exact integers).
    """
    out = np.zeros(_check_order(order) + 1)
    for l in range(order + 1):  # noqa: E741
        if l == 1:
            out[l] = 2.0 * math.pi / 3.0
        elif l % 2 == 0:
            sign = -1.0 if (l // 2 - 1) % 2 else 1.0
            out[l] = 2 * math.pi * sign * (math.comb(l, l // 2) / 2.0**l) / ((l + 2) * (l - 1))
    return out


def sh_to_irradiance(sh: SH, normals: ArrayLike) -> F64:
    """True irradiance ``E(N) = Σ_l Â_l Σ_m L_lm Y_lm(N)`` (docs/conventions.md §4.4).

    ``normals (..., 3)`` world → ``(..., C)`` float64; L ≡ 1 gives π.  No clamping.
    """
    return sh_evaluate(sh.scaled_bands(irradiance_band_factors(sh.order)), normals)


def sh_to_diffuse(sh: SH, normals: ArrayLike) -> F64:
    """``Ē(N) = E(N)/π`` (docs/conventions.md §4.2, "diffuse radiance"; L ≡ 1 gives 1)."""
    return sh_to_irradiance(sh, normals) / math.pi


def cos_power_integrals(lobe_exponent: float, order: int) -> F64:
    """``I_l(n) = ∫₀¹ tⁿ P_l(t) dt``, l = 0 … L, ``n = lobe_exponent``, by the exact
    recurrence of §4.5: ``I_0 = 1/(n+1)``, ``I_1 = 1/(n+2)``,
    ``I_{l+2} = I_l (n − l)/(n + l + 3)``."""
    n = float(lobe_exponent)
    if not n > -1.0:
        raise UsageError(f"cos^n lobe needs n > −1, got {n}")
    out = np.zeros(_check_order(order) + 1)
    out[0] = 1.0 / (n + 1.0)
    if order >= 1:
        out[1] = 1.0 / (n + 2.0)
    for l in range(order - 1):  # noqa: E741
        out[l + 2] = out[l] * (n - l) / (n + l + 3.0)
    return out


def sh_convolve_cos_power(sh: SH, lobe_exponent: float, normalized: bool = True) -> SH:
    """Zonal convolution with a ``max(R·ω, 0)^n`` lobe, ``n = lobe_exponent`` (the lobe's
    own Phong exponent; Funk–Hecke, §4.5).

    ``normalized=True``: the Phong lobe ``(n+1)/(2π) max(t,0)^n`` of §4.1, band factors
    ``â_l = (n+1) I_l(n)`` (n = 1 gives Ē); ``False``: ``a_l = 2π I_l(n)`` (n = 1 gives E).
    """
    n = float(lobe_exponent)
    i_l = cos_power_integrals(n, sh.order)
    return sh.scaled_bands((n + 1.0) * i_l if normalized else 2.0 * math.pi * i_l)


# ------------------------------------------------------------------------------------
# windows (§4.6): band factors w_l, w_0 = 1 (flux kept)
# ------------------------------------------------------------------------------------
def _nonnegative(order: int) -> F64:
    if order != 2:
        raise UsageError(f"the 'nonnegative' SH window is defined for order 2 only, got {order}")
    return np.array([1.0, 0.75, 0.4])


SH_WINDOWS: Registry[Callable[[int], F64]] = Registry("SH window")
SH_WINDOWS.add("none", lambda order: np.ones(order + 1), "off")
SH_WINDOWS.add(
    "hann", lambda order: 0.5 * (1.0 + np.cos(np.pi * np.arange(order + 1) / (order + 1)))
)
SH_WINDOWS.add("lanczos", lambda order: np.sinc(np.arange(order + 1) / (order + 1)), "sinc")
SH_WINDOWS.add("nonnegative", _nonnegative, "non_negative")


def sh_window(sh: SH, window: str = "none") -> SH:
    """Multiply band l by the window ``w_l`` named ``window`` in :data:`SH_WINDOWS`
    (docs/conventions.md §4.6).

    ``hann``: ``(1 + cos(πl/(L+1)))/2``; ``lanczos``: ``sinc(l/(L+1))``;
    ``nonnegative`` (order 2 only): ``(1, 3/4, 2/5)``, whose order-2 irradiance kernel
    ``(3/16)(1 + t)²`` is ≥ 0.  ``w_0 = 1`` always, so L00 (flux) is unchanged.
    """
    return sh.scaled_bands(SH_WINDOWS.get(window)(sh.order))


def sh_irradiance_map(
    em: EnvMap | SH, to: str, size: int, order: int = 2, window: str = "none"
) -> EnvMap:
    """Ē = E/π of ``em`` (order-L SH, optional window) at the texel centres of a new map.

    ``em`` may also be an already projected (and windowed) :class:`SH`; ``order`` and
    ``window`` are then not used.  Returns an :class:`EnvMap` in projection ``to`` at
    ``size`` (float32; invalid texels 0).
    """
    from .. import projections

    proj = projections.get(to)
    shape = proj.check_shape(proj.shape(size))
    if isinstance(em, SH):
        sh, meta = em, {}
        step = f"sh_irradiance(order={em.order})"
    else:
        sh = sh_window(sh_project(em, order), window)
        meta = {"colorspace": em.colorspace}
        step = f"sh_irradiance(order={order}, {window})"
        meta["provenance"] = tuple(em.meta.get("provenance", ()))
    dirs, valid = proj.texel_dirs(shape)
    px = np.where(valid[..., None], sh_to_diffuse(sh, np.where(valid[..., None], dirs, 1.0)), 0)
    meta["provenance"] = tuple(meta.get("provenance", ())) + (step,)
    return EnvMap(px.astype(np.float32), proj, meta)
