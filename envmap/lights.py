"""The directional light: one type for the sun split out of a map
(:func:`envmap.prefilter.extract_sun`) and the distant light of a shading scene
(:mod:`envmap.shading.lights`).

Scale (docs/conventions.md §5.3): the light's colour is ``C_L = E⊥/π``, E⊥ its irradiance at
normal incidence, so a Lambertian surface of albedo ρ at angle θ has radiance
``ρ C_L cos θ`` (the course diffuse term with ``k_D C_D = ρ``).  A light of small
extent also carries the solid angle Ω of its source; its mean radiance is then
``E⊥/Ω``.  Directions are unit, world frame, towards the light.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import UsageError

F64 = NDArray[np.float64]
Vec3 = tuple[float, float, float]


class LightSample(NamedTuple):
    """``L (m, 3)`` unit towards the light, ``c_l (m, 3)``, ``dist (m,)`` (inf = far)."""

    L: F64
    c_l: F64
    dist: F64


@dataclass(frozen=True)
class DirectionalLight:
    """A distant light.

    Attributes
    ----------
    direction : (3,) float
        Unit direction towards the light, world frame (normalised on construction).
    color : (C,) float
        ``C_L = E⊥/π`` per channel (linear; shading uses three).
    shadows : bool
        Whether shading casts shadow rays towards it.
    solid_angle : float
        Ω of the source in sr (0: an ideal directional light).
    """

    direction: Vec3 = (0.0, 1.0, 0.0)
    color: tuple[float, ...] = (1.0, 1.0, 1.0)
    shadows: bool = True
    solid_angle: float = 0.0

    def __post_init__(self) -> None:
        d = np.asarray(self.direction, dtype=np.float64)
        if d.shape != (3,) or not np.all(np.isfinite(d)):
            raise UsageError(f"light direction must be 3 finite numbers, got {self.direction!r}")
        n = float(np.linalg.norm(d))
        if not n > 0:
            raise UsageError("light direction must be non-zero")
        c = np.asarray(self.color, dtype=np.float64)
        if c.ndim != 1 or c.size == 0 or not np.all(np.isfinite(c)):
            raise UsageError(f"light color must be finite numbers (one per channel), got "
                             f"{self.color!r}")  # fmt: skip
        if not (math.isfinite(self.solid_angle) and 0.0 <= self.solid_angle <= 4 * math.pi):
            raise UsageError(f"light solid_angle must be in [0, 4π] sr, got {self.solid_angle}")
        object.__setattr__(self, "direction", tuple(float(x) for x in d / n))
        object.__setattr__(self, "color", tuple(float(x) for x in c))
        object.__setattr__(self, "solid_angle", float(self.solid_angle))

    @classmethod
    def from_radiance(
        cls, direction: ArrayLike, radiance: ArrayLike, solid_angle: float, shadows: bool = True
    ) -> DirectionalLight:
        """A source of mean ``radiance (C,)`` over ``solid_angle`` Ω (sr):
        ``C_L = radiance · Ω / π``."""
        omega = float(solid_angle)
        c = np.asarray(radiance, dtype=np.float64).reshape(-1) * omega / math.pi
        return cls(tuple(np.asarray(direction, dtype=np.float64).reshape(3)), tuple(c),
                   shadows, omega)  # fmt: skip

    def irradiance(self) -> F64:
        """Irradiance at normal incidence ``E⊥ = π C_L`` (C,) float64."""
        return np.asarray(self.color, dtype=np.float64) * math.pi

    @property
    def radiance(self) -> F64 | None:
        """Mean radiance ``E⊥/Ω`` (C,) of the source; None for an ideal light (Ω = 0)."""
        return self.irradiance() / self.solid_angle if self.solid_angle > 0 else None

    def diffuse(self, normals: ArrayLike) -> F64:
        """Ē contribution ``C_L · max(N·s, 0)`` at ``normals (..., 3)`` → ``(..., C)``."""
        n = np.asarray(normals, dtype=np.float64)
        cos = np.maximum(n @ np.asarray(self.direction), 0.0)
        return cos[..., None] * np.asarray(self.color, dtype=np.float64)

    def sample(self, p: F64) -> list[LightSample]:
        """One sample per point ``p (m, 3)``: the direction, ``C_L`` (first three
        channels) and an infinite distance."""
        m = len(p)
        return [LightSample(np.broadcast_to(np.asarray(self.direction), (m, 3)),
                            np.broadcast_to(np.asarray(self.color[:3]), (m, 3)),
                            np.full(m, np.inf))]  # fmt: skip


__all__ = ["DirectionalLight", "LightSample"]
