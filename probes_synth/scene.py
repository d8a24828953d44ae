"""Scene description for the synthetic ray tracer: skies, sun, materials, shapes.

Everything is a frozen dataclass; names in a scene file (``"kind"`` of skies, materials
and textures, ``"shape"`` of objects) are resolved through the registries
:data:`SKIES`, :data:`MATERIALS`, :data:`TEXTURES` and :data:`SHAPES`.  Radiance is
linear RGB, positions are in scene units, directions follow CONVENTIONS §1.1
(right-handed, +Y up, forward +Z).

File format (JSON or TOML, same structure)::

    {"sky": {"kind": "daylight"},
     "sun": {"direction": [0.3, 0.8, 0.5], "radius_deg": 0.27},
     "ambient": [0, 0, 0],
     "objects": [{"shape": "sphere", "center": [0, 1, 3], "radius": 1,
                  "material": {"kind": "diffuse", "albedo": [0.8, 0.8, 0.8],
                               "texture": {"kind": "checker", "scale": 0.5}}}]}
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from envmap.errors import UsageError
from envmap.geometry import normalize
from envmap.registry import Registry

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
    """A uniform disk of angular radius ``radius_deg`` about unit ``direction``.

    ``radiance`` None means "1e5 × the mean zenith radiance of the sky" (filled in by
    :class:`Scene`).  Irradiance at normal incidence ``E⊥ = L·Ω`` with
    ``Ω = 2π(1 − cos r)`` (:attr:`solid_angle`).
    """

    direction: Vec3 = (0.3, 0.8, 0.5)
    radius_deg: float = 0.27
    radiance: Vec3 | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "direction", _unit(self.direction, "sun direction"))
        if not 0 < self.radius_deg < 90:
            raise SceneError(f"sun radius_deg must be in (0, 90), got {self.radius_deg}")

    @property
    def solid_angle(self) -> float:
        """Ω = 2π(1 − cos r) in sr."""
        return 2 * math.pi * (1 - math.cos(math.radians(self.radius_deg)))

    def irradiance(self) -> F64:
        """E⊥ = L·Ω (RGB) at normal incidence."""
        return _v3(self.radiance) * self.solid_angle


# ------------------------------------------------------------------------------------
# procedural textures (diffuse colour as a function of the 3D hit point)
# ------------------------------------------------------------------------------------
TEXTURES: Registry[type] = Registry("texture kind")
_EPS_TEX = 1e-7  # keeps points exactly on a cell boundary (y = 0 ground) on one side


@TEXTURES.register("checker")
@dataclass(frozen=True)
class Checker:
    """3D checkerboard of cell size ``scale``: ``colors[(⌊x/s⌋+⌊y/s⌋+⌊z/s⌋) mod 2]``."""

    scale: float = 1.0
    colors: tuple[Vec3, Vec3] = ((0.9, 0.9, 0.9), (0.1, 0.1, 0.1))

    def __call__(self, p: F64) -> F64:
        """Colour ``(..., 3)`` at points ``p (..., 3)``."""
        k = np.floor(p / self.scale + _EPS_TEX).astype(np.int64).sum(axis=-1) & 1
        return np.where(k[..., None] == 1, _v3(self.colors[1]), _v3(self.colors[0]))


@TEXTURES.register("stripes")
@dataclass(frozen=True)
class Stripes:
    """Stripes of width ``scale`` across world axis ``axis`` (0 = x, 1 = y, 2 = z)."""

    scale: float = 1.0
    colors: tuple[Vec3, Vec3] = ((0.9, 0.9, 0.9), (0.1, 0.1, 0.1))
    axis: int = 0

    def __call__(self, p: F64) -> F64:
        """Colour ``(..., 3)`` at points ``p (..., 3)``."""
        k = np.floor(p[..., self.axis] / self.scale + _EPS_TEX).astype(np.int64) & 1
        return np.where(k[..., None] == 1, _v3(self.colors[1]), _v3(self.colors[0]))


def perlin3(p: F64, seed: int = 0) -> F64:
    """Deterministic 3D Perlin gradient noise in about [−1, 1] at points ``p (..., 3)``.

    Integer lattice, 12 edge gradients, a permutation table from ``seed``, quintic fade.
    """
    perm = np.random.default_rng(seed).permutation(256)
    perm = np.concatenate([perm, perm])
    e = [(1, 1), (-1, 1), (1, -1), (-1, -1)]
    grads = _v3([(a, b, 0) for a, b in e] + [(a, 0, b) for a, b in e] + [(0, a, b) for a, b in e])
    cell = np.floor(p)
    f = p - cell
    ci = cell.astype(np.int64) & 255
    w = f * f * f * (f * (f * 6 - 15) + 10)
    out = np.zeros(p.shape[:-1])
    for corner in np.ndindex(2, 2, 2):
        c = np.asarray(corner)
        h = perm[perm[perm[ci[..., 0] + c[0]] + ci[..., 1] + c[1]] + ci[..., 2] + c[2]] % 12
        dot = np.sum(grads[h] * (f - c), axis=-1)
        wt = np.prod(np.where(c == 1, w, 1 - w), axis=-1)
        out += wt * dot
    return out


@TEXTURES.register("noise")
@dataclass(frozen=True)
class Noise:
    """``lerp(colors[0], colors[1], clip(0.5 + 0.5·perlin3(p/scale), 0, 1))``."""

    scale: float = 1.0
    colors: tuple[Vec3, Vec3] = ((0.9, 0.9, 0.9), (0.1, 0.1, 0.1))
    seed: int = 0

    def __call__(self, p: F64) -> F64:
        """Colour ``(..., 3)`` at points ``p (..., 3)``."""
        t = np.clip(0.5 + 0.5 * perlin3(p / self.scale, self.seed), 0, 1)[..., None]
        return _v3(self.colors[0]) * (1 - t) + _v3(self.colors[1]) * t


# ------------------------------------------------------------------------------------
# materials; ``role`` tells the tracer how to shade (no dispatch on names)
# ------------------------------------------------------------------------------------
MATERIALS: Registry[type] = Registry("material kind")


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


@MATERIALS.register("phong")
@dataclass(frozen=True)
class Phong:
    """Course Phong model, CONVENTIONS §5.1 (``texture`` replaces ``C_D``)."""

    C_D: Vec3 = (0.8, 0.8, 0.8)
    C_S: Vec3 = (1.0, 1.0, 1.0)
    k_A: float = 0.0
    k_D: float = 0.7
    k_S: float = 0.3
    h: float = 32.0
    texture: Any = None
    role = "surface"
    blinn = False

    def __post_init__(self) -> None:
        for k in ("k_A", "k_D", "k_S"):
            if not 0 <= getattr(self, k) <= 1:
                raise SceneError(f"{k} must be in [0, 1], got {getattr(self, k)}")
        if self.h < 1:
            raise SceneError(f"h must be ≥ 1, got {self.h}")

    def course(self) -> tuple[Vec3, Vec3, float, float, float, float, bool]:
        """(C_D, C_S, k_A, k_D, k_S, h, blinn)."""
        return self.C_D, self.C_S, self.k_A, self.k_D, self.k_S, self.h, self.blinn


@MATERIALS.register("blinn_phong", "blinn")
@dataclass(frozen=True)
class BlinnPhong(Phong):
    """Course Blinn–Phong model, CONVENTIONS §5.1 (normalised half vector)."""

    blinn = True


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

    def __post_init__(self) -> None:
        if not self.radius > 0:
            raise SceneError(f"sphere radius must be > 0, got {self.radius}")


@SHAPES.register("plane")
@dataclass(frozen=True)
class Plane:
    """Infinite two-sided plane through ``point`` with ``normal`` (normalised on load)."""

    point: Vec3 = (0.0, 0.0, 0.0)
    normal: Vec3 = (0.0, 1.0, 0.0)
    material: Any = _DEFAULT_MAT

    def __post_init__(self) -> None:
        object.__setattr__(self, "normal", _unit(self.normal, "plane normal"))


@SHAPES.register("box")
@dataclass(frozen=True)
class Box:
    """Axis-aligned box; ``inside=True`` shows only its inner faces (a room)."""

    min: Vec3 = (-1.0, -1.0, -1.0)
    max: Vec3 = (1.0, 1.0, 1.0)
    inside: bool = False
    material: Any = _DEFAULT_MAT

    def __post_init__(self) -> None:
        if not np.all(_v3(self.max) > _v3(self.min)):
            raise SceneError(f"box max {self.max} must exceed min {self.min} on every axis")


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

    def __post_init__(self) -> None:
        if not np.linalg.norm(np.cross(_v3(self.u), _v3(self.v))) > 0:
            raise SceneError(f"rect half-axes u={self.u}, v={self.v} are parallel or zero")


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
            cos_r = math.cos(math.radians(self.sun.radius_deg))
            inside = (d @ _v3(self.sun.direction))[..., None] >= cos_r
            out = np.where(inside, _v3(self.sun.radiance), out)
        return out


# ------------------------------------------------------------------------------------
# loading
# ------------------------------------------------------------------------------------
def _convert(value: Any, typ: str, where: str) -> Any:
    if typ == "Vec3" or typ == "Vec3 | None":
        if value is None and typ.endswith("None"):
            return None
        arr = np.asarray(value, dtype=np.float64) if _is_seq(value) else None
        if arr is None or arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise SceneError(f"{where}: expected 3 finite numbers, got {value!r}")
        return tuple(float(c) for c in arr)
    if typ == "tuple[Vec3, Vec3]":
        if not _is_seq(value) or len(value) != 2:
            raise SceneError(f"{where}: expected two RGB colours, got {value!r}")
        return tuple(_convert(c, "Vec3", f"{where}[{i}]") for i, c in enumerate(value))
    if typ in ("float", "int"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(f"{where}: expected a number, got {value!r}")
        if typ == "int" and int(value) != value:
            raise SceneError(f"{where}: expected an integer, got {value!r}")
        return float(value) if typ == "float" else int(value)
    if typ == "bool":
        if not isinstance(value, bool):
            raise SceneError(f"{where}: expected true/false, got {value!r}")
        return value
    return value


def _is_seq(x: Any) -> bool:
    return isinstance(x, (list, tuple, np.ndarray))


def _build(reg: Registry[type], key: str, data: Any, where: str) -> Any:
    """Instantiate ``reg[data[key]]`` from the other entries of the mapping ``data``."""
    if not isinstance(data, dict):
        raise SceneError(f"{where}: expected a table/object, got {data!r}")
    if key not in data:
        raise SceneError(f"{where}: missing {key!r} (one of {', '.join(reg.names())})")
    try:
        cls = reg.get(str(data[key]))
    except UsageError as e:
        raise SceneError(f"{where}: {e}") from None
    return _instantiate(cls, {k: v for k, v in data.items() if k != key}, where)


def _instantiate(cls: type, data: dict[str, Any], where: str) -> Any:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise SceneError(
            f"{where}: unknown key(s) {unknown} for {cls.__name__} (valid: {sorted(fields)})"
        )
    kw = {}
    for name, value in data.items():
        sub = f"{where}.{name}"
        if name == "material":
            kw[name] = _build(MATERIALS, "kind", value, sub)
        elif name == "texture":
            kw[name] = None if value is None else _build(TEXTURES, "kind", value, sub)
        else:
            kw[name] = _convert(value, str(fields[name].type), sub)
    try:
        return cls(**kw)
    except SceneError as e:
        raise SceneError(f"{where}: {e}") from None
    except TypeError as e:
        raise SceneError(f"{where}: {e}") from None


def scene_from_dict(data: dict[str, Any]) -> Scene:
    """Build a :class:`Scene` from a plain mapping (the JSON/TOML structure above).

    A ``daylight`` sky without ``sun_direction`` takes the sun's direction.

    Raises
    ------
    SceneError
        Unknown keys or kinds, wrong types, invalid values — with the path to the entry.
    """
    if not isinstance(data, dict):
        raise SceneError(f"scene: expected a table/object, got {type(data).__name__}")
    unknown = sorted(set(data) - {"sky", "sun", "objects", "ambient"})
    if unknown:
        raise SceneError(f"scene: unknown key(s) {unknown} (valid: ambient, objects, sky, sun)")
    sun_d = data.get("sun")
    sun = None if sun_d is None else _instantiate(Sun, dict(sun_d), "scene.sun")
    sky_d = dict(data.get("sky", {"kind": "constant"}))
    if sun is not None and str(sky_d.get("kind", "")).lower() == "daylight":
        sky_d.setdefault("sun_direction", list(sun.direction))
    sky = _build(SKIES, "kind", sky_d, "scene.sky")
    objs = data.get("objects", [])
    if not _is_seq(objs):
        raise SceneError("scene.objects: expected a list")
    objects = tuple(_build(SHAPES, "shape", o, f"scene.objects[{i}]") for i, o in enumerate(objs))
    ambient = _convert(data.get("ambient", (0.0, 0.0, 0.0)), "Vec3", "scene.ambient")
    return Scene(sky=sky, sun=sun, objects=objects, ambient=ambient)


def scene_from_json(text: str) -> Scene:
    """Parse a JSON scene description (see :func:`scene_from_dict`)."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise SceneError(f"invalid JSON scene: {e}") from None
    return scene_from_dict(data)


def scene_from_toml(text: str) -> Scene:
    """Parse a TOML scene description (needs Python ≥ 3.11 for :mod:`tomllib`)."""
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        raise SceneError("TOML scenes need Python ≥ 3.11 (tomllib); use JSON") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"invalid TOML scene: {e}") from None
    return scene_from_dict(data)


def load_scene(path: str | Path) -> Scene:
    """Load a scene from a ``.json`` or ``.toml`` file."""
    p = Path(path)
    readers = {".json": scene_from_json, ".toml": scene_from_toml}
    if p.suffix.lower() not in readers:
        raise SceneError(f"{p}: unknown scene file type {p.suffix!r} (use .json or .toml)")
    return readers[p.suffix.lower()](p.read_text(encoding="utf-8"))
