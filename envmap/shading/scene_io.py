"""Shading scenes from TOML (or JSON) files.

Structure (every table optional except ``camera``; see docs/shading.md)::

    [camera]        eye, target, up, width, height, projection, fov_deg, ortho_height,
                    samples_per_axis
    [materials.NAME] kind = "phong" | "blinn_phong" | "phong_normalized" | … , C_D, C_S,
                    k_A, k_D, k_S, exponent, texture = {kind = "image", path = …} | {kind =
                    "checker", …}, bump = {path = "height.png", scale = 0.02}
    [[objects]]     shape = "sphere" | "plane" | "box" | "mesh", its fields, material
    [[lights]]      kind = "ambient" | "directional" | "point" | "rect" | "sphere", fields
    [environment]   probe (a file), chain (a mip-chain folder or .exr), irradiance (an
                    Ē map used instead of SH), sh_order,
                    chain_size, chain_method, split_sun, scale, specular_integral
                    (``chain`` or ``exact``, :data:`~envmap.shading.ibl.SPECULAR_INTEGRALS`)
    [render]        terms = [...], shadows, background

Names resolve through the registries of :mod:`camera`, :mod:`materials`,
:mod:`textures`, :mod:`shapes` and :mod:`lights`.  Relative paths are relative to the
scene file.  Every problem is one :class:`~envmap.errors.InputFileError` naming the
file and the entry (``scene.toml: objects[2].material: unknown material 'rde' …``).
"""

from __future__ import annotations

import dataclasses
import inspect
import json
from pathlib import Path
from typing import Any

from ..errors import EnvmapError, InputFileError, UsageError
from ..registry import Registry

TOP_KEYS = ("camera", "materials", "objects", "lights", "environment", "render")
ENV_KEYS = (
    "probe",
    "chain",
    "irradiance",
    "sh_order",
    "chain_size",
    "chain_method",
    "split_sun",
    "scale",
    "specular_integral",
)
RENDER_KEYS = ("terms", "shadows", "background")


def _fields(obj: Any) -> set[str]:
    if dataclasses.is_dataclass(obj):
        return {f.name for f in dataclasses.fields(obj) if f.init}
    return set(inspect.signature(obj).parameters)


def _plain(v: Any) -> Any:
    return tuple(_plain(x) for x in v) if isinstance(v, list) else v


def build_from_table(reg: Registry, key: str, data: Any, where: str, **extra: Any) -> Any:
    """Instantiate ``reg[data[key]]`` with the table's other entries (lists become
    tuples); unknown keys and bad values raise :class:`InputFileError` naming ``where``."""
    if not isinstance(data, dict):
        raise InputFileError(f"{where}: expected a table, got {data!r}")
    if key not in data:
        raise InputFileError(f"{where}: missing {key!r} (one of {', '.join(reg.names())})")
    try:
        cls = reg.get(str(data[key]))
    except UsageError as e:
        raise InputFileError(f"{where}.{key}: {e}") from None
    kw = {k: _plain(v) for k, v in data.items() if k != key}
    kw.update(extra)
    target = cls if dataclasses.is_dataclass(cls) else _material_fields()
    unknown = sorted(set(kw) - _fields(target))
    if unknown:
        raise InputFileError(
            f"{where}: unknown key(s) {unknown} (valid: {', '.join(sorted(_fields(target)))})"
        )
    try:
        return cls(**kw)
    except (EnvmapError, TypeError, ValueError) as e:
        raise InputFileError(f"{where}: {' '.join(str(e).split())}") from None


def _material_fields() -> Any:
    from .materials import Material

    return Material


def _read(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise InputFileError(f"{path}: cannot read: {e.strerror or e}") from None
    try:
        if path.suffix.lower() == ".json":
            return json.loads(text)
        import tomllib

        return tomllib.loads(text)
    except (ValueError, json.JSONDecodeError) as e:  # TOMLDecodeError is a ValueError
        raise InputFileError(f"{path}: not a valid scene file: {e}") from None


def load_texture(data: dict[str, Any], where: str, base: Path | None = None) -> Any:
    """A texture from a scene-file table ``{kind = ..., ...}`` (paths relative to
    ``base``); errors name ``where``."""
    from .textures import TEXTURES

    data = dict(data)
    if base is not None and "path" in data:
        data["path"] = str((base / str(data["path"])).resolve())
    try:
        return build_from_table(TEXTURES, "kind", data, where)
    except InputFileError as e:
        raise InputFileError(f"{where}: {e}") from None


def _material(name: str, data: Any, where: str, base: Path) -> Any:
    from .materials import MATERIALS
    from .textures import HeightMap, ImageTexture

    if not isinstance(data, dict):
        raise InputFileError(f"{where}: expected a table, got {data!r}")
    data = dict(data)
    data.setdefault("kind", "phong")
    extra = {}
    if "texture" in data:
        extra["texture"] = load_texture(data.pop("texture"), f"{where}.texture", base)
    if "bump" in data:
        b = data.pop("bump")
        if not isinstance(b, dict) or "path" not in b:
            raise InputFileError(f"{where}.bump: expected {{path = ..., scale = ...}}")
        b = dict(b)
        scale = b.pop("scale", 0.05)
        tex = load_texture({"kind": "image", **b}, f"{where}.bump", base)
        if not isinstance(tex, ImageTexture):
            raise InputFileError(f"{where}.bump: must be an image height map")
        extra["bump"] = HeightMap(tex, float(scale))
    return build_from_table(MATERIALS, "kind", data, where, **extra)


def load_shading_scene(
    path: str | Path,
    *,
    env: Any = None,
    chain: Any = None,
    negative: str = "clamp",
    specular_integral: str | None = None,
) -> tuple[Any, dict[str, Any]]:
    """Read a scene file.

    Parameters
    ----------
    path : path
    env : EnvMap, optional
        Overrides ``environment.probe`` (the CLI's ``--env``).
    chain : MipChain, optional
        Overrides ``environment.chain`` (``--chain``).
    negative : {'clamp', 'keep'}
        Value policy for negative texels of the environment (``--negative``; see
        :func:`envmap.shading.prepare_environment`).
    specular_integral : str, optional
        Overrides ``environment.specular_integral`` (``--specular-integral``;
        :data:`~envmap.shading.ibl.SPECULAR_INTEGRALS`).

    Returns
    -------
    (ShadingScene, dict)
        The scene and the render options (``terms``, ``shadows``, ``background``).
    """
    from .camera import Camera
    from .lights import LIGHTS
    from .render import TERMS, ShadingScene
    from .shapes import SHAPES

    p = Path(path)
    data = _read(p)
    base = p.parent
    name = p.name
    try:
        unknown = sorted(set(data) - set(TOP_KEYS))
        if unknown:
            raise InputFileError(f"unknown key(s) {unknown} (valid: {', '.join(TOP_KEYS)})")
        if "camera" not in data:
            raise InputFileError("missing [camera]")
        cam = data["camera"]
        if not isinstance(cam, dict):
            raise InputFileError("camera: expected a table")
        bad = sorted(set(cam) - _fields(Camera))
        if bad:
            raise InputFileError(f"camera: unknown key(s) {bad} (valid: "
                                 f"{', '.join(sorted(_fields(Camera)))})")  # fmt: skip
        try:
            camera = Camera(**{k: _plain(v) for k, v in cam.items()})
        except (EnvmapError, TypeError, ValueError) as e:
            raise InputFileError(f"camera: {e}") from None
        mats_d = data.get("materials", {})
        if not isinstance(mats_d, dict):
            raise InputFileError("materials: expected a table of named materials")
        materials = {k: _material(k, v, f"materials.{k}", base) for k, v in mats_d.items()}
        shapes = []
        for i, o in enumerate(data.get("objects", [])):
            o = dict(o) if isinstance(o, dict) else o
            if isinstance(o, dict) and "path" in o:
                o["path"] = str((base / str(o["path"])).resolve())
            s = build_from_table(SHAPES, "shape", o, f"objects[{i}]")
            if s.material != "default" and s.material not in materials:
                raise InputFileError(
                    f"objects[{i}].material: unknown material {s.material!r} (defined: "
                    f"{', '.join(sorted(materials)) or 'none'})"
                )
            shapes.append(s)
        lights = tuple(
            build_from_table(LIGHTS, "kind", lt, f"lights[{i}]")
            for i, lt in enumerate(data.get("lights", []))
        )
        environment = _environment(data.get("environment"), base, env, chain, negative,
                                   specular_integral)  # fmt: skip
        opts = dict(data.get("render", {}))
        bad = sorted(set(opts) - set(RENDER_KEYS))
        if bad:
            raise InputFileError(f"render: unknown key(s) {bad} (valid: {', '.join(RENDER_KEYS)})")
        terms = opts.get("terms")
        if terms is not None:
            wrong = sorted(set(terms) - set(TERMS))
            if wrong:
                raise InputFileError(f"render.terms: unknown {wrong} (valid: {', '.join(TERMS)})")
        scene = ShadingScene(camera, tuple(shapes), materials, lights, environment)
    except InputFileError as e:
        raise InputFileError(f"{name}: {e}") from None
    return scene, {"terms": terms, "shadows": bool(opts.get("shadows", True)),
                   "background": bool(opts.get("background", True))}  # fmt: skip


def _environment(data: Any, base: Path, env: Any, chain: Any, negative: str = "clamp",
                 specular_integral: str | None = None) -> Any:  # fmt: skip
    from .ibl import prepare_environment

    if data is None and env is None:
        if chain is not None:
            raise InputFileError("a chain was given but the scene has no [environment] "
                                 "(and no --env)")  # fmt: skip
        return None
    data = dict(data or {})
    bad = sorted(set(data) - set(ENV_KEYS))
    if bad:
        raise InputFileError(f"environment: unknown key(s) {bad} (valid: {', '.join(ENV_KEYS)})")
    if env is None:
        if "probe" not in data:
            raise InputFileError("environment: missing 'probe' (or pass --env)")
        from .. import load

        env = load(str((base / str(data["probe"])).resolve()))
    if chain is None and "chain" in data:
        chain = load_chain(str((base / str(data["chain"])).resolve()))
    irr = None
    if "irradiance" in data:
        from .. import load

        irr = load(str((base / str(data["irradiance"])).resolve()))
    try:
        return prepare_environment(
            env,
            sh_order=int(data.get("sh_order", 2)),
            chain=chain,
            chain_size=int(data.get("chain_size", 64)),
            chain_method=str(data.get("chain_method", "auto")),
            # a given chain already holds the sun: split it only for a chain built here
            split_sun=bool(data.get("split_sun", chain is None)),
            scale=float(data.get("scale", 1.0)),
            irradiance=irr,
            negative=negative,
            specular_integral=specular_integral
            or str(data.get("specular_integral", "chain")),
        )
    except (UsageError, TypeError, ValueError) as e:
        raise InputFileError(f"environment: {' '.join(str(e).split())}") from None


def load_chain(path: str) -> Any:
    """A mip chain from a folder (``manifest.json``) or a mip-mapped EXR."""
    from ..prefilter import load_mipchain, load_mipchain_exr

    return load_mipchain(path) if Path(path).is_dir() else load_mipchain_exr(path)
