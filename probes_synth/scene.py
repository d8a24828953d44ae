"""Scene description for the synthetic ray tracer: skies, sun, materials, shapes.

Everything is a frozen dataclass; names in a scene file (``"kind"`` of skies and
materials, ``"shape"`` of objects) are resolved through the registries :data:`SKIES`,
:data:`MATERIALS` and :data:`SHAPES` (textures: :mod:`envmap.shading.procedural`).  Radiance
is linear RGB, positions are in scene units, directions follow docs/conventions.md §1.1
(right-handed, +Y up, forward +Z).  Reading scene files (JSON or TOML) is
:mod:`probes_synth.loading`; the textures are re-exported here.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from envmap.errors import UsageError
from envmap.geometry import normalize
from envmap.registry import Registry
from envmap.shading.materials import Material
from envmap.shading.procedural import SOLID_TEXTURES, Checker, Noise, Stripes, perlin3

Vec3 = tuple[float, float, float]
F64 = NDArray[np.float64]


class SceneError(UsageError):
    """An invalid scene description (the message says where and why)."""


def _v3(x: ArrayLike) -> F64:
    return np.asarray(x, dtype=np.float64)


def _unit(v: Vec3, what: str) -> Vec3:
    a = _v3(v)
    n = float(np.linalg.norm(a))
    if not (np.all(np.isfinite(a)) and n > 0):
        raise SceneError(f"{what} must be a finite non-zero vector, got {v!r}")
    return tuple(float(c) for c in a / n)  # type: ignore[return-value]


# ------------------------------------------------------------------------------------
# skies
# ------------------------------------------------------------------------------------
SKIES: Registry[type] = Registry("sky kind")


def _ground_blend(y: F64) -> F64:
    """0 above the horizon, 1 below ``y = −0.05``, smoothstep in between; ``(..., 1)``."""
    s = np.clip(-y / 0.05, 0.0, 1.0)
    return s * s * (3 - 2 * s)


@SKIES.register("constant")
@dataclass(frozen=True)
class ConstantSky:
    """Uniform radiance ``rgb`` from every direction (``(1,1,1)`` is the furnace)."""

    rgb: Vec3 = (1.0, 1.0, 1.0)

    def __call__(self, d: F64) -> F64:
        """Radiance ``(..., 3)`` from unit directions ``d (..., 3)``."""
        return np.broadcast_to(_v3(self.rgb), d.shape).copy()


@SKIES.register("gradient")
@dataclass(frozen=True)
class GradientSky:
    """Vertical gradient: ``horizon + (zenith − horizon)·√y`` above the horizon,
    blending to ``ground`` below (smoothstep over ``0 > y > −0.05``)."""

    zenith: Vec3 = (0.25, 0.45, 1.0)
    horizon: Vec3 = (0.9, 0.85, 0.8)
    ground: Vec3 = (0.18, 0.15, 0.12)

    def __call__(self, d: F64) -> F64:
        """Radiance ``(..., 3)`` from unit directions ``d (..., 3)``."""
        y = d[..., 1:2]
        z, h, g = _v3(self.zenith), _v3(self.horizon), _v3(self.ground)
        sky = h + (z - h) * np.sqrt(np.clip(y, 0.0, 1.0))
        s = _ground_blend(y)
        return sky * (1 - s) + g * s


@SKIES.register("daylight")
@dataclass(frozen=True)
class DaylightSky:
    """A simple analytic daylight sky driven by the sun elevation.

    With ``s = max(sin(elevation), 0)`` and ``b = brightness·(0.05 + 0.95·s)``:

    * zenith colour ``Z = b·lerp((0.30, 0.32, 0.45), (0.20, 0.40, 1.00), s)``;
    * horizon colour ``H = b·lerp((1.00, 0.55, 0.30), (0.80, 0.88, 1.00), s)``;
    * above the horizon ``L = (H + (Z − H)·√y)·(1 + 2·exp(−3γ))``, γ the angle to the
      sun (circumsolar glow);
    * below it the ground ``0.2·b·(1, 1, 1)`` (smoothstep over ``0 > y > −0.05``).

    So the sky is bluer and brighter overhead at high sun, and dim and warm near the
    horizon at low sun.  Not a physical model (no Preetham coefficients); it is smooth,
    positive and plausible, which is what the tests need.
    """

    sun_direction: Vec3 = (0.3, 0.8, 0.5)
    brightness: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "sun_direction", _unit(self.sun_direction, "sun_direction"))

    def __call__(self, d: F64) -> F64:
        """Radiance ``(..., 3)`` from unit directions ``d (..., 3)``."""
        sd = _v3(self.sun_direction)
        s = max(float(sd[1]), 0.0)
        b = self.brightness * (0.05 + 0.95 * s)
        z = b * ((1 - s) * _v3((0.30, 0.32, 0.45)) + s * _v3((0.20, 0.40, 1.00)))
        h = b * ((1 - s) * _v3((1.00, 0.55, 0.30)) + s * _v3((0.80, 0.88, 1.00)))
        y = d[..., 1:2]
        cos_g = np.clip(d @ sd, -1.0, 1.0)[..., None]
        gamma = np.arctan2(np.sqrt(np.maximum(1 - cos_g * cos_g, 0.0)), cos_g)
        sky = (h + (z - h) * np.sqrt(np.clip(y, 0.0, 1.0))) * (1 + 2 * np.exp(-3 * gamma))
        g = _ground_blend(y)
        return sky * (1 - g) + 0.2 * b * g


@dataclass(frozen=True)
class Sun:
    """A uniform disk at infinity: angular ``radius`` (radians) about unit
    ``direction``, radiance ``radiance`` (RGB).

    ``radiance`` None means "1e5 × the mean zenith radiance of the sky" (filled in by
    :class:`Scene`).  Irradiance at normal incidence ``E⊥ = L·Ω`` with
    ``Ω = 2π(1 − cos r)`` (:attr:`solid_angle`).  Scene files give the radius in degrees
    (``radius_deg``, :meth:`from_degrees`); inside, it is radians.
    """

    direction: Vec3 = (0.3, 0.8, 0.5)
    radius: float = math.radians(0.27)
    radiance: Vec3 | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "direction", _unit(self.direction, "sun direction"))
        if not 0 < self.radius < math.pi / 2:
            raise SceneError(
                f"sun radius must be in (0, 90) degrees, got {math.degrees(self.radius)}°"
            )
        object.__setattr__(self, "radius", float(self.radius))

    @classmethod
    def from_degrees(
        cls, direction: Vec3 = (0.3, 0.8, 0.5), radius_deg: float = 0.27,
        radiance: Vec3 | None = None,
    ) -> Sun:  # fmt: skip
        """The sun of a scene file: angular radius ``radius_deg`` in degrees."""
        return cls(direction, math.radians(radius_deg), radiance)

    @property
    def solid_angle(self) -> float:
        """Ω = 2π(1 − cos r) in sr."""
        return 2 * math.pi * (1 - math.cos(self.radius))

    def irradiance(self) -> F64:
        """E⊥ = L·Ω (RGB) at normal incidence."""
        return _v3(self.radiance) * self.solid_angle


# ------------------------------------------------------------------------------------
# materials; ``role`` (:func:`material_role`) tells the tracer how to shade
# ------------------------------------------------------------------------------------
MATERIALS: Registry[Any] = Registry("material kind")


@MATERIALS.register("emissive")
@dataclass(frozen=True)
class Emissive:
    """Emits ``radiance`` (RGB) from every point, both sides for rects and planes."""

    radiance: Vec3 = (1.0, 1.0, 1.0)
    role = "emit"


@MATERIALS.register("diffuse", "lambert")
@dataclass(frozen=True)
class Diffuse:
    """Lambertian, BRDF ``albedo/π``; ``texture`` (if set) replaces ``albedo``."""

    albedo: Vec3 = (0.8, 0.8, 0.8)
    texture: Any = None
    role = "surface"

    def course(self) -> tuple[Vec3, Vec3, float, float, float, float, bool]:
        """(C_D, C_S, k_A, k_D, k_S, h, blinn) of the equivalent course model."""
        return self.albedo, (0.0, 0.0, 0.0), 1.0, 1.0, 0.0, 1.0, False


@dataclass(frozen=True)
class Preset:
    """A registry entry that builds ``cls`` with the fields ``fixed`` set (not settable
    from a scene file): ``kind = "phong"`` is :class:`envmap.shading.Material` with
    ``model = "phong"``."""

    cls: type
    fixed: dict[str, Any]


# course Phong / Blinn–Phong (docs/conventions.md §5.1): envmap's one Material class; in these
# scenes its ``texture`` is a solid texture of the hit point (envmap.shading.procedural)
# and ``bump`` is not supported
MATERIALS.add("phong", Preset(Material, {"model": "phong", "bump": None}))
MATERIALS.add("blinn_phong", Preset(Material, {"model": "blinn_phong", "bump": None}), "blinn")
_BLINN = {"phong": False, "blinn_phong": True}  # specular model → the tracer's half-vector flag


def material_role(m: Any) -> str:
    """How the tracer shades material ``m``: ``emit``, ``surface`` or ``mirror``."""
    return "surface" if isinstance(m, Material) else m.role


def course_of(m: Any) -> tuple[Vec3, Vec3, float, float, float, float, bool]:
    """(C_D, C_S, k_A, k_D, k_S·S, h, blinn) of a surface material (S: the specular
    normalisation of an energy-normalised :class:`~envmap.shading.Material`, else 1)."""
    if not isinstance(m, Material):
        return m.course()
    ks = m.k_S * m.specular_scale()
    return m.C_D, m.C_S, m.k_A, m.k_D, ks, m.exponent, _BLINN[m.model]


@MATERIALS.register("mirror")
@dataclass(frozen=True)
class Mirror:
    """Perfect specular reflection scaled by ``reflectance`` (RGB)."""

    reflectance: Vec3 = (1.0, 1.0, 1.0)
    role = "mirror"


# ------------------------------------------------------------------------------------
# shapes (each carries its material)
# ------------------------------------------------------------------------------------
SHAPES: Registry[type] = Registry("shape")
_DEFAULT_MAT = Diffuse()


@SHAPES.register("sphere")
@dataclass(frozen=True)
class Sphere:
    """Sphere of ``radius`` > 0 about ``center``; emissive spheres are area lights."""

    center: Vec3 = (0.0, 0.0, 0.0)
    radius: float = 1.0
    material: Any = _DEFAULT_MAT

    primitive = "sphere"  # ray casting: envmap.raytrace.PRIMITIVES

    def __post_init__(self) -> None:
        if not self.radius > 0:
            raise SceneError(f"sphere radius must be > 0, got {self.radius}")

    def primitive_params(self) -> tuple[Any, ...]:
        return self.center, self.radius


@SHAPES.register("plane")
@dataclass(frozen=True)
class Plane:
    """Infinite two-sided plane through ``point`` with ``normal`` (normalised on load)."""

    point: Vec3 = (0.0, 0.0, 0.0)
    normal: Vec3 = (0.0, 1.0, 0.0)
    material: Any = _DEFAULT_MAT

    primitive = "plane"

    def __post_init__(self) -> None:
        object.__setattr__(self, "normal", _unit(self.normal, "plane normal"))

    def primitive_params(self) -> tuple[Any, ...]:
        return self.point, self.normal


@SHAPES.register("box")
@dataclass(frozen=True)
class Box:
    """Axis-aligned box; ``inside=True`` shows only its inner faces (a room)."""

    min: Vec3 = (-1.0, -1.0, -1.0)
    max: Vec3 = (1.0, 1.0, 1.0)
    inside: bool = False
    material: Any = _DEFAULT_MAT

    primitive = "box"

    def __post_init__(self) -> None:
        if not np.all(_v3(self.max) > _v3(self.min)):
            raise SceneError(f"box max {self.max} must exceed min {self.min} on every axis")

    def primitive_params(self) -> tuple[Any, ...]:
        return self.min, self.max, self.inside


@SHAPES.register("rect")
@dataclass(frozen=True)
class Rect:
    """Two-sided parallelogram ``center + a·u + b·v``, ``|a|, |b| ≤ 1`` (half-axes u, v).

    Emissive rects are area lights.  ``window=True`` makes it a hole instead: it cuts
    the inner faces of every ``inside`` box it lies on (a window to the sky); it is not
    itself visible.
    """

    center: Vec3 = (0.0, 0.0, 0.0)
    u: Vec3 = (1.0, 0.0, 0.0)
    v: Vec3 = (0.0, 1.0, 0.0)
    material: Any = _DEFAULT_MAT
    window: bool = False

    primitive = "rect"

    def __post_init__(self) -> None:
        if not np.linalg.norm(np.cross(_v3(self.u), _v3(self.v))) > 0:
            raise SceneError(f"rect half-axes u={self.u}, v={self.v} are parallel or zero")

    def primitive_params(self) -> tuple[Any, ...]:
        return self.center, self.u, self.v


# ------------------------------------------------------------------------------------
# scene
# ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Scene:
    """Sky, optional sun, objects and the ambient colour ``C_A`` (§5.1, default 0)."""

    sky: Any = field(default_factory=ConstantSky)
    sun: Sun | None = None
    objects: tuple[Any, ...] = ()
    ambient: Vec3 = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "objects", tuple(self.objects))
        if self.sun is not None and self.sun.radiance is None:
            zen = float(np.mean(self.sky(_v3([0.0, 1.0, 0.0]))))
            sun = dataclasses.replace(self.sun, radiance=(1e5 * zen,) * 3)
            object.__setattr__(self, "sun", sun)

    def radiance_distant(self, d: ArrayLike) -> F64:
        """Radiance ``(..., 3)`` seen from infinity along ``d (..., 3)``: the sky, with
        the sun disk (its radiance replaces the sky's) where ``angle(d, sun) ≤ r``."""
        d = normalize(np.asarray(d, dtype=np.float64))
        out = self.sky(d)
        if self.sun is not None:
            cos_r = math.cos(self.sun.radius)
            inside = (d @ _v3(self.sun.direction))[..., None] >= cos_r
            out = np.where(inside, _v3(self.sun.radiance), out)
        return out


__all__ = [
    "MATERIALS",
    "SHAPES",
    "SKIES",
    "SOLID_TEXTURES",
    "Box",
    "Checker",
    "ConstantSky",
    "DaylightSky",
    "Diffuse",
    "Emissive",
    "GradientSky",
    "Mirror",
    "Material",
    "Noise",
    "Preset",
    "Plane",
    "Rect",
    "Scene",
    "SceneError",
    "Sphere",
    "Stripes",
    "Sun",
    "Vec3",
    "course_of",
    "material_role",
    "perlin3",
]
