"""A :class:`~envmap.prefilter.mipchain.MipChain` as one tiled, mip-mapped float OpenEXR.

MIP level ``m`` of the file is chain level ``m`` as one image (cube maps in a layout,
``hstrip``: ``6N_m × N_m``).  OpenEXR's ``MIPMAP_LEVELS`` / ``ROUND_DOWN`` mode fixes the
level sizes: level ``k`` is ``max(1, W >> k) × max(1, H >> k)`` down to ``1 × 1``, so the
chain's level shapes must halve exactly (cube maps: ``N_0`` a power of two); the file's
levels after the chain's last one (OpenEXR needs them all, e.g. ``3×1`` and ``1×1`` after a
``6×1`` strip) are box-filtered padding, ignored on reading.

Attributes: ``envmap:mipchain`` (JSON: lobe, projection, layout, gloss scale/bias, per
level size, exponents and metadata, and the chain's suns as in ``manifest.json``,
:func:`~envmap.prefilter.mipchain.suns_to_json` — floats as exact decimal reprs), ``envmap:lobe``,
``envmap:gloss_scale`` and ``envmap:gloss_bias`` (float32 copies, for other tools), and
level 0's ``envmap:*`` metadata, so :func:`envmap.load` reads the file as level 0.
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import layouts as _layouts
from .. import projections
from ..envmap import EnvMap
from ..errors import InputFileError, UsageError
from ..hdr.atomic import _check_target, _one_line, _write_atomically, size_bounded
from ..hdr.metadata import AttributeCarrier, _meta_to_store
from .mipchain import MipChain, lookup_fields, lookup_fields_from, suns_from_json, suns_to_json

FORMAT = "envmap-mipchain-exr"
VERSION = 1
ATTR = "envmap:mipchain"
TILE = 32


def _oiio():
    import OpenImageIO as oiio

    return oiio


def _channel_names(c: int) -> list[str]:
    named = {1: "Y", 2: "YA", 3: "RGB", 4: "RGBA"}.get(c)
    return list(named) if named else ["R", "G", "B", "A"] + [f"c{i:02d}" for i in range(4, c)]


def _exr_level_shapes(h: int, w: int) -> list[tuple[int, int]]:
    """``(H, W)`` of every level of an OpenEXR MIPMAP_LEVELS / ROUND_DOWN file."""
    count = max(h, w).bit_length()  # floor(log2 max) + 1
    return [(max(1, h >> k), max(1, w >> k)) for k in range(count)]


def _halve(a: NDArray) -> NDArray:
    """Box-filter ``(H, W, C)`` to OpenEXR's next (round-down) level size."""
    h, w = a.shape[:2]
    h2, w2 = max(1, h >> 1), max(1, w >> 1)
    fh, fw = h // h2, w // w2
    a = a[: h2 * fh, : w2 * fw].astype(np.float64)
    return a.reshape(h2, fh, w2, fw, -1).mean(axis=(1, 3)).astype(np.float32)


def _level_meta(em: EnvMap) -> dict[str, Any]:
    """``em.meta`` as JSON values (keys whose values JSON cannot hold are left out)."""
    out: dict[str, Any] = {}
    for k, v in em.meta.items():
        if k == "world_from_probe":
            v = np.asarray(v, dtype=np.float64).ravel().tolist()
        elif k == "provenance":
            v = list(v)
        try:
            json.dumps(v)
        except (TypeError, ValueError):
            continue
        out[k] = v
    return out


def _set_attr(spec: Any, name: str, value: Any) -> None:
    oiio = _oiio()
    if isinstance(value, (tuple, list, np.ndarray)):
        vals = tuple(float(x) for x in np.asarray(value).ravel())
        spec.attribute(name, oiio.TypeDesc(f"float[{len(vals)}]"), vals)
    elif isinstance(value, float):
        spec.attribute(name, value)
    else:
        spec.attribute(name, str(value))


def save_mipchain_exr(
    chain: MipChain,
    path: str | os.PathLike,
    layout: str = "hstrip",
    force: bool = False,
    input_paths: Any = (),
) -> list[str]:
    """Write ``chain`` as one tiled, mip-mapped float OpenEXR (MIP level ``m`` = level ``m``).

    Parameters
    ----------
    chain : MipChain
    path : str or path-like
        Output ``.exr``; written atomically, an existing file only with ``force``.
    layout : str
        Cube layout of cube-map levels (ignored for other projections; not ``faces``).
    force : bool
        Overwrite an existing file.
    input_paths : iterable of paths
        Inputs that must never be overwritten (also through a symlink or hard link).

    Returns
    -------
    list of str
        ``[path]``.

    Raises
    ------
    UsageError
        Not a ``.exr`` path, the ``faces`` layout, or level shapes that do not halve
        exactly as OpenEXR's mip levels do (cube maps: ``N_0`` not a power of two).
    OutputFileError
        The file exists (without ``force``), is an input, or cannot be written.
    """
    if not isinstance(chain, MipChain):
        raise UsageError(f"save_mipchain_exr needs a MipChain, got {type(chain).__name__}")
    p = os.fspath(path)
    if not p.lower().endswith(".exr"):
        raise UsageError(f"{p}: a mip-mapped chain is written as OpenEXR (.exr)")
    cube = chain.projection.image_ndim == 3
    lay = _layouts.get(layout).name if cube else None
    if lay is not None and _layouts.get(lay).separate:
        raise UsageError("layout 'faces' cannot be one mip-mapped image; use e.g. 'hstrip'")
    images = [
        np.ascontiguousarray(_layouts.faces_to_image(lv.pixels, lay) if cube else lv.pixels)
        for lv in chain.levels
    ]
    shapes = _exr_level_shapes(*images[0].shape[:2])
    for m, img in enumerate(images):
        want = shapes[m] if m < len(shapes) else None
        if img.shape[:2] != want:
            got = f"{img.shape[1]}x{img.shape[0]}"
            need = f"{want[1]}x{want[0]}" if want else "none (the file ends at 1x1)"
            raise UsageError(
                f"{p}: level {m} image is {got} but OpenEXR mip level {m} of a "
                f"{images[0].shape[1]}x{images[0].shape[0]} image is {need}; the level sizes "
                "must halve exactly (cube maps and square maps: N_0 a power of two)"
            )
    while len(images) < len(shapes):
        images.append(_halve(images[-1]))
    _check_target(p, force, [os.fspath(x) for x in input_paths])

    lv0 = chain.levels[0]
    info = {
        "format": FORMAT,
        "version": VERSION,
        "lobe": chain.lobe,
        "projection": chain.projection.name,
        "layout": lay,
        "gloss_scale": chain.gloss_scale,
        "gloss_bias": chain.gloss_bias,
        "channels": lv0.channels,
        "levels": [
            {"size": lv.size, "shape": list(lv.shape), "exponent": chain.lobe_exponents[m],
             "material_exponent": chain.material_exponents[m], "meta": _level_meta(lv)}
            for m, lv in enumerate(chain.levels)
        ],
    }  # fmt: skip
    if chain.roughness is not None:
        for e, r in zip(info["levels"], chain.roughness, strict=True):
            e["roughness"] = r
    if chain.suns:
        info["suns"] = suns_to_json(chain)
    info.update(lookup_fields(chain))
    stored = _meta_to_store(lv0, lay, "envmap", "inside" if lay else None)
    attrs = AttributeCarrier().embed({}, stored)
    attrs.update({ATTR: json.dumps(info, ensure_ascii=False), "envmap:lobe": chain.lobe})
    attrs.update({"envmap:gloss_scale": chain.gloss_scale, "envmap:gloss_bias": chain.gloss_bias})

    def write(tmp: str) -> None:
        oiio = _oiio()
        out = oiio.ImageOutput.create(tmp)
        if out is None or not out.supports("tiles") or not out.supports("mipmap"):
            raise RuntimeError(f"OpenImageIO cannot write tiled MIP-mapped EXR ({oiio.geterror()})")
        try:
            for k, img in enumerate(images):
                h, w, c = img.shape
                spec = oiio.ImageSpec(w, h, c, "float")
                spec.channelnames = tuple(_channel_names(c))
                spec.tile_width = spec.tile_height = TILE
                spec.attribute("oiio:UnassociatedAlpha", 1)
                if k == 0:
                    spec.attribute("compression", "zip")
                    spec.attribute("openexr:levelmode", 1)  # MIPMAP_LEVELS
                    spec.attribute("openexr:roundingmode", 0)  # ROUND_DOWN
                    spec.attribute("textureformat", "Plain Texture")  # needed for MIP levels
                    # no clock in the header: identical chains give identical bytes
                    # (resumable batches compare outputs byte for byte)
                    spec.attribute("DateTime", "")
                    for name, v in attrs.items():
                        _set_attr(spec, name, v)
                mode = "Create" if k == 0 else "AppendMIPLevel"
                if not (out.open(tmp, spec, mode) and out.write_image(img)):
                    raise RuntimeError(_one_line(out.geterror() or "OpenImageIO write failed"))
            if not out.close():
                raise RuntimeError(_one_line(out.geterror() or "OpenImageIO close failed"))
        finally:
            del out  # OIIO finishes some files only when the output object goes

    # float pixels (zip keeps incompressible tiles raw), ~40 bytes per tile (offset and
    # tile header), the attributes
    tiles = sum(-(-im.shape[0] // TILE) * -(-im.shape[1] // TILE) for im in images)
    nbytes = sum(int(im.nbytes * 1.1) for im in images) + 40 * tiles
    nbytes += 2 * sum(len(str(k)) + len(str(v)) for k, v in attrs.items())
    _write_atomically([(p, size_bounded(write, nbytes))])
    return [p]


def _bad(path: str, why: str) -> InputFileError:
    return InputFileError(f"{path}: not a readable envmap mip-chain EXR ({why})")


def is_mipchain_exr(path: str | os.PathLike) -> bool:
    """Whether ``path`` is an OpenEXR file with an ``envmap:mipchain`` attribute (reads
    the header only; False for anything unreadable)."""
    p = os.fspath(path)
    if not (os.path.isfile(p) and p.lower().endswith(".exr")):
        return False
    inp = _oiio().ImageInput.open(p)
    if inp is None:
        return False
    try:
        return isinstance(inp.spec().getattribute(ATTR), str)
    finally:
        inp.close()


def load_mipchain_exr(path: str | os.PathLike) -> MipChain:
    """Read a chain written by :func:`save_mipchain_exr` (float EXR: bit-exact)."""
    oiio = _oiio()
    p = os.fspath(path)
    if not os.path.isfile(p):
        raise InputFileError(f"{p}: no such file")
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    inp = oiio.ImageInput.open(p, config)
    if inp is None:
        raise InputFileError(f"{p}: cannot read: {_one_line(oiio.geterror())}")
    try:
        raw = inp.spec().getattribute(ATTR)
        if not isinstance(raw, str):
            raise _bad(p, f"no {ATTR} attribute")
        try:
            info = json.loads(raw)
            if info.get("format") != FORMAT:
                raise ValueError(f"format {info.get('format')!r}")
            proj = projections.get(info["projection"])
            lay = info.get("layout")
            entries = info["levels"]
            want = _channel_names(int(info["channels"]))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise _bad(p, f"bad {ATTR}: {_one_line(exc)}") from None
        levels = []
        for m, e in enumerate(entries):
            if not inp.seek_subimage(0, m):
                raise _bad(p, f"MIP level {m} missing: {_one_line(inp.geterror())}")
            spec = inp.spec()
            data = inp.read_image("float")
            if data is None:
                raise _bad(p, f"MIP level {m}: {_one_line(inp.geterror())}")
            names = list(spec.channelnames)
            if sorted(names) != sorted(want):
                raise _bad(p, f"MIP level {m} channels {names}, expected {want}")
            px = np.asarray(data, dtype=np.float32).reshape(spec.height, spec.width, -1)
            px = px[..., [names.index(n) for n in want]]
            if lay is not None:
                px = _layouts.image_to_faces(px, lay)
            meta = dict(e.get("meta") or {})
            if "world_from_probe" in meta:
                meta["world_from_probe"] = np.reshape(meta["world_from_probe"], (3, 3))
            try:
                em = EnvMap(px, proj, meta)
            except UsageError as exc:
                raise _bad(p, f"MIP level {m}: {_one_line(exc)}") from None
            if list(em.shape) != list(e.get("shape", em.shape)):
                raise _bad(p, f"MIP level {m} has shape {em.shape}, expected {e['shape']}")
            levels.append(em)
        try:
            return MipChain(
                tuple(levels),
                str(info["lobe"]),
                tuple(float(e["exponent"]) for e in entries),
                tuple(float(e["material_exponent"]) for e in entries),
                float(info["gloss_scale"]),
                float(info["gloss_bias"]),
                tuple(float(e["roughness"]) for e in entries)
                if "roughness" in entries[0]
                else None,
                suns_from_json(info.get("suns")),
                **lookup_fields_from(info),
            )
        except (KeyError, TypeError, ValueError, UsageError) as exc:
            raise _bad(p, _one_line(exc)) from None
    finally:
        inp.close()
