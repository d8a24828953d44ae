"""Ground-truth shading: the reflectance equation integrated numerically.

``L_r = ∫ f_r(ω, E) L(ω) (N·ω)⁺ dω`` for the materials of docs/conventions.md §5 under a
*distant* environment ``L(ω)`` (no near geometry), with an error estimate.  This is the
reference for prefiltered IBL, irradiance maps and SH (the scale conventions of §5.3):

* ``lambert`` (albedo ρ): ``L_r = ρ Ē(N)``, ``Ē(N) = (1/π) ∫ L (N·ω)⁺ dω``;
* ``phong`` (course specular, literal sum): ``(k_S C_S / π) ∫_{N·ω>0} L max(ω·R_E, 0)^h dω``
  — equal to ``k_S C_S (2/(h+1)) P_h(R_E)`` without the gate;
* ``blinn_phong``: ``(k_S C_S / π) ∫_{N·ω>0} L max(N·H, 0)^h dω``, ``H = normalize(ω + E)``;
* ``normalized=True`` scales the specular term so that a constant environment seen at
  normal incidence reflects exactly ``k_S C_S``: ``(h+1)/2`` for Phong (envmap's
  energy-normalised default, §5.3) and ``(h+2) / (8 (1 − 2^{−(h+2)/2}))`` for
  Blinn–Phong (the literal Blinn lobe integrates to ``8 (1 − 2^{−(h+2)/2})/(h+2)`` at
  V = N); a diffuse term ``k_D C_D Ē(N)`` is added for the course materials.

Method: the smooth part of ``L`` is integrated by importance sampling each term's lobe
(cosine lobe; Phong lobe about R_E; Blinn half-vector lobe about N) with ``batches``
independent stratified estimates — their mean is the result and their standard error
the error estimate.  A small bright sun disk (optional) is integrated separately and
densely over its cap, so it neither dominates the variance nor is missed by the lobe
samples.  Deterministic for a given ``seed``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from envmap.errors import UsageError
from envmap.geometry import normalize, reflect
from envmap.raytrace import orthonormal_frame
from envmap.registry import Registry
from envmap.shading.materials import Material

from .scene import Sun

Radiance = Callable[[NDArray[np.float64]], NDArray[np.float64]]


@dataclass(frozen=True)
class Shading:
    """Result: outgoing radiance ``(..., 3)`` and its 1-σ error estimate ``(..., 3)``,
    with the diffuse and specular parts separately."""

    value: NDArray[np.float64]
    error: NDArray[np.float64]
    diffuse: NDArray[np.float64]
    specular: NDArray[np.float64]


def _lobe_dirs(axis: NDArray, u: NDArray, v: NDArray, exponent: float) -> tuple[NDArray, NDArray]:
    """Directions about ``axis (m, 3)`` with pdf ∝ cos^exponent (per steradian) for
    uniform ``u, v (m, k)``; returns ``(dirs (m, k, 3), pdf (m, k))``."""
    cos_t = u ** (1.0 / (exponent + 1.0))
    sin_t = np.sqrt(np.maximum(1.0 - cos_t * cos_t, 0.0))
    phi = 2.0 * np.pi * v
    t1, t2 = orthonormal_frame(axis)
    d = (
        (sin_t * np.cos(phi))[..., None] * t1[:, None, :]
        + (sin_t * np.sin(phi))[..., None] * t2[:, None, :]
        + cos_t[..., None] * axis[:, None, :]
    )
    pdf = (exponent + 1.0) / (2.0 * np.pi) * cos_t**exponent
    return d, pdf


def _stratified(m: int, k: int, rng: np.random.Generator) -> tuple[NDArray, NDArray]:
    """``k`` stratified points per row (a jittered √k × √k grid, k a square)."""
    g = int(round(np.sqrt(k)))
    i, j = np.meshgrid(np.arange(g), np.arange(g), indexing="ij")
    u = (i.ravel()[None, :] + rng.random((m, g * g))) / g
    v = (j.ravel()[None, :] + rng.random((m, g * g))) / g
    return u, v


def cap_points(direction: ArrayLike, radius: float, n: int) -> NDArray[np.float64]:
    """``n`` equal-area points ``(n, 3)`` covering the spherical cap of angular radius
    ``radius`` (rad) about ``direction`` (a Fibonacci spiral in cos θ and φ)."""
    s = normalize(np.asarray(direction, dtype=np.float64))
    cos_r = np.cos(radius)
    k = np.arange(n) + 0.5
    cos_t = 1.0 - (1.0 - cos_r) * k / n
    phi = np.pi * (3.0 - np.sqrt(5.0)) * k
    sin_t = np.sqrt(np.maximum(1.0 - cos_t**2, 0.0))
    t1, t2 = orthonormal_frame(s[None])
    return (
        (sin_t * np.cos(phi))[:, None] * t1
        + (sin_t * np.sin(phi))[:, None] * t2
        + cos_t[:, None] * s
    )


def _sun_term(sun: Sun, weight: Callable[[NDArray], NDArray], n_cap: int = 4096) -> NDArray:
    """∫ over the sun's cap of ``weight(ω)`` × its radiance, by :func:`cap_points`
    (measured error ≤ 1e-5 of the sun term for a cosine weight)."""
    d = cap_points(sun.direction, sun.radius, n_cap)
    omega = 2.0 * np.pi * (1.0 - np.cos(sun.radius))
    w = weight(d)  # (m, n_cap)
    return (w.mean(axis=-1) * omega)[..., None] * np.asarray(sun.radiance, dtype=np.float64)


def _phong_estimate(radiance, n, e, r_e, u, v, h: float) -> NDArray:
    # ω ~ cos^h about R_E: (1/π) L (ω·R_E)^h [N·ω>0] / pdf = (2/(h+1)) L [N·ω>0]
    d, _ = _lobe_dirs(r_e, u, v, h)
    gate = (np.einsum("mki,mi->mk", d, n) > 0)[..., None]
    return (radiance(d) * gate).mean(axis=1) * (2.0 / (h + 1.0))


def _blinn_estimate(radiance, n, e, r_e, u, v, h: float) -> NDArray:
    # H ~ cos^h about N, ω = reflect(E) about H: pdf_ω = pdf_H / (4 ω·H)
    hv, pdf_h = _lobe_dirs(n, u, v, h)
    d = 2.0 * np.einsum("mki,mi->mk", hv, e)[..., None] * hv - e[:, None, :]
    oh = np.einsum("mki,mki->mk", d, hv)
    ok = (np.einsum("mki,mi->mk", d, n) > 0) & (oh > 0)
    nh = np.einsum("mki,mi->mk", hv, n)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(ok, nh**h * 4.0 * oh / (np.pi * pdf_h), 0.0)
    return (radiance(d) * w[..., None]).mean(axis=1)


def _phong_weight(d, n, e, r_e, h: float) -> NDArray:
    return np.maximum(d @ r_e.T, 0.0).T ** h


def _blinn_weight(d, n, e, r_e, h: float) -> NDArray:
    hv = normalize(d[None, :, :] + e[:, None, :])
    return np.maximum(np.einsum("mki,mi->mk", hv, n), 0.0) ** h


@dataclass(frozen=True)
class _SpecularLobe:
    """A course specular lobe for the reference (docs/conventions.md §5.1).

    ``normalization(h)``: factor that makes the literal lobe integrate to 1 at V = N;
    ``estimate(L, n, e, r_e, u, v, h)``: one batch's importance-sampled
    ``(1/π) ∫ L lobe cos⁰ dω`` per point ``(m, 3)``; ``weight(d, n, e, r_e, h)``: the
    literal lobe at cap directions ``d (k, 3)`` for points ``(m, k)`` (sun term).
    """

    normalization: Callable[[float], float]
    estimate: Callable[..., NDArray]
    weight: Callable[..., NDArray]


#: specular model (:data:`envmap.shading.MODELS` names) → the reference's own lobe
SPECULAR_LOBES: Registry[_SpecularLobe] = Registry("specular lobe")
SPECULAR_LOBES.add(
    "phong", _SpecularLobe(lambda h: (h + 1.0) / 2.0, _phong_estimate, _phong_weight)
)
SPECULAR_LOBES.add(
    "blinn_phong",
    # the literal Blinn lobe integrates to 8(1 − 2^−(h+2)/2)/(h+2) at V = N
    _SpecularLobe(
        lambda h: (h + 2.0) / (8.0 * (1.0 - 2.0 ** (-(h + 2.0) / 2.0))),
        _blinn_estimate,
        _blinn_weight,
    ),
)


def reference_shading(
    radiance: Radiance,
    normals: ArrayLike,
    views: ArrayLike,
    material: Material,
    *,
    sun: Sun | None = None,
    samples: int = 1024,
    batches: int = 8,
    seed: int = 0,
) -> Shading:
    """Outgoing radiance towards ``views`` of surface points with ``normals``.

    Parameters
    ----------
    radiance : callable or Scene
        Distant radiance ``L(ω)`` of unit directions ``(..., 3)`` → ``(..., 3)``
        (without the sun disk if ``sun`` is given), or a probes_synth ``Scene``: its
        analytic sky, with its sun as ``sun`` (objects are ignored: this is the
        distant-environment reference).
    normals, views : array_like, (..., 3)
        Unit normal and unit direction towards the eye (both pointing away from the
        surface, docs/conventions.md §5.1); broadcast against each other.
    material : envmap.shading.Material
        The course material (docs/conventions.md §5.1): ``model`` (``phong`` or
        ``blinn_phong``), ``C_D, C_S, k_D, k_S, h, normalized``; ``k_A``, textures and
        bumps are not part of the reflectance integral.  Lambert of albedo ρ is
        ``k_D = 1, k_S = 0, C_D = ρ`` (the ``lambert`` preset of
        :data:`envmap.shading.MATERIALS`).
    sun : Sun, optional
        A small bright disk (radius in radians) integrated separately over its cap.
    samples : int
        Lobe samples per batch (rounded to a square).
    batches : int
        Independent estimates; the error is their standard error.
    seed : int

    Returns
    -------
    Shading
        ``value``, ``error`` (1 σ), ``diffuse``, ``specular``; all ``(..., 3)``.
    """
    if hasattr(radiance, "radiance_distant"):  # a probes_synth Scene: sky + exact sun
        scene = radiance
        radiance = scene.sky
        if sun is None and scene.sun is not None:
            sun = scene.sun
    if not isinstance(material, Material):
        raise UsageError(f"material must be an envmap.shading.Material, got {material!r}")
    n, e = np.broadcast_arrays(
        normalize(np.asarray(normals, float)), normalize(np.asarray(views, float))
    )
    lead = n.shape[:-1]
    n = n.reshape(-1, 3)
    e = e.reshape(-1, 3)
    m = n.shape[0]
    rng = np.random.default_rng(seed)
    h = float(material.exponent)
    lobe = SPECULAR_LOBES.get(material.model)
    spec_scale = lobe.normalization(h) if material.normalized else 1.0
    kd = material.k_D * np.asarray(material.C_D, float)
    ks = material.k_S * np.asarray(material.C_S, float) * spec_scale
    r_e = reflect(e, n)

    diff_b, spec_b = [], []
    for _ in range(batches):
        u, v = _stratified(m, samples, rng)
        # diffuse: cosine lobe about N, estimator (1/π) L cos / pdf = L (pdf = cos/π)
        d, _ = _lobe_dirs(n, u, v, 1.0)
        diff_b.append(radiance(d).mean(axis=1))
        if not np.any(ks):
            spec_b.append(np.zeros((m, 3)))
            continue
        u, v = _stratified(m, samples, rng)
        spec_b.append(lobe.estimate(radiance, n, e, r_e, u, v, h))
    diff_b = np.stack(diff_b)
    spec_b = np.stack(spec_b)
    diffuse = diff_b.mean(0) * kd
    specular = spec_b.mean(0) * ks
    var = (diff_b * kd).var(0, ddof=1) + (spec_b * ks).var(0, ddof=1)
    err = np.sqrt(var / batches)

    if sun is not None:

        def w_diff(d: NDArray) -> NDArray:
            return np.maximum(d @ n.T, 0.0).T / np.pi

        diffuse = diffuse + _sun_term(sun, w_diff) * kd
        if np.any(ks):

            def w_spec(d: NDArray) -> NDArray:
                up = (d @ n.T).T > 0
                return np.where(up, lobe.weight(d, n, e, r_e, h), 0.0) / np.pi

            specular = specular + _sun_term(sun, w_spec) * ks
    value = diffuse + specular
    shape = lead + (3,)
    return Shading(
        value.reshape(shape), err.reshape(shape), diffuse.reshape(shape), specular.reshape(shape)
    )
