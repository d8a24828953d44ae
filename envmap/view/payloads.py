"""The data ``envmap view``'s page asks for, every number computed by envmap (the page
only displays and tone maps).

Arrays travel as :func:`pack` blobs: a little-endian ``uint32`` byte count, that many
bytes of UTF-8 JSON metadata (``shape`` ``[H, W, 3]`` …), space padding to a multiple
of 4, then ``H·W·3`` float16 values, row-major, top row first.  Values beyond float16's
range (±65504) are clipped and counted in ``clipped``.

The chain sphere is a unit sphere seen orthographically from −Z looking at +Z (the
page's default view direction): pixel ``(row i, column j)`` of an ``S × S`` image has
screen coordinates ``s = 2(j + ½)/S − 1`` (right), ``t = 1 − 2(i + ½)/S`` (up); screen
right is world −X (as in the panorama looking at +Z), so the surface point and normal
are ``N = (−s, t, −√(1 − s² − t²))``, the view ray ``V = +Z`` and the reflected
direction ``R = V − 2 (V·N) N``.  Pixels with ``s² + t² ≥ 1`` are 0.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..envmap import EnvMap
from ..errors import UsageError
from .items import Item

#: largest finite float16
HALF_MAX = 65504.0
#: height of the panorama texture sent to the page (a larger lat-long is sent as it is
#: only up to this height; anything else is converted to a lat-long of at most this)
PANORAMA_MAX_HEIGHT = 1024
#: size (height) of a map converted for the flat view's "show as" switch
FLAT_MAX_SIZE = 512
#: the flat view's image is sent area-averaged to at most this width (the page shows it
#: at most 512 pixels wide; the status line reads the texel under the cursor at full
#: resolution from ``source_shape``)
FLAT_MAX_WIDTH = 1024
#: side of the chain and irradiance spheres in pixels
SPHERE_SIZE = 128


def pack(meta: dict[str, Any], pixels: ArrayLike | None = None) -> bytes:
    """One blob (module doc): JSON ``meta`` then ``pixels (H, W, C)`` as float16.

    ``pixels`` with 1 or 2 channels are widened to 3 (grey); more than 3 keep the
    first three.  ``meta`` gains ``shape`` and ``clipped``.
    """
    m = dict(meta)
    body = b""
    if pixels is not None:
        px = np.asarray(pixels, dtype=np.float32)
        px = np.repeat(px[..., :1], 3, axis=-1) if px.shape[-1] < 3 else px[..., :3]
        finite = np.nan_to_num(px, nan=0.0, posinf=HALF_MAX, neginf=-HALF_MAX)
        clipped = int(np.count_nonzero(np.abs(finite) > HALF_MAX))
        half = np.clip(finite, -HALF_MAX, HALF_MAX).astype("<f2")
        m["shape"] = list(half.shape)
        m["clipped"] = clipped
        body = np.ascontiguousarray(half).tobytes()
    head = json.dumps(m, allow_nan=False, default=_json_default).encode("utf-8")
    pad = (-(4 + len(head))) % 4
    return len(head).to_bytes(4, "little") + head + b" " * pad + body


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON: {type(o).__name__}")


def flat_image(em: EnvMap) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """The map as one 2-D image in its own projection, and where each pixel comes from.

    Returns
    -------
    image : ndarray (H, W, C) float32
        The pixels; a cube map as an ``hcross`` (unused cells 0).
    source : ndarray (H, W, 3) int64
        ``(face, row, column)`` of the map texel each pixel shows (face 0 for a 2-D
        map), face −1 for an unused cross cell.
    """
    from ..layouts import faces_to_image

    px = em.pixels
    if px.ndim == 3:
        h, w = px.shape[:2]
        rows, cols = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
        return px, np.stack([np.zeros_like(rows), rows, cols], axis=-1)
    n = px.shape[1]
    f, r, c = np.meshgrid(np.arange(6), np.arange(n), np.arange(n), indexing="ij")
    idx = np.stack([f + 1, r, c], axis=-1)
    src = faces_to_image(idx, "hcross").astype(np.int64)
    src[..., 0] -= 1
    return faces_to_image(px, "hcross"), src


def sphere_geometry(size: int = SPHERE_SIZE) -> tuple[NDArray, NDArray, NDArray]:
    """``(hit (S, S) bool, normals (S, S, 3), reflected (S, S, 3))`` float64 of the
    chain sphere (module doc)."""
    s = 2.0 * (np.arange(size) + 0.5) / size - 1.0
    ss, tt = np.meshgrid(s, -s)
    r2 = ss * ss + tt * tt
    hit = r2 < 1.0
    n = np.stack([-ss, tt, -np.sqrt(np.maximum(1.0 - r2, 0.0))], axis=-1)
    v = np.array([0.0, 0.0, 1.0])
    refl = v - 2.0 * (n @ v)[..., None] * n
    return hit, n, refl


def panorama(item: Item, level: int = 0) -> bytes:
    """The map as a lat-long (texel-centre, +Z at the centre) for the look-around view."""
    from ..sampling import convert

    em = item.envmap(level)
    if em is None:
        raise UsageError(f"{item.path}: has no environment map to look around")

    def make() -> bytes:
        src = em
        if em.projection.name != "latlong" or em.shape[0] > PANORAMA_MAX_HEIGHT:
            src = convert(em, "latlong", size=min(PANORAMA_MAX_HEIGHT, _lat_size(em)))
        return pack({"projection": "latlong", "level": level}, src.pixels)

    return item.cached(("panorama", level), make)


def _lat_size(em: EnvMap) -> int:
    """Lat-long height of about the map's angular resolution (4 texels per cube face
    quarter turn, 2 per disk radius …): height ≈ π / texel angle."""
    n = em.shape[1] if em.pixels.ndim == 4 else max(em.shape[:2])
    per_quarter = n if em.pixels.ndim == 4 else n / 2
    return max(8, int(round(2 * per_quarter)))


def shown_map(item: Item, view: str | None, level: int = 0) -> EnvMap:
    """The map the flat view shows: the item's own, or converted to projection ``view``."""
    from .. import projections
    from ..sampling import convert

    em = item.envmap(level)
    if em is None:
        raise UsageError(f"{item.path}: has no environment map")
    if not view or view == em.projection.name:
        return em
    name = projections.PROJECTIONS.canonical(view)
    size = min(FLAT_MAX_SIZE, _lat_size(em) if name == "latlong" else _lat_size(em) // 2 or 1)
    return item.cached(("as", name, level), lambda: convert(em, name, size=max(size, 8)))


def flat(item: Item, view: str | None, level: int = 0, layer: str | None = None) -> bytes:
    """The flat view: the map in its own projection (or ``view``), at most
    :data:`FLAT_MAX_WIDTH` wide, or a scene layer."""
    if item.kind == "scene":
        name = layer or "image"
        return pack({"projection": None, "layer": name}, _scene_layer(item, name))
    em = shown_map(item, view, level)

    def make() -> bytes:
        from .notebook import shrink

        img = flat_image(em)[0]
        meta = {"projection": em.projection.name, "level": level, "source_shape": img.shape[:2]}
        return pack(meta, shrink(img, FLAT_MAX_WIDTH))

    return item.cached(("flat", em.projection.name, level), make)


def _scene_layer(item: Item, name: str) -> NDArray[np.float32]:
    """A scene's render (``image``) or one of its term layers (400 for another name)."""
    rendering = item.value[1]
    if name == "image":
        return rendering.image
    if name not in rendering.layers:
        raise UsageError(f"{item.path}: no layer {name!r} (has image, "
                         f"{', '.join(rendering.layers)})")  # fmt: skip
    return rendering.layers[name]


def texel(
    item: Item, view: str | None, x: int, y: int, level: int = 0, layer: str | None = None
) -> dict[str, Any]:
    """What the status line shows for pixel ``(x, y)`` of the flat view: the texel, its
    centre direction (the projection's ``uv_to_dir``) and its value (float32, as
    stored)."""
    if item.kind == "scene":
        px = _scene_layer(item, layer or "image")
        if not (0 <= y < px.shape[0] and 0 <= x < px.shape[1]):
            raise UsageError(f"pixel ({x}, {y}) outside the {px.shape[1]}x{px.shape[0]} image")
        return {"x": x, "y": y, "valid": True, "direction": None,
                "value": [float(v) for v in px[y, x]]}  # fmt: skip
    em = shown_map(item, view, level)
    img, src = item.cached(("flatimg", em.projection.name, level), lambda: flat_image(em))
    if not (0 <= y < img.shape[0] and 0 <= x < img.shape[1]):
        raise UsageError(f"pixel ({x}, {y}) outside the {img.shape[1]}x{img.shape[0]} image")
    face, row, col = (int(v) for v in src[y, x])
    out: dict[str, Any] = {"x": x, "y": y, "valid": False, "direction": None, "value": None}
    if face < 0:
        return out
    dirs = item.cached(("dirs", em.projection.name, level), lambda: em.directions())
    key = (face, row, col) if em.pixels.ndim == 4 else (row, col)
    if not bool(em.valid[key]):
        return out
    out.update(
        valid=True,
        face=face if em.pixels.ndim == 4 else None,
        texel=[row, col],
        direction=[float(v) for v in dirs[key]],
        value=[float(v) for v in em.pixels[key]],
    )
    return out


def chain_sphere(item: Item, value: float) -> bytes:
    """The chain sphere (module doc) shaded with ``MipChain.lookup`` at the reflected
    direction, ``exponent=value`` (or ``roughness=value`` for a ggx chain)."""
    if item.kind != "chain":
        raise UsageError(f"{item.path}: is not a mip chain")
    ch = item.value
    if not math.isfinite(value):
        raise UsageError(f"the lobe parameter must be finite, got {value}")
    key = "roughness" if ch.roughness is not None else "exponent"
    hit, _, refl = sphere_geometry()
    out = np.zeros(hit.shape + (ch.levels[0].channels,), dtype=np.float32)
    out[hit] = ch.lookup(refl[hit], **{key: value})
    return pack({key: value, "size": SPHERE_SIZE}, out)


def irradiance_sphere(item: Item) -> bytes:
    """The same sphere with ``Ē(N) = E(N)/π`` from order-2 SH of level 0 (plus the
    chain's suns' cosine-weighted irradiance)."""
    if item.kind != "chain":
        raise UsageError(f"{item.path}: is not a mip chain")

    def make() -> bytes:
        from ..prefilter.sh import sh_project, sh_to_diffuse

        ch = item.value
        hit, n, _ = sphere_geometry()
        sh = sh_project(ch.levels[0], order=2)
        out = np.zeros(hit.shape + (ch.levels[0].channels,), dtype=np.float64)
        out[hit] = sh_to_diffuse(sh, n[hit])
        for sun in ch.suns:
            cos = np.maximum(n[hit] @ np.asarray(sun.direction, dtype=np.float64), 0.0)
            out[hit] += cos[:, None] * sun.irradiance()[None, :] / math.pi
        return pack({"order": 2, "size": SPHERE_SIZE}, np.maximum(out, 0.0))

    return item.cached("irradiance_sphere", make)


def thumbnail(item: Item, level: int, exposure: float, method: str) -> bytes:
    """A small tone-mapped PNG of chain level ``level`` (the level strip)."""
    from .notebook import preview_png

    em = item.envmap(level)
    if em is None:
        raise UsageError(f"{item.path}: has no environment map")
    return preview_png(em, exposure=exposure, method=method, width=160)
