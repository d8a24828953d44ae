"""Local lights (docs/conventions.md §5.2) with the scale convention of §5.3.

A light gives, for surface points ``p (m, 3)``, one or more :class:`LightSample` s: the
unit direction ``L`` towards the light, its colour ``C_L`` at the point and the distance
to it (for shadow rays; inf for directional lights).  The course terms of
:mod:`envmap.shading.materials` are summed over the samples.

Scale (MUST, §5.3): ``C_L`` is read as the irradiance at normal incidence over π,
``E⊥/π``, so an emitter of radiance ``L_e`` covering the hemisphere gives the same
diffuse term ``k_D C_D L_e`` as a constant environment of radiance ``L_e``.  For area
lights §5.2's ``dC_L = L_e cos θ_e dA / d²`` is therefore divided by π here.

* ``ambient``: ``C_A`` (the ambient term ``C_A C_D k_A``, no direction).
* ``directional``: ``direction`` (towards the light), ``color`` = ``C_L``
  (:class:`envmap.lights.DirectionalLight`, also the type of an extracted sun).
* ``point``: ``position``, ``color`` = ``C_L0``; ``C_L(d) = C_L0 / (k_c + k_l d + k_q d²)``
  (default inverse square, ``k_q = 1``).
* ``rect``: parallelogram ``center + a·u + b·v`` (``|a|, |b| ≤ 1``) of radiance
  ``radiance`` emitting on the side of ``u × v`` (both sides with ``two_sided``);
  ``samples`` stratified points (a jittered √k × √k grid), each with
  ``C_L = L_e cos θ_e A / (π d² k)``.
* ``sphere``: sphere of ``radius`` about ``center`` with ``radiance``; ``samples``
  directions uniform in the cone it subtends (solid angle Ω), each with
  ``C_L = L_e Ω / (π k)``.

Soft shadows come from testing every sample's shadow ray.  Sampling is deterministic
(``seed``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import UsageError
from ..lights import DirectionalLight, LightSample
from ..raytrace import orthonormal_frame
from ..registry import Registry

F64 = NDArray[np.float64]
Vec3 = tuple[float, float, float]

#: light kind → class (scene files: ``kind = "point"`` …)
LIGHTS: Registry[type] = Registry("light kind")


def _vec(v: object, what: str, positive: bool = False) -> tuple[float, float, float]:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or (positive and np.any(a < 0)):
        need = "3 finite numbers ≥ 0" if positive else "3 finite numbers"
        raise UsageError(f"{what} must be {need}, got {v!r}")
    return tuple(float(x) for x in a)  # type: ignore[return-value]


@LIGHTS.register("ambient")
@dataclass(frozen=True)
class AmbientLight:
    """Ambient colour ``C_A`` (§5.1)."""

    color: Vec3 = (0.1, 0.1, 0.1)

    def __post_init__(self) -> None:
        object.__setattr__(self, "color", _vec(self.color, "ambient color", True))


#: ``directional``: the one directional-light type of envmap (:mod:`envmap.lights`)
LIGHTS.add("directional", DirectionalLight, "sun")


@LIGHTS.register("point")
@dataclass(frozen=True)
class PointLight:
    """Point light at ``position``; ``C_L(d) = color / (k_c + k_l d + k_q d²)``."""

    position: Vec3 = (0.0, 2.0, 0.0)
    color: Vec3 = (1.0, 1.0, 1.0)
    k_c: float = 0.0
    k_l: float = 0.0
    k_q: float = 1.0
    shadows: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vec(self.position, "light position"))
        object.__setattr__(self, "color", _vec(self.color, "light color", True))
        if min(self.k_c, self.k_l, self.k_q) < 0 or self.k_c + self.k_l + self.k_q <= 0:
            raise UsageError("point light falloff k_c, k_l, k_q must be ≥ 0, not all 0")

    def sample(self, p: F64) -> list[LightSample]:
        v = np.asarray(self.position) - p
        d = np.sqrt(np.einsum("ij,ij->i", v, v))
        att = 1.0 / (self.k_c + self.k_l * d + self.k_q * d * d)
        return [LightSample(v / d[:, None], att[:, None] * np.asarray(self.color), d)]


def _grid(k: int, m: int, rng: np.random.Generator) -> F64:
    """``k`` (a square) jittered-grid points in [0, 1)² per point: ``(k, m, 2)``."""
    g = max(1, int(round(math.sqrt(k))))
    i, j = np.meshgrid(np.arange(g), np.arange(g), indexing="ij")
    base = np.stack([i.ravel(), j.ravel()], axis=-1)[:, None, :]
    return (base + rng.random((g * g, m, 2))) / g


@LIGHTS.register("rect", "area_rect", "area")
@dataclass(frozen=True)
class RectLight:
    """Parallelogram area light ``center + a·u + b·v`` (module doc)."""

    center: Vec3 = (0.0, 2.0, 0.0)
    u: Vec3 = (0.5, 0.0, 0.0)
    v: Vec3 = (0.0, 0.0, 0.5)
    radiance: Vec3 = (1.0, 1.0, 1.0)
    samples: int = 16
    two_sided: bool = False
    shadows: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        for k in ("center", "u", "v"):
            object.__setattr__(self, k, _vec(getattr(self, k), f"rect light {k}"))
        object.__setattr__(self, "radiance", _vec(self.radiance, "light radiance", True))
        if not np.linalg.norm(np.cross(self.u, self.v)) > 0:
            raise UsageError(f"rect light u={self.u}, v={self.v} are parallel or zero")
        if int(self.samples) < 1:
            raise UsageError(f"samples must be ≥ 1, got {self.samples}")

    @property
    def normal(self) -> F64:
        n = np.cross(self.u, self.v)
        return n / np.linalg.norm(n)

    @property
    def area(self) -> float:
        return 4.0 * float(np.linalg.norm(np.cross(self.u, self.v)))

    def corners(self) -> F64:
        """The four corners ``(4, 3)`` in order (counter-clockwise about the normal)."""
        c, u, v = (np.asarray(x) for x in (self.center, self.u, self.v))
        return np.array([c - u - v, c + u - v, c + u + v, c - u + v])

    def sample(self, p: F64) -> list[LightSample]:
        rng = np.random.default_rng(self.seed)
        xi = _grid(int(self.samples), len(p), rng) * 2.0 - 1.0
        k = xi.shape[0]
        c, u, v = (np.asarray(x) for x in (self.center, self.u, self.v))
        le = np.asarray(self.radiance)
        out = []
        for s in range(k):
            q = c + xi[s, :, :1] * u + xi[s, :, 1:] * v
            w = q - p
            d = np.linalg.norm(w, axis=1)
            lt = w / d[:, None]
            cos_e = -(lt @ self.normal)
            cos_e = np.abs(cos_e) if self.two_sided else np.maximum(cos_e, 0.0)
            g = cos_e * self.area / (math.pi * d * d * k)
            out.append(LightSample(lt, g[:, None] * le, d))
        return out


@LIGHTS.register("sphere", "area_sphere")
@dataclass(frozen=True)
class SphereLight:
    """Spherical area light sampled uniformly over the cone it subtends (module doc)."""

    center: Vec3 = (0.0, 2.0, 0.0)
    radius: float = 0.25
    radiance: Vec3 = (1.0, 1.0, 1.0)
    samples: int = 16
    shadows: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec(self.center, "sphere light center"))
        object.__setattr__(self, "radiance", _vec(self.radiance, "light radiance", True))
        if not self.radius > 0:
            raise UsageError(f"sphere light radius must be > 0, got {self.radius}")
        if int(self.samples) < 1:
            raise UsageError(f"samples must be ≥ 1, got {self.samples}")

    def sample(self, p: F64) -> list[LightSample]:
        rng = np.random.default_rng(self.seed)
        xi = _grid(int(self.samples), len(p), rng)
        k = xi.shape[0]
        w = np.asarray(self.center) - p
        dc = np.linalg.norm(w, axis=1)
        axis = w / dc[:, None]
        sin_a = np.minimum(self.radius / dc, 1.0)  # inside the sphere: the whole sphere
        cos_a = np.sqrt(np.maximum(1.0 - sin_a * sin_a, 0.0))
        omega = 2.0 * math.pi * (1.0 - cos_a)
        t1, t2 = orthonormal_frame(axis)
        le = np.asarray(self.radiance)
        out = []
        for s in range(k):
            ct = 1.0 - xi[s, :, 0] * (1.0 - cos_a)
            st = np.sqrt(np.maximum(1.0 - ct * ct, 0.0))
            ph = 2.0 * math.pi * xi[s, :, 1]
            lt = (
                (st * np.cos(ph))[:, None] * t1
                + (st * np.sin(ph))[:, None] * t2
                + ct[:, None] * axis
            )
            # distance to the near side of the sphere along lt (shadow rays stop there)
            b = dc * ct
            dist = b - np.sqrt(np.maximum(b * b - (dc * dc - self.radius**2), 0.0))
            out.append(LightSample(lt, (omega / (math.pi * k))[:, None] * le, dist))
        return out


def rect_irradiance(light: RectLight, p: F64, n: F64) -> F64:
    """Closed-form irradiance ``E (m, 3)`` at points ``p`` with normals ``n`` from a
    uniform one-sided rect light fully above their horizon (Lambert's polygon formula:
    ``E = (L_e/2) Σ_i γ_i (n · ĝ_i)``, γ_i the angle subtended by edge i and ĝ_i the unit
    normal of the plane through p and the edge)."""
    c = light.corners()
    r = c[None] - p[:, None]  # (m, 4, 3)
    r = r / np.linalg.norm(r, axis=2, keepdims=True)
    e = np.zeros(len(p))
    for i in range(4):
        a, b = r[:, i], r[:, (i + 1) % 4]
        cr = np.cross(b, a)  # orientation: emitting towards +normal, seen from p
        s = np.linalg.norm(cr, axis=1)
        gamma = np.arctan2(s, np.sum(a * b, axis=1))
        e += gamma * np.sum(n * cr, axis=1) / s
    return 0.5 * e[:, None] * np.asarray(light.radiance)
