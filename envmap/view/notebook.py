"""Notebook display: ``EnvMap._repr_png_`` and ``MipChain._repr_html_``.

Both are cheap (a few milliseconds on a 2048 × 1024 map): the map is first shrunk by
area averaging (OpenCV ``INTER_AREA``) to at most :data:`PREVIEW_WIDTH` pixels wide,
then tone mapped (:func:`envmap.tonemap`, ``filmic``) and encoded as an 8-bit sRGB PNG.
The statistics in the alt text are exact (full resolution, Ω-weighted) but skip the sun
search of :func:`envmap.statistics`, which alone takes longer than the display budget.
"""

from __future__ import annotations

import base64
import html
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..envmap import DELEGATES, EnvMap
from ..metrics import REC709_Y

#: width in pixels of the notebook preview of one map
PREVIEW_WIDTH = 256
#: height in pixels of each level in a chain's level strip
STRIP_HEIGHT = 64


def shrink(a: NDArray, width: int) -> NDArray:
    """``a (H, W, C)`` area-averaged (OpenCV ``INTER_AREA``) to at most ``width`` wide."""
    import cv2

    h, w = a.shape[:2]
    if w <= width:
        return a
    out = cv2.resize(a, (width, max(1, round(h * width / w))), interpolation=cv2.INTER_AREA)
    return out.reshape(out.shape[:2] + a.shape[2:])


def small_map(em: EnvMap, width: int = PREVIEW_WIDTH) -> EnvMap:
    """``em`` shrunk by area averaging to at most ``width`` pixels across (a cube map:
    each face ``width / 4``), invalid texels 0; same projection and metadata."""
    px = em.pixels
    if px.ndim == 4:
        small = np.stack([shrink(f, max(1, width // 4)) for f in px])
    else:
        small = shrink(px, width)
    return EnvMap(small, em.projection, em.meta)


def preview_png(
    em: EnvMap, *, exposure: float = 0.0, method: str = "filmic", width: int = PREVIEW_WIDTH
) -> bytes:
    """PNG bytes of a small tone-mapped preview of ``em`` (module doc); cube maps as an
    ``hcross``."""
    import cv2

    from ..hdr.tonemap import preview_image, to_srgb8

    disp = preview_image(small_map(em, width), exposure=exposure, method=method)
    srgb = to_srgb8(disp)
    if srgb.shape[-1] == 3:
        srgb = srgb[..., ::-1]  # OpenCV writes BGR
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(srgb))
    if not ok:  # pragma: no cover - OpenCV always encodes a uint8 image
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def quick_stats(em: EnvMap) -> dict[str, Any]:
    """Exact Ω-weighted mean, flux (``Σ Ω Y``) and max of the luminance ``Y`` over valid
    finite texels: float32 products, float64 (pairwise) sums.  A map with every texel
    valid and a finite maximum (the usual case) skips the masks."""
    px = em.pixels
    y = px[..., 0] if px.shape[-1] < 3 else px[..., :3] @ REC709_Y.astype(np.float32)
    om = em.solid_angle.astype(np.float32)
    y_max = float(y.max())
    if not (math.isfinite(y_max) and em.valid.all()):
        ok = np.isfinite(y) & em.valid
        y = np.where(ok, y, np.float32(0.0))
        om = np.where(ok, om, np.float32(0.0))
        y_max = float(y[ok].max()) if ok.any() else None
    flux = float((y * om).sum(dtype=np.float64))
    total = float(om.sum(dtype=np.float64))
    return {"mean": flux / total if total > 0 else None, "max": y_max, "flux": flux}


def alt_text(em: EnvMap) -> str:
    """One line: projection, shape and luminance statistics of ``em``."""
    s = quick_stats(em)

    def g(v: float | None) -> str:
        return "n/a" if v is None else f"{v:.4g}"

    shape = "x".join(str(v) for v in em.shape)
    ch = f"{em.channels} channel" + ("s" if em.channels != 1 else "")
    return (f"{em.projection.name} {shape}, {ch}; luminance mean "
            f"{g(s['mean'])}, max {g(s['max'])}, flux {g(s['flux'])}")  # fmt: skip


def envmap_repr_png(em: EnvMap) -> tuple[bytes, dict[str, Any]]:
    """IPython's ``(data, metadata)`` pair for ``EnvMap._repr_png_``: the preview PNG and
    ``{"alt": alt_text(em)}``."""
    return preview_png(em), {"alt": alt_text(em)}


DELEGATES["repr_png"] = envmap_repr_png  # EnvMap._repr_png_


def mipchain_repr_html(chain: Any) -> str:
    """HTML of a chain's level strip: one small preview per level with its material
    exponent (or roughness) and size."""
    key = "roughness" if chain.roughness is not None else "exponent"
    values = chain.roughness if chain.roughness is not None else chain.material_exponents
    cells = []
    for m, (lv, v) in enumerate(zip(chain.levels, values, strict=True)):
        w = STRIP_HEIGHT * 2 if lv.pixels.ndim == 3 else STRIP_HEIGHT * 4 // 3
        png = base64.b64encode(preview_png(lv, width=w)).decode("ascii")
        shape = "x".join(str(s) for s in lv.shape)
        label = f"level {m}: {key} {v:.4g}, {shape}"
        cells.append(
            f'<figure style="display:inline-block;margin:2px;text-align:center">'
            f'<img src="data:image/png;base64,{png}" alt="{html.escape(label)}" '
            f'style="height:{STRIP_HEIGHT}px;image-rendering:pixelated">'
            f'<figcaption style="font-size:10px">{m}: {html.escape(f"{v:.3g}")}</figcaption>'
            f"</figure>"
        )
    head = html.escape(
        f"MipChain: {chain.num_levels} levels, lobe {chain.lobe}, "
        f"{chain.projection.name}, {len(chain.suns)} sun(s)"
    )
    return f'<div class="envmap-mipchain"><div>{head}</div>{"".join(cells)}</div>'
