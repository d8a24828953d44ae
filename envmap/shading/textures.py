"""Surface textures: image textures with mip-mapped trilinear lookup, procedural
textures, and grey height maps for bump mapping (the course's texturing half).

Every texture is a frozen value with ``__call__(hits) → (n, C)`` float64, where ``hits``
is a :class:`SurfacePoints` (world points, texture coordinates ``(u, v)`` and the
screen-space footprint of a sample in ``(u, v)`` units).  Names in scene files resolve
through :data:`TEXTURES`.

Image textures (Williams 1983, "Pyramidal parametrics"): level 0 is the image, level
``k + 1`` the 2 × 2 box average of level ``k`` (OpenCV ``INTER_AREA``), down to 1 × 1.
``(u, v)`` follows docs/conventions.md §1.2 (``v = 0`` is the top row), wrapped periodically
(``repeat``) or clamped.  The level of detail is ``λ = log2(footprint · max(W, H))``
(one screen sample covers ``2^λ`` texels), clamped to the pyramid; the lookup is
bilinear in the two levels around ``λ`` and linear in ``λ`` (trilinear).  ``filter =
"nearest"`` or ``"bilinear"`` use level 0 only (for comparison: they alias under
minification).

Procedural textures reuse :mod:`envmap.shading.procedural` (3D ``checker``, ``stripes``,
``noise``), evaluated at the world hit point; ``uv_checker`` is a checkerboard in
``(u, v)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..errors import UsageError
from ..registry import Registry

F64 = NDArray[np.float64]
Vec3 = tuple[float, float, float]

#: texture kind → class; each is built from the keys of its scene-file table
TEXTURES: Registry[type] = Registry("texture kind")


class SurfacePoints(NamedTuple):
    """What a texture may look at: world points ``p (n, 3)``, ``uv (n, 2)`` and the
    footprint ``(n,)`` of one screen sample in ``(u, v)`` units (0 = unknown)."""

    p: F64
    uv: F64
    footprint: F64


def build_pyramid(pixels: NDArray) -> tuple[NDArray[np.float32], ...]:
    """Mip pyramid of ``pixels (H, W, C)``: 2 × 2 box averages down to 1 × 1."""
    import cv2

    lv = [np.ascontiguousarray(pixels, dtype=np.float32)]
    while max(lv[-1].shape[:2]) > 1:
        h, w = lv[-1].shape[:2]
        nxt = cv2.resize(lv[-1], (max(1, w // 2), max(1, h // 2)), interpolation=cv2.INTER_AREA)
        lv.append(nxt.reshape(max(1, h // 2), max(1, w // 2), -1))
    return tuple(lv)


def _wrap(i: NDArray, n: int, mode: str) -> NDArray:
    return np.mod(i, n) if mode == "repeat" else np.clip(i, 0, n - 1)


def bilinear(img: NDArray, uv: F64, wrap: str = "repeat") -> F64:
    """Bilinear lookup of ``img (H, W, C)`` at ``uv (n, 2)`` (texel centres at
    ``(i + 0.5)/W``, §1.2) → ``(n, C)`` float64."""
    h, w = img.shape[:2]
    x = uv[:, 0] * w - 0.5
    y = uv[:, 1] * h - 0.5
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = (x - x0)[:, None]
    fy = (y - y0)[:, None]
    x0 = x0.astype(np.int64)
    y0 = y0.astype(np.int64)
    xa, xb = _wrap(x0, w, wrap), _wrap(x0 + 1, w, wrap)
    ya, yb = _wrap(y0, h, wrap), _wrap(y0 + 1, h, wrap)
    im = img.astype(np.float64, copy=False)
    top = im[ya, xa] * (1 - fx) + im[ya, xb] * fx
    bot = im[yb, xa] * (1 - fx) + im[yb, xb] * fx
    return top * (1 - fy) + bot * fy


def nearest(img: NDArray, uv: F64, wrap: str = "repeat") -> F64:
    """Nearest-texel lookup ``(n, C)`` (§1.2: ``i = ⌊uW⌋``)."""
    h, w = img.shape[:2]
    i = _wrap(np.floor(uv[:, 0] * w).astype(np.int64), w, wrap)
    j = _wrap(np.floor(uv[:, 1] * h).astype(np.int64), h, wrap)
    return img[j, i].astype(np.float64)


def _trilinear(pyramid: tuple, uv: F64, lam: F64, wrap: str) -> F64:
    """Bilinear in the two mip levels around ``λ``, blended linearly (Williams 1983)."""
    lo = np.floor(lam).astype(np.int64)
    t = (lam - lo)[:, None]
    out = np.zeros((len(uv), pyramid[0].shape[-1]))
    for k in np.unique(lo):
        sel = lo == k
        a = bilinear(pyramid[k], uv[sel], wrap)
        if k + 1 < len(pyramid):
            b = bilinear(pyramid[k + 1], uv[sel], wrap)
            a = a * (1 - t[sel]) + b * t[sel]
        out[sel] = a
    return out


#: image-texture filters: name → ``lookup(pyramid, uv (n, 2), λ (n,), wrap) → (n, C)``
#: (``nearest`` and ``bilinear`` read level 0 only)
TEXTURE_FILTERS: Registry = Registry("texture filter")
TEXTURE_FILTERS.add("trilinear", _trilinear)
TEXTURE_FILTERS.add("bilinear", lambda pyr, uv, lam, wrap: bilinear(pyr[0], uv, wrap))
TEXTURE_FILTERS.add("nearest", lambda pyr, uv, lam, wrap: nearest(pyr[0], uv, wrap))


@TEXTURES.register("image")
@dataclass(frozen=True)
class ImageTexture:
    """An image mapped by ``(u, v)``, repeated ``repeat`` times, mip-mapped.

    Build from a file with :meth:`from_file` (scene files: ``path``) or from pixels.
    ``filter``: ``trilinear`` (default), ``bilinear`` or ``nearest`` (level 0 only).
    """

    pixels: Any = None
    path: str = ""
    repeat: tuple[float, float] = (1.0, 1.0)
    wrap: str = "repeat"
    filter: str = "trilinear"
    pyramid: tuple = field(default=(), repr=False, compare=False)

    def __post_init__(self) -> None:
        px = self.pixels
        if px is None:
            if not self.path:
                raise UsageError("image texture needs 'path' (or pixels)")
            from ..hdr.io import read_image

            px, _ = read_image(self.path)
        px = np.asarray(px, dtype=np.float32)
        if px.ndim == 2:
            px = px[..., None]
        if px.ndim != 3 or px.shape[0] < 1 or px.shape[1] < 1:
            raise UsageError(f"image texture pixels must be (H, W, C), got {px.shape}")
        if self.wrap not in ("repeat", "clamp"):
            raise UsageError(f"texture wrap must be 'repeat' or 'clamp', got {self.wrap!r}")
        if self.filter not in TEXTURE_FILTERS:
            raise UsageError(
                f"texture filter must be {', '.join(TEXTURE_FILTERS.names())}, "
                f"got {self.filter!r}"
            )
        px = px[..., :3] if px.shape[-1] >= 3 else np.repeat(px[..., :1], 3, axis=-1)
        object.__setattr__(self, "pixels", px)
        object.__setattr__(self, "repeat", tuple(float(r) for r in self.repeat))
        object.__setattr__(self, "pyramid", build_pyramid(px))

    def lod(self, footprint: F64) -> F64:
        """Level of detail ``λ = log2(footprint · repeat · max(W, H))``, clamped."""
        size = max(self.pixels.shape[:2]) * max(self.repeat)
        with np.errstate(divide="ignore"):
            lam = np.log2(np.maximum(footprint * size, 1e-30))
        return np.clip(lam, 0.0, len(self.pyramid) - 1.0)

    def lookup(self, uv: F64, lam: F64) -> F64:
        """Trilinear lookup at ``uv (n, 2)`` and level ``λ (n,)`` → ``(n, 3)``."""
        uv = uv * np.asarray(self.repeat)
        return TEXTURE_FILTERS.get(self.filter)(self.pyramid, uv, lam, self.wrap)

    def __call__(self, hits: SurfacePoints) -> F64:
        """Colour ``(n, 3)`` at the hits (level from their footprint)."""
        return self.lookup(hits.uv, self.lod(hits.footprint))


@TEXTURES.register("uv_checker")
@dataclass(frozen=True)
class UVChecker:
    """Checkerboard of ``n × n`` cells in ``(u, v)``: ``colors[(⌊nu⌋ + ⌊nv⌋) mod 2]``."""

    n: float = 8.0
    colors: tuple[Vec3, Vec3] = ((0.9, 0.9, 0.9), (0.1, 0.1, 0.1))

    def __call__(self, hits: SurfacePoints) -> F64:
        k = np.floor(hits.uv * self.n).astype(np.int64).sum(axis=-1) & 1
        return np.where(k[:, None] == 1, np.asarray(self.colors[1]), np.asarray(self.colors[0]))


def _procedural(cls_name: str, kind: str) -> type:
    """A shading texture evaluating the solid texture ``kind`` at world hit points
    (same parameters as :mod:`envmap.shading.procedural`)."""
    from .procedural import SOLID_TEXTURES as SOLID

    base = SOLID.get(kind)

    def call(self: Any, hits: SurfacePoints) -> F64:
        return base.__call__(self, hits.p)

    return type(cls_name, (base,), {"__call__": call, "__doc__": base.__doc__})


for _name, _kind in (("Checker3D", "checker"), ("Stripes3D", "stripes"), ("Noise3D", "noise")):
    TEXTURES.add(_kind, dataclass(frozen=True)(_procedural(_name, _kind)))


@dataclass(frozen=True)
class HeightMap:
    """A grey height field for bump mapping: height ``scale · H(u, v)`` in scene units
    (``H`` = the first channel of an image texture, linear values; 8-bit files are
    sRGB-decoded by the reader), differentiated by central differences one level-0
    texel apart (Blinn 1978)."""

    texture: ImageTexture
    scale: float = 0.05

    def gradient(self, uv: F64) -> tuple[F64, F64]:
        """``(∂h/∂u, ∂h/∂v)`` ``(n,)`` each, in scene units per unit of ``u``/``v``."""
        t = self.texture
        h, w = t.pixels.shape[:2]
        rep = np.asarray(t.repeat)
        du = 1.0 / (w * rep[0])
        dv = 1.0 / (h * rep[1])

        def f(q: F64) -> F64:
            return bilinear(t.pyramid[0][..., :1], q * rep, t.wrap)[:, 0]

        off_u = np.array([du, 0.0])
        off_v = np.array([0.0, dv])
        gu = (f(uv + off_u) - f(uv - off_u)) / (2 * du)
        gv = (f(uv + off_v) - f(uv - off_v)) / (2 * dv)
        return self.scale * gu, self.scale * gv
