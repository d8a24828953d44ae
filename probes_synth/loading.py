"""Loading scenes from plain mappings, JSON and TOML.

File format (JSON or TOML, same structure)::

    {"sky": {"kind": "daylight"},
     "sun": {"direction": [0.3, 0.8, 0.5], "radius_deg": 0.27},
     "ambient": [0, 0, 0],
     "objects": [{"shape": "sphere", "center": [0, 1, 3], "radius": 1,
                  "material": {"kind": "diffuse", "albedo": [0.8, 0.8, 0.8],
                               "texture": {"kind": "checker", "scale": 0.5}}}]}

Names are resolved through the registries :data:`~probes_synth.scene.SKIES`,
:data:`~probes_synth.scene.MATERIALS`, :data:`~envmap.shading.procedural.SOLID_TEXTURES` and
:data:`~probes_synth.scene.SHAPES`; every error is a :class:`SceneError` naming the path
to the offending entry.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from envmap.errors import UsageError
from envmap.registry import Registry
from envmap.shading.procedural import SOLID_TEXTURES

from .scene import MATERIALS, SHAPES, SKIES, Preset, Scene, SceneError, Sun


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
        entry = reg.get(str(data[key]))
    except UsageError as e:
        raise SceneError(f"{where}: {e}") from None
    cls, fixed = (entry.cls, entry.fixed) if isinstance(entry, Preset) else (entry, {})
    return _instantiate(cls, {k: v for k, v in data.items() if k != key}, where, fixed)


def _instantiate(cls: type, data: dict[str, Any], where: str, fixed: dict | None = None) -> Any:
    fixed = fixed or {}
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name not in fixed}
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
            kw[name] = None if value is None else _build(SOLID_TEXTURES, "kind", value, sub)
        else:
            kw[name] = _convert(value, str(fields[name].type), sub)
    try:
        return cls(**fixed, **kw)
    except (UsageError, TypeError) as e:  # SceneError is a UsageError
        raise SceneError(f"{where}: {e}") from None


def _sun(data: Any) -> Sun:
    """The scene file's sun: ``radius_deg`` (degrees, default 0.27) becomes the radius
    in radians of :class:`Sun`."""
    if not isinstance(data, dict):
        raise SceneError(f"scene.sun: expected a table/object, got {data!r}")
    d = dict(data)
    if "radius" in d:
        raise SceneError("scene.sun: unknown key(s) ['radius'] (valid: direction, radiance, "
                         "radius_deg)")  # fmt: skip
    if "radius_deg" in d:
        deg = _convert(d.pop("radius_deg"), "float", "scene.sun.radius_deg")
        d["radius"] = math.radians(deg)
    return _instantiate(Sun, d, "scene.sun")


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
    sun = None if sun_d is None else _sun(sun_d)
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
    """Parse a TOML scene description (see :func:`scene_from_dict`)."""
    import tomllib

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
