"""Prefiltered mip chains: gloss → level mapping (CONVENTIONS §3.5), build, lookup, I/O.

Level ``m`` of ``M`` has size ``N_m = max(1, N_0 >> m)``, glossiness
``g_m = 1 − m/(M − 1)``, material exponent ``h_m = 2^{s·g_m + b}`` and is filtered with the
Phong exponent ``n_m = conv(h_m)`` of the lobe (:mod:`envmap.prefilter.lobes`).  A
material exponent ``h`` is looked up at the fractional level
``m(h) = (M − 1)(1 − (log2 h − b)/s)``, clamped to ``[0, M − 1]``, trilinearly.

Files: :func:`save_mipchain` writes one image per level plus ``manifest.json``;
:func:`save_mipchain_exr` one tiled, mip-mapped float OpenEXR (one MIP level per chain
level, :mod:`envmap.prefilter.mipchain_exr`).  Both read back bit-exactly.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import projections
from ..envmap import EnvMap
from ..errors import InputFileError, OutputFileError, UsageError
from ..registry import Registry
from .brute import prefilter_brute
from .lobes import get_lobe, phong_hwhm

MANIFEST = "manifest.json"
MANIFEST_VERSION = 1


def level_material_exponent(m: ArrayLike, levels: int, scale: float = 10.0, bias: float = 1.0):
    """``h_m = 2^{s·(1 − m/(M−1)) + b}`` (§3.5); a one-level chain is level 0 (g = 1)."""
    m = np.asarray(m, dtype=np.float64)
    g = 1.0 - m / (levels - 1) if levels > 1 else np.ones_like(m)
    h = np.exp2(scale * g + bias)
    return float(h) if h.ndim == 0 else h


def material_exponent_level(h: ArrayLike, levels: int, scale: float = 10.0, bias: float = 1.0):
    """``m(h) = (M − 1)(1 − (log2 h − b)/s)`` clamped to ``[0, M − 1]`` (fractional)."""
    h = np.asarray(h, dtype=np.float64)
    with np.errstate(divide="ignore"):
        m = (levels - 1) * (1.0 - (np.log2(np.maximum(h, 0.0)) - bias) / scale)
    m = np.clip(np.nan_to_num(m, nan=levels - 1.0, posinf=levels - 1.0), 0.0, levels - 1.0)
    return float(m) if m.ndim == 0 else m


@dataclass(frozen=True)
class MipChain:
    """A prefiltered chain of environment maps (level 0 sharpest).

    Attributes
    ----------
    levels : tuple of EnvMap
        Level ``m`` at size ``max(1, N_0 >> m)``, all in one projection.
    lobe : str
        Lobe registry name (:data:`envmap.prefilter.lobes.LOBES`).
    exponents : tuple of float
        Phong exponent ``n_m`` each level was filtered with.
    material_exponents : tuple of float
        Material exponent ``h_m`` of each level.
    gloss_scale, gloss_bias : float
        ``s`` and ``b`` of §3.5.
    """

    levels: tuple[EnvMap, ...]
    lobe: str
    exponents: tuple[float, ...]
    material_exponents: tuple[float, ...]
    gloss_scale: float = 10.0
    gloss_bias: float = 1.0

    def __post_init__(self) -> None:
        k = len(self.levels)
        if k == 0 or len(self.exponents) != k or len(self.material_exponents) != k:
            raise UsageError("a MipChain needs ≥ 1 level and one exponent pair per level")
        if len({lv.projection for lv in self.levels}) != 1:
            raise UsageError("all levels of a MipChain must share one projection")
        object.__setattr__(self, "levels", tuple(self.levels))
        object.__setattr__(self, "exponents", tuple(float(x) for x in self.exponents))
        object.__setattr__(
            self, "material_exponents", tuple(float(x) for x in self.material_exponents)
        )

    @property
    def num_levels(self) -> int:
        return len(self.levels)

    @property
    def projection(self):
        return self.levels[0].projection

    def level_to_exponent(self, m: ArrayLike):
        """Material exponent ``h`` of (fractional) level ``m`` (§3.5)."""
        return level_material_exponent(m, self.num_levels, self.gloss_scale, self.gloss_bias)

    def exponent_to_level(self, h: ArrayLike):
        """Fractional level ``m(h)`` for material exponent ``h``, clamped (§3.5)."""
        return material_exponent_level(h, self.num_levels, self.gloss_scale, self.gloss_bias)

    def lookup(self, dirs: ArrayLike, h: ArrayLike, filter: str = "bilinear") -> NDArray:  # noqa: A002
        """Prefiltered radiance for reflected directions ``dirs (..., 3)`` and material
        exponent(s) ``h`` (scalar or broadcastable to ``dirs.shape[:-1]``) → ``(..., C)``
        float32: ``filter`` lookups (:func:`envmap.sample`) in the two levels bracketing
        ``m(h)``, blended linearly in ``m`` (float64).  At integer ``m`` this is exactly
        that level's lookup."""
        from ..sampling import sample

        d = np.asarray(dirs, dtype=np.float64)
        if d.shape[-1:] != (3,):
            raise UsageError(f"directions must have shape (..., 3), got {d.shape}")
        lead = d.shape[:-1]
        m = np.broadcast_to(np.asarray(self.exponent_to_level(h)), lead).reshape(-1)
        d = d.reshape(-1, 3)
        m0 = np.floor(m).astype(np.int64)
        m1 = np.minimum(m0 + 1, self.num_levels - 1)
        t = m - m0
        out = np.zeros((d.shape[0], self.levels[0].channels))
        for k in np.union1d(m0, m1[t > 0]):
            w = np.where(m0 == k, 1.0 - t, 0.0) + np.where((m1 == k) & (t > 0), t, 0.0)
            sel = w > 0
            if np.any(sel):
                val = sample(self.levels[int(k)], d[sel], filter).astype(np.float64)
                out[sel] += w[sel, None] * val
        return out.astype(np.float32).reshape(lead + (out.shape[-1],))


# ---- building -------------------------------------------------------------------------
#: ``method(source EnvMap, phong n, projection, size) → EnvMap`` (one level)
METHODS: Registry[Callable[..., EnvMap]] = Registry("prefilter method")
METHODS.add("brute", lambda src, n, proj, size: prefilter_brute(src, n, proj, size))


def _sh_method(src: EnvMap, n: float, proj, size: int) -> EnvMap:
    from .shfilter import prefilter_sh

    return prefilter_sh(src, n, proj, size)


METHODS.add("sh", _sh_method)


def _fis_method(src: EnvMap, n: float, proj, size: int) -> EnvMap:
    from .fis import prefilter_fis

    return prefilter_fis(src, n, proj, size)


METHODS.add("fis", _fis_method)


def _spatial_method(src: EnvMap, n: float, proj, size: int) -> EnvMap:
    from .spatial import prefilter_spatial

    return prefilter_spatial(src, n, proj, size, source_size=src.size)


METHODS.add("spatial", _spatial_method)


def _auto_method(src: EnvMap, n: float, proj, size: int) -> EnvMap:
    from .planner import prefilter_auto

    return prefilter_auto(src, n, proj, size)


METHODS.add("auto", _auto_method)


def _equivalent_cube_size(em: EnvMap) -> int:
    """Face size of a cube map with as many texels as ``em`` has valid ones."""
    return max(1, int(round(math.sqrt(int(em.valid.sum()) / 6.0))))


def source_size_for(n: float, max_size: int) -> int:
    """Cube face size of the source a level with Phong exponent ``n`` is filtered from.

    Rule: the largest (centre) texel of the face, ``atan(2/N)``, spans at most a quarter
    of the lobe HWHM θ½ (§3.2), ``N ≥ 4 / tan(θ½ / 2)``, so the HWHM covers ≥ 4 source
    texels; and ``N`` is the input's size halved a whole number of times (``max_size >>
    k``), so the antialiased downsampling is an exact solid-angle-weighted box average
    rather than a resampling at a fractional ratio (which measurably biased the blurry
    levels next to a bright sun: 1e-2 vs brute at HWHM ≥ 2 texels, fractional sizes).
    Never above ``max_size`` (the input's resolution).
    """
    half = float(phong_hwhm(n)) / 2.0
    need = math.ceil(4.0 / math.tan(half)) if half > 0 else max_size
    size = int(max_size)
    while size % 2 == 0 and size // 2 >= max(1, need):
        size //= 2
    return size


def build_mipchain(
    em: EnvMap,
    lobe: str = "phong",
    levels: int | None = None,
    size: int | None = None,
    to: str = "cubemap",
    gloss_scale: float = 10.0,
    gloss_bias: float = 1.0,
    method: str = "brute",
) -> MipChain:
    """Prefilter ``em`` into a §3.5 mip chain.

    Parameters
    ----------
    em : EnvMap
        Source radiance.
    lobe : str
        Lobe name (``phong``, ``phongbrdf``, ``blinn_phong``, ``blinnbrdf``, ``cosine``).
    levels : int, optional
        ``M``; default ``floor(log2 N_0) + 1`` (down to one texel).
    size : int, optional
        ``N_0``; default the input's (:attr:`EnvMap.size`).
    to : str
        Projection of the levels.
    gloss_scale, gloss_bias : float
        ``s`` and ``b`` of §3.5.
    method : str
        Filter method (:data:`METHODS`): ``brute`` (direct discrete integral), ``sh``
        (frequency space, for wide lobes; capped order for narrow ones) or ``fis``
        (filtered importance sampling, 64 samples) or ``spatial`` (sparse lobe-truncated
        kernel over the texels inside the cut-off cone, ε = 1e-4) or ``auto`` (per level
        the cheaper of ``sh`` and ``spatial`` predicted to meet 1e-3,
        :mod:`envmap.prefilter.planner`).

    Notes
    -----
    Each level is filtered from a cube map made with ``envmap.convert(..., filter='area')``
    at :func:`source_size_for` ``(n_m, N_in)`` (``N_in`` = the input's equivalent cube face
    size); levels whose lobe is narrower than the input allows fall back to the discrete
    kernel normalisation (:func:`~envmap.prefilter.brute.prefilter_brute`, ``auto``).
    """
    lob = get_lobe(lobe)
    run = METHODS.get(method)
    proj = projections.get(to)
    n0 = int(em.size if size is None else size)
    if n0 < 1:
        raise UsageError(f"size must be ≥ 1, got {n0}")
    m_count = int(levels) if levels is not None else int(math.floor(math.log2(n0))) + 1
    if m_count < 1:
        raise UsageError(f"levels must be ≥ 1, got {m_count}")
    h = [level_material_exponent(m, m_count, gloss_scale, gloss_bias) for m in range(m_count)]
    ns = [float(lob.conv(x)) for x in h]
    n_in = _equivalent_cube_size(em)
    out, cache = [], {}
    for m, n in enumerate(ns):
        s = source_size_for(n, n_in)
        if s not in cache:
            same = em.projection.name == "cubemap" and em.size == s
            cache[s] = em if same else em.to("cubemap", size=s, filter="area")
        lv = run(cache[s], n, proj, max(1, n0 >> m))
        out.append(lv.add_provenance(f"mip level {m}/{m_count} lobe={lob.name} h={h[m]:g}"))
    return MipChain(tuple(out), lob.name, tuple(ns), tuple(h), float(gloss_scale),
                    float(gloss_bias))  # fmt: skip


# ---- files ----------------------------------------------------------------------------
def save_mipchain(
    chain: MipChain, folder: str | os.PathLike, layout: str = "hstrip", force: bool = False
) -> list[str]:
    """Write ``level_00.exr`` … (float EXR, cube maps in ``layout``) and ``manifest.json``.

    Returns the files written (levels, then the manifest).  Existing files are only
    overwritten with ``force``.
    """
    from .. import save

    folder = Path(folder)
    man_path = folder / MANIFEST
    if man_path.exists() and not force:
        raise OutputFileError(f"{man_path} exists (pass force=True to overwrite)")
    folder.mkdir(parents=True, exist_ok=True)
    cube = chain.projection.image_ndim == 3
    lay = layout if cube else None
    written, entries = [], []
    for m, lv in enumerate(chain.levels):
        name = f"level_{m:02d}.exr"
        written += save(lv, folder / name, layout=lay, force=force, dtype="float")
        entries.append({"file": name, "size": lv.size, "exponent": chain.exponents[m],
                        "material_exponent": chain.material_exponents[m]})  # fmt: skip
    manifest: dict[str, Any] = {
        "format": "envmap-mipchain",
        "version": MANIFEST_VERSION,
        "lobe": chain.lobe,
        "projection": chain.projection.name,
        "layout": lay,
        "gloss_scale": chain.gloss_scale,
        "gloss_bias": chain.gloss_bias,
        "levels": entries,
    }
    tmp = man_path.with_name(MANIFEST + ".tmp")
    tmp.write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, man_path)
    return [str(p) for p in written] + [str(man_path)]


def load_mipchain(folder: str | os.PathLike) -> MipChain:
    """Read a chain written by :func:`save_mipchain` (float EXR: lossless)."""
    from .. import load

    man_path = Path(folder) / MANIFEST
    try:
        man = json.loads(man_path.read_text(encoding="utf-8"))
        entries = man["levels"]
        opts = {"layout": man["layout"]} if man.get("layout") else {}
        lv = [load(Path(folder) / e["file"], man["projection"], **opts) for e in entries]
        return MipChain(
            tuple(lv),
            str(man["lobe"]),
            tuple(float(e["exponent"]) for e in entries),
            tuple(float(e.get("material_exponent", math.nan)) for e in entries),
            float(man["gloss_scale"]),
            float(man["gloss_bias"]),
        )
    except (OSError, KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, UsageError | InputFileError):
            raise
        raise InputFileError(f"{man_path}: not a readable mip-chain manifest ({exc})") from exc


def save_mipchain_exr(
    chain: MipChain, path: str | os.PathLike, layout: str = "hstrip", force: bool = False
) -> list[str]:
    """One tiled, mip-mapped float EXR, MIP level ``m`` = chain level ``m`` (cube maps in
    ``layout``); see :func:`envmap.prefilter.mipchain_exr.save_mipchain_exr`."""
    from .mipchain_exr import save_mipchain_exr as save_exr

    return save_exr(chain, path, layout=layout, force=force)


def load_mipchain_exr(path: str | os.PathLike) -> MipChain:
    """Read a chain written by :func:`save_mipchain_exr` (bit-exact)."""
    from .mipchain_exr import load_mipchain_exr as load_exr

    return load_exr(path)
