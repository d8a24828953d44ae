"""Engine-ready image-based lighting: one file (or folder) a renderer loads.

``envmap.export(chain_or_map, path, format=...)`` writes a prefiltered mip chain as a
KTX2, DDS or KTX1 cube map with every level, a Filament (cmgen-style) folder, a glTF
``EXT_lights_image_based`` light or a three.js folder, with the diffuse term as SH (or
an irradiance cube) and, in the file's own metadata where the format has room, the
orientation, lobe, level mapping and encoding range (:mod:`envmap.export.targets`).
:func:`read_chain` reads KTX2, DDS and KTX1 cubes back (``envmap.load`` reads one level
of them, ``part=`` the level).  docs/export.md has the details.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from ..envmap import EnvMap
from ..errors import InputFileError, OutputFileError, UsageError
from .encodings import ENCODINGS, Encoding, max3
from .readback import is_exported, read_cube
from .targets import EXPORT_FORMATS, MAPPING_TEXT, ExportFormat, format_for

#: cube face size of an exported irradiance cube (``irradiance='cube'``; E/π, order-2 SH)
IRRADIANCE_CUBE_SIZE = 32


def _linear_ggx_chain(em: EnvMap, levels: int, size: int, method: str):
    """A GGX chain whose level ``m`` has roughness ``m/(M − 1)`` (EXT_lights_image_based),
    each level filtered from the full-resolution source by :data:`GGX_METHODS`."""
    from .. import projections
    from ..prefilter.methods import GGX_METHODS
    from ..prefilter.mipchain import MipChain, chain_source

    run = GGX_METHODS.get(method)
    cube = projections.get("cubemap")
    src = chain_source(em, GGX_METHODS.canonical(method), cube)
    rough = [m / (levels - 1) if levels > 1 else 0.0 for m in range(levels)]
    out = []
    for m, r in enumerate(rough):
        n = max(1, size >> m)
        lv = em.to("cubemap", size=n, filter="area") if r == 0 else run(src, r, cube, n)
        out.append(lv.add_provenance(f"mip level {m}/{levels} lobe=ggx r={r:.4g} (linear)"))
    blinn = [2.0 / max(r * r, 1e-3) ** 2 - 2.0 for r in rough]
    return MipChain(tuple(out), "ggx", tuple(b / 4 for b in blinn), tuple(blinn),
                    roughness=tuple(rough))  # fmt: skip


def build_chain(
    em: EnvMap,
    fmt: ExportFormat,
    lobe: str | None = None,
    size: int | None = None,
    levels: int | str | None = None,
    method: str = "auto",
):
    """The chain ``fmt`` holds, from a map: :func:`envmap.prefilter.build_mipchain`
    (cube levels), or for ``gltf-ibl`` GGX levels at linear roughness, default down to
    16² (the extension asks for a lowest mip "say, 16×16" at roughness 1)."""
    from ..prefilter import build_mipchain, get_lobe

    lob = get_lobe(lobe or fmt.default_lobe).name
    key = fmt.mapping(lob)
    n0 = int(size if size is not None else em.size)
    if key == "linear":  # the extension's own rule: levels down to 16² (auto or default)
        m = max(1, int(math.log2(max(1, n0))) - 3) if levels in (None, "auto") else int(levels)
        return _linear_ggx_chain(em, m, n0, method)
    if levels == "auto":
        raise UsageError("--levels auto designs a chain whose face sizes follow each level's "
                         "lobe and do not halve, which a texture's mip levels must; give a "
                         "number of levels, or none for the full chain")  # fmt: skip
    return build_mipchain(em, lobe=lob, levels=levels, size=n0, to="cubemap", method=method)


#: cube sources larger than this are reduced to it before the SH projection
SH_CUBE_SIZE = 32


def sh_reduced(em: EnvMap) -> EnvMap:
    """The map the export's SH are projected from: a cube map of face size
    ``N > 32`` (``N`` a multiple of 32) is reduced to 6×32² by solid-angle weighted
    block means (each block keeps its flux ``Σ Ω L`` and its exact solid angle), so the
    projection costs 6·32² basis evaluations instead of 6N².  On dawn.exr at 6×256²
    the order-2 coefficients move by 4.6e-4 of the largest (1.1e-4 at 64², 4.7e-3 at
    16²); every other map is used as it is (a lat-long has a separable projection)."""
    n = em.size
    if em.projection.name != "cubemap" or n <= SH_CUBE_SIZE or n % SH_CUBE_SIZE:
        return em
    k, b = SH_CUBE_SIZE, n // SH_CUBE_SIZE
    om = em.solid_angle
    c = em.pixels.shape[-1]
    # Ω L per texel in float32, block sums in float64: rows of a block first (a
    # contiguous reduction), then its columns — 6× faster than one sum over both axes
    fl = np.asarray(em.pixels) * om.astype(np.float32)[..., None]
    flux = fl.reshape(6, k, b, k * b * c).sum(axis=2, dtype=np.float64)
    flux = flux.reshape(6, k, k, b, c).sum(axis=3)
    area = om.reshape(6, k, b, k, b).sum(axis=(2, 4))
    return EnvMap((flux / area[..., None]).astype(np.float32), "cubemap", em.meta)


def sh_json(source: EnvMap) -> dict[str, Any]:
    """Order-2 SH of ``source`` in every form the targets use: ``coefficients``
    (radiance ``L_lm``, envmap basis §4.3), ``irradiance_coefficients``
    (``Â_l L_lm``: ``E(n) = Σ E_lm Y_lm(n)``, without the 1/π), ``threejs`` (27 floats for
    ``SphericalHarmonics3.fromArray``) and ``filament`` (cmgen ``--sh-shader``: ``Ē = E/π``
    pre-scaled); a large cube source is reduced first (:func:`sh_reduced`)."""
    from ..prefilter import irradiance_band_factors, sh_project, sh_to_json

    sh = sh_project(sh_reduced(source), 2)
    out = sh_to_json(sh)
    a = np.repeat(irradiance_band_factors(2), [1, 3, 5])
    out["irradiance_coefficients"] = [[float(v) for v in row] for row in sh.coeffs * a[:, None]]
    out["irradiance"] = "E(n) = Σ_k irradiance_coefficients_k Y_k(n), no 1/π; Ē = E/π"
    return out


#: texels below this share of a level's peak luminance are left out of ``max_rel``
ERROR_FLOOR = 1e-3


def level_error(got: EnvMap, ref: EnvMap, r_max: float | None = None) -> dict[str, float]:
    """What an encoding kept of one level: ``rel_rmse`` (solid-angle weighted relative
    RMSE of luminance, docs/conventions.md §6, as :func:`envmap.metrics.rel_rmse`),
    ``max_rel`` (``max |ΔY|/Y`` over texels with ``Y ≥`` :data:`ERROR_FLOOR` of the
    level's peak) and ``clipped`` (share of texels whose largest channel exceeds
    ``r_max``; 0 without a range)."""
    from ..metrics import REC709_Y

    def lum(px: np.ndarray) -> np.ndarray:  # float32 texels, no BLAS call (tiny last axis)
        p = np.asarray(px, dtype=np.float32)
        return sum(np.float32(k) * p[..., c] for c, k in enumerate(REC709_Y))

    r = np.asarray(ref.pixels, dtype=np.float32)[..., :3]
    y, yg = lum(r), lum(got.pixels)
    keep = y >= ERROR_FLOOR * y.max() if y.max() > 0 else np.zeros(y.shape, bool)
    rel = np.abs(yg - y)[keep] / y[keep]
    w = ref.solid_angle  # sqrt(Σ Ω ΔY² / Σ Ω Y²), summed in float64
    num, den = np.sum(w * (yg - y).astype(np.float64) ** 2), np.sum(w * y.astype(np.float64) ** 2)
    return {
        "rel_rmse": float(np.sqrt(num / den)) if den > 0 else 0.0,
        "max_rel": float(rel.max()) if rel.size else 0.0,
        "clipped": float(np.mean(max3(r) > r_max)) if r_max else 0.0,
    }


def encoding_error(chain, encoding: str, raw: list | None = None) -> list[dict[str, float]]:
    """:func:`level_error` of every level of ``chain`` encoded with ``encoding`` and
    decoded again (what a reader of the exported file gets), level 0 first; ``raw``: the
    levels' texels if already encoded."""
    enc = ENCODINGS.get(encoding)
    raw = raw if raw is not None else [enc.to_bytes(lv.pixels) for lv in chain.levels]
    return [level_error(lv.with_pixels(enc.from_bytes(b)), lv, enc.range)
            for lv, b in zip(chain.levels, raw, strict=True)]  # fmt: skip


def _check_chain(chain, fmt: ExportFormat) -> None:
    if chain.projection.name != "cubemap":
        raise UsageError(f"{fmt.name} holds cube maps; the chain is {chain.projection.name}")
    n0 = chain.levels[0].size
    for m, lv in enumerate(chain.levels):
        if lv.size != max(1, n0 >> m):
            raise UsageError(f"{fmt.name}: level {m} is {lv.size}², a mip chain needs "
                             f"{max(1, n0 >> m)}²")  # fmt: skip
    if fmt.power_of_two and n0 & (n0 - 1):
        raise UsageError(f"{fmt.name} needs a power-of-two face size, the chain has {n0}")
    key = fmt.mapping(chain.lobe)
    if key == "linear":
        want = [m / (chain.num_levels - 1) if chain.num_levels > 1 else 0.0
                for m in range(chain.num_levels)]  # fmt: skip
        if chain.roughness is None or not np.allclose(chain.roughness, want, atol=1e-6):
            raise UsageError(f"{fmt.name} needs levels at roughness m/(M − 1); this ggx chain "
                             "uses Filament's mapping (export the probe instead)")  # fmt: skip
    elif key == "filament" and chain.roughness is None:
        raise UsageError(f"{fmt.name} needs a ggx chain, got {chain.lobe}")


def export(
    chain_or_map: Any,
    path: str | os.PathLike,
    format: str | None = None,  # noqa: A002
    *,
    lobe: str | None = None,
    size: int | None = None,
    levels: int | str | None = None,
    encoding: str | None = None,
    irradiance: str = "sh",
    supercompression: str = "none",
    method: str = "auto",
    sh_source: EnvMap | None = None,
    force: bool = False,
) -> list[str]:
    """Write an engine-ready IBL file (or folder).

    Parameters
    ----------
    chain_or_map : MipChain or EnvMap
        A cube-map :class:`~envmap.prefilter.MipChain`, or a map of any projection,
        prefiltered first (``lobe``, ``size``, ``levels``, ``method``).
    path : str or path-like
        Output file (``.ktx2``, ``.dds``, ``.ktx``, ``.gltf``) or folder (``filament``,
        ``threejs``).
    format : str, optional
        :data:`EXPORT_FORMATS` name; default from the extension.
    lobe : str, optional
        Lobe of a chain built here (default ``ggx``); must be one the format can name.
    size, levels : int, optional
        Level-0 face size and number of levels of a chain built here (default: the map's
        size, the full chain down to 1²; ``gltf-ibl``: down to 16²).  ``levels='auto'``
        is passed to the prefilter's level planner where it has one, else a UsageError.
    encoding : str, optional
        :data:`ENCODINGS` name; default the format's first (``rgba16f``; glTF ``rgbd``).
    irradiance : {'sh', 'cube'}
        The diffuse term: order-2 SH (always stored where the format has room) and, for
        ``cube``, an extra ``OUT_irradiance`` cube (32², Ē = E/π) in the same format.
    supercompression : {'none', 'zstd'}
        KTX2 (and the three.js KTX2) only.
    sh_source : EnvMap, optional
        Map the SH are projected from (default the input map, or the chain's level 0).
    force : bool
        Overwrite existing outputs.

    Returns
    -------
    list of str
        Files written.

    Raises
    ------
    UsageError
        An encoding, lobe, level mapping, irradiance form or size the format cannot
        hold (checked before anything is built or written).
    OutputFileError
        An existing output without ``force``; a failed write (nothing is left behind).
    """
    from ..hdr.atomic import _check_target, _write_atomically
    from ..prefilter import MipChain

    p = os.fspath(path)
    fmt = format_for(p, format)
    enc = ENCODINGS.get(encoding).name if encoding is not None else fmt.encodings[0]
    if irradiance not in ("sh", "cube"):
        raise UsageError(f"irradiance must be sh or cube, got {irradiance!r}")
    if supercompression != "none" and fmt.name not in ("ktx2", "threejs"):
        raise UsageError(f"{fmt.name} has no supercompression (KTX2 only)")
    fmt.check(enc, irradiance, size)
    if isinstance(chain_or_map, MipChain):
        if size is not None or levels is not None or method != "auto":
            raise UsageError("size=, levels= and method= build a chain from a map; this "
                             f"chain already has {chain_or_map.num_levels} levels of "
                             f"{chain_or_map.levels[0].size}²")  # fmt: skip
        if lobe is not None and chain_or_map.lobe != lobe:
            raise UsageError(f"the chain's lobe is {chain_or_map.lobe}, not {lobe}")
        chain = chain_or_map
        src = sh_source or chain.levels[0]
    elif isinstance(chain_or_map, EnvMap):
        fmt.mapping(lobe or fmt.default_lobe)
        chain = build_chain(chain_or_map, fmt, lobe, size, levels, method)
        src = sh_source or chain_or_map
    else:
        raise UsageError(f"export needs a MipChain or an EnvMap, got {type(chain_or_map).__name__}")
    _check_chain(chain, fmt)
    from .targets import ibl_meta

    meta = ibl_meta(chain, fmt, enc, sh_json(src), irradiance)
    e = ENCODINGS.get(enc)
    raw = [e.to_bytes(lv.pixels) for lv in chain.levels]  # once, for every file written
    if e.ldr:  # stated in the file (KTX2, glTF, three.js JSON) and by the CLI
        meta["encoding_error"] = encoding_error(chain, enc, raw)
    jobs = fmt.write(chain, raw, p, enc, meta, {"supercompression": supercompression})
    if irradiance == "cube":
        from ..prefilter import SH, sh_irradiance_map
        from ..prefilter import MipChain as _MC

        sh = SH(np.asarray(meta["sh"]["coefficients"]), 2)
        irr = sh_irradiance_map(sh, "cubemap", IRRADIANCE_CUBE_SIZE)
        one = _MC((irr,), chain.lobe, (0.0,), (0.0,), roughness=None if chain.roughness is None
                  else (1.0,))  # fmt: skip
        stem, ext = os.path.splitext(p)
        imeta = {**meta, "irradiance": "cube: Ē = E/π (diffuse radiance, albedo 1), order-2 SH",
                 "levels": 1, "size": IRRADIANCE_CUBE_SIZE}  # fmt: skip
        iraw = [e.to_bytes(irr.pixels)]
        if e.ldr:
            imeta["encoding_error"] = encoding_error(one, enc, iraw)
        jobs += fmt.write(one, iraw, f"{stem}_irradiance{ext}", enc, imeta,
                          {"supercompression": supercompression})  # fmt: skip
    folder = os.path.dirname(os.path.abspath(jobs[0][0]))
    made = None
    if not os.path.isdir(folder) and fmt.extension == "":
        if os.path.exists(folder):
            raise OutputFileError(f"{folder}: exists and is not a folder")
        parent = os.path.dirname(folder)
        if not os.path.isdir(parent):
            raise OutputFileError(f"{p}: directory {parent} does not exist")
        made = folder
    for target, _ in jobs:
        if made is None or os.path.dirname(os.path.abspath(target)) != made:
            _check_target(target, force, [])
        elif os.path.lexists(target) and not force:
            raise OutputFileError(f"{target} exists; use --force (force=True) to overwrite it")
    if made:
        os.mkdir(made)
    try:
        _write_atomically(jobs)
    except BaseException:
        if made:
            import contextlib

            with contextlib.suppress(OSError):
                os.rmdir(made)
        raise
    return [t for t, _ in jobs]


# ---- reading back (read_cube, is_exported: envmap.export.readback) ------------------
def read_chain(path: str | os.PathLike, encoding: str | None = None):
    """A :class:`~envmap.prefilter.MipChain` from an exported cube: KTX2/KTX1 with the
    lobe and per-level parameters of their ``envmap:ibl`` key; an envmap DDS with the
    lobe and gloss of its header tag (the level parameters follow from the mapping the
    export requires: cmft gloss, or Filament's roughness for ``ggx``); any other file
    as a ``ggx`` chain with Filament's roughness per level (cmgen's)."""
    from ..prefilter import MipChain, get_lobe
    from ..prefilter.mipchain import _ggx_levels, level_material_exponent

    got = read_cube(path, encoding)
    lv = tuple(EnvMap(f, "cubemap") for f in got["levels"])
    meta = got["meta"]
    m = len(lv)
    try:
        if "lobe_exponents" in meta:
            r = meta.get("roughness")
            return MipChain(lv, meta["lobe"], tuple(meta["lobe_exponents"]),
                            tuple(meta["material_exponents"]), meta["gloss_scale"],
                            meta["gloss_bias"], None if r is None else tuple(r))  # fmt: skip
        lob = get_lobe(meta.get("lobe") or "ggx")
        if lob.kind == "ggx":
            rough, ns, h = _ggx_levels(m)
            return MipChain(lv, lob.name, tuple(ns), tuple(h), roughness=tuple(rough))
        s, b = meta["gloss_scale"], meta["gloss_bias"]
        h = [level_material_exponent(k, m, s, b) for k in range(m)]
        return MipChain(lv, lob.name, tuple(float(lob.conv(x)) for x in h), tuple(h), s, b)
    except (KeyError, TypeError, ValueError) as e:  # a damaged description
        raise InputFileError(f"{path}: its IBL description does not make a chain ({e})") from None


class _CallablePackage(__import__("types").ModuleType):
    """``envmap.export(chain_or_map, path, format=...)`` is :func:`export`; the package
    stays importable as ``envmap.export``."""

    def __call__(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        return export(*args, **kwargs)


__import__("sys").modules[__name__].__class__ = _CallablePackage

__all__ = [
    "describe_file",
    "format_for",
    "is_exported",
    "ENCODINGS",
    "EXPORT_FORMATS",
    "MAPPING_TEXT",
    "Encoding",
    "ExportFormat",
    "build_chain",
    "encoding_error",
    "export",
    "level_error",
    "read_chain",
    "read_cube",
    "sh_json",
]


def describe_file(path: str | os.PathLike) -> dict[str, Any]:
    """What an exported KTX2/DDS/KTX1 cube says about itself (``envmap info``):
    container, encoding and its range, levels, face size, orientation convention, lobe
    and level mapping (from the KTX2 ``envmap:ibl`` key; DDS has no metadata block, so
    its lobe is reported unknown; KTX1 holds Filament's GGX)."""
    got = read_cube(path)
    fmt = EXPORT_FORMATS.get(got["meta"].get("format") or got["container"])
    meta = got["meta"]
    enc = ENCODINGS.get(got["encoding"])
    out = {
        "container": got["container"],
        "encoding": enc.name,
        "range": meta.get("range", enc.range) or "none (float encoding)",
        "levels": len(got["levels"]),
        "size": int(got["levels"][0].shape[1]),
        "orientation": fmt.orientation,
        "lobe": meta.get("lobe"),
        "mapping": meta.get("mapping"),
        "irradiance": meta.get("irradiance"),
        "sh": "sh" in got.get("keyvalues", {}) or bool(meta.get("sh")),
        "encoding_error": meta.get("encoding_error"),
    }
    if got["container"] == "ktx1" and not meta:  # another cmgen-style file: Filament's GGX
        out["lobe"], out["mapping"] = "ggx", MAPPING_TEXT["filament"]
    elif out["lobe"] and not out["mapping"]:  # a DDS's tag names the lobe only
        out["mapping"] = MAPPING_TEXT[fmt.mapping(out["lobe"])]
    return out
