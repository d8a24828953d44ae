"""Texel encodings of exported cube maps: float (RGBA16F, RGBA32F), shared-exponent
(RGB9E5) and the LDR packings RGBM and RGBD, with their GPU format codes.

Every encoding maps linear RGB radiance ``(..., 3)`` to the bytes of one texel
``(..., B)`` (little-endian) and back.  The format codes are those of the Vulkan
``VkFormat`` enum (KTX 2.0), of ``DXGI_FORMAT`` (DDS DX10 header) and of OpenGL
(KTX 1.1 ``glType``/``glFormat``/``glInternalFormat``).

* ``rgba16f`` — IEEE half floats, alpha 1 (rounding: relative 2⁻¹¹).
* ``rgba32f`` — IEEE single floats, alpha 1 (exact for float32 levels).
* ``rgb9e5`` — ``E5B9G9R9_UFLOAT_PACK32``: three 9-bit mantissas and one shared 5-bit
  exponent (bias 15), packed as in OpenGL's EXT_texture_shared_exponent
  (``r | g << 9 | b << 18 | e << 27``); values clamp to [0, 65408]; the rounding is
  half a step of the *largest* channel, ``2^(e − 24)``.
* ``rgbm`` — 8-bit ``R, G, B, M`` with ``L = (rgb/255) · (M/255) · R_max``; ``M``
  is the largest channel over ``R_max`` rounded *up* to a code, so ``rgb/255 ≤ 1``.
* ``rgbd`` — 8-bit ``R, G, B, D`` with ``L = (rgb/255) / (D/255)``; ``D = ⌊R_max /
  max(rgb)⌋`` clamped to [1, 255] (Babylon.js's packing with ``R_max = 255``, stored
  linear: no sRGB curve), the form EXT_lights_image_based expects in 4-channel PNGs.

``R_max`` (:attr:`Encoding.range`) is written into the file's metadata.  Values above it
clip; RGBM quantises to a step of ``M · R_max / 255²``, RGBD to ``1/(255 D)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..registry import Registry

#: GL constants (KTX 1.1 header fields)
GL_UNSIGNED_BYTE, GL_HALF_FLOAT, GL_FLOAT = 0x1401, 0x140B, 0x1406
GL_UNSIGNED_INT_5_9_9_9_REV = 0x8C3E
GL_RGB, GL_RGBA = 0x1907, 0x1908
GL_RGBA8, GL_RGBA16F, GL_RGBA32F, GL_RGB9_E5 = 0x8058, 0x881A, 0x8814, 0x8C3D

#: RGB9E5 parameters (EXT_texture_shared_exponent): mantissa bits, exponent bias, max
RGB9E5_N, RGB9E5_BIAS, RGB9E5_EMAX = 9, 15, 31
RGB9E5_MAX = (2**RGB9E5_N - 1) / 2**RGB9E5_N * 2.0 ** (RGB9E5_EMAX - RGB9E5_BIAS)


@dataclass(frozen=True)
class Encoding:
    """One texel encoding: byte size, format codes, encode/decode and its DFD samples.

    ``dfd`` holds one ``(bit_offset, bit_length, channel, qualifiers, lower, upper)``
    per sample of the Khronos Data Format basic block (channel ids of the RGBSDA model:
    R 0, G 1, B 2, A 15; qualifier bits LINEAR 1, EXPONENT 2, SIGNED 4, FLOAT 8).
    """

    name: str
    description: str
    texel_bytes: int
    type_size: int  #: KTX2 ``typeSize`` / KTX1 ``glTypeSize``
    vk_format: int
    dxgi_format: int
    gl: tuple[int, int, int, int]  #: glType, glFormat, glInternalFormat, glBaseInternalFormat
    encode: Callable[[NDArray[np.float64], float], NDArray[np.uint8]]
    decode: Callable[[NDArray[np.uint8], float], NDArray[np.float32]]
    dfd: tuple[tuple[int, int, int, int, int, int], ...]
    range: float | None = None  #: ``R_max`` of an LDR packing (None: float)
    ldr: bool = False

    def to_bytes(self, rgb: ArrayLike) -> NDArray[np.uint8]:
        """Linear ``(..., C)`` radiance (C = 1, 3 or 4: RGB taken, grey repeated) →
        ``(..., texel_bytes)`` uint8, little-endian (computed in float32: the
        packings round to 8 or 9 bits, far coarser than float32's 24)."""
        return self.encode(_rgb(rgb, np.float32), self.range or 1.0)

    def from_bytes(self, raw: ArrayLike) -> NDArray[np.float32]:
        """``(..., texel_bytes)`` uint8 → linear RGB ``(..., 3)`` float32."""
        return self.decode(np.asarray(raw, dtype=np.uint8), self.range or 1.0)


def _rgb(x: ArrayLike, dtype: type = np.float64) -> NDArray:
    a = np.asarray(x, dtype=dtype)
    if a.shape[-1] == 1:
        a = np.repeat(a, 3, axis=-1)
    a = a[..., :3]
    if np.all(np.isfinite(a)):
        return a
    return np.nan_to_num(a, nan=0.0, posinf=np.finfo(np.float32).max, neginf=0.0)


def _as_bytes(a: NDArray) -> NDArray[np.uint8]:
    a = np.ascontiguousarray(a.astype(a.dtype.newbyteorder("<"), copy=False))
    return a.view(np.uint8).reshape(a.shape[:-1] + (a.shape[-1] * a.dtype.itemsize,))


def _float_encoder(dtype: str):
    def enc(rgb: NDArray, _r: float) -> NDArray[np.uint8]:
        out = np.ones(rgb.shape[:-1] + (4,), dtype=dtype)
        top = np.finfo(dtype).max
        with np.errstate(over="ignore"):  # beyond the half range: clipped to ±65504
            out[..., :3] = rgb if dtype == "float32" else np.clip(rgb, -top, top)
        return _as_bytes(out)

    def dec(raw: NDArray[np.uint8], _r: float) -> NDArray[np.float32]:
        v = np.ascontiguousarray(raw).view(np.dtype(dtype).newbyteorder("<"))
        return v[..., :3].astype(np.float32)

    return enc, dec


def max3(c: NDArray) -> NDArray:
    """Largest of the three channels of ``(..., 3)`` (two ``maximum`` passes: numpy's
    reduction over a length-3 last axis is ~10× slower)."""
    return np.maximum(np.maximum(c[..., 0], c[..., 1]), c[..., 2])


def _texels(q: NDArray, last: NDArray) -> NDArray[np.uint8]:
    """``(..., 4)`` uint8 texels from three rounded channels and a fourth code."""
    out = np.empty(q.shape[:-1] + (4,), dtype=np.uint8)
    out[..., :3] = q
    out[..., 3] = last
    return out


def encode_rgb9e5(rgb: NDArray, _r: float = 1.0) -> NDArray[np.uint8]:
    """Pack ``(..., 3)`` into ``E5B9G9R9`` words (EXT_texture_shared_exponent, §
    "RGB9E5"): clamp to [0, max], shared exponent from the largest channel, round the
    mantissas to nearest, bump the exponent when the largest rounds to 2⁹.  The exponent
    comes from ``frexp`` and every scaling is by a power of two, so float32 input is
    packed exactly (no ``log2`` rounding at powers of two)."""
    n, bias = RGB9E5_N, RGB9E5_BIAS
    c = np.clip(rgb, 0.0, RGB9E5_MAX)
    mx = max3(c)
    k = np.frexp(mx)[1]  # mx = f·2^k, f ∈ [½, 1): ⌊log2 mx⌋ = k − 1
    e = np.where(mx > 0, np.maximum(-bias - 1, k - 1), -bias - 1) + 1 + bias
    ms = np.floor(np.ldexp(mx, n + bias - e) + 0.5)
    e = np.where(ms >= 2**n, e + 1, e)
    scale = np.ldexp(np.ones_like(mx), n + bias - e)  # 2^(24 − e) ∈ [2⁻⁷, 2²⁴]: exact
    m = np.floor(c * scale[..., None] + 0.5).astype(np.uint32)
    np.minimum(m, 2**n - 1, out=m)
    word = m[..., 0] | (m[..., 1] << 9) | (m[..., 2] << 18) | (e.astype(np.uint32) << 27)
    return _as_bytes(word[..., None])


def decode_rgb9e5(raw: NDArray[np.uint8], _r: float = 1.0) -> NDArray[np.float32]:
    w = np.ascontiguousarray(raw).view("<u4")[..., 0]
    m = np.stack([(w >> s) & 0x1FF for s in (0, 9, 18)], axis=-1).astype(np.float32)
    scale = np.ldexp(np.float32(1.0), (w >> 27).astype(np.int32) - RGB9E5_BIAS - RGB9E5_N)
    return m * scale[..., None]


def encode_rgbm(rgb: NDArray, r_max: float) -> NDArray[np.uint8]:
    """``M = ⌈255 · max(rgb)/R_max⌉`` (≥ 1), ``rgb = round(255 · L / (M/255 · R_max))``."""
    c = np.clip(rgb * np.float32(1.0 / r_max), 0.0, 1.0)
    m = np.clip(np.ceil(max3(c) * np.float32(255.0)), 1.0, 255.0)
    q = np.clip(np.rint(c * (np.float32(255.0 * 255.0) / m)[..., None]), 0, 255)
    return _texels(q, m)


def decode_rgbm(raw: NDArray[np.uint8], r_max: float) -> NDArray[np.float32]:
    q = raw.astype(np.float32)
    return q[..., :3] * (q[..., 3:] * np.float32(r_max / 255.0**2))  # (..., 3) float32


def encode_rgbd(rgb: NDArray, r_max: float) -> NDArray[np.uint8]:
    """``D = clamp(⌊R_max / max(rgb)⌋, 1, 255)``, ``rgb = round(255 · L · D/255)``."""
    c = np.maximum(rgb, 0.0)
    mx = max3(c)
    with np.errstate(divide="ignore"):
        d = np.clip(np.floor(np.float32(r_max) / mx), 1.0, 255.0)
    q = np.clip(np.rint(c * d[..., None]), 0, 255)
    return _texels(q, d)


def decode_rgbd(raw: NDArray[np.uint8], _r: float) -> NDArray[np.float32]:
    q = raw.astype(np.float32)
    return q[..., :3] / q[..., 3:]


_F32_M1, _F32_P1 = 0xBF800000, 0x3F800000  # −1.0f, 1.0f: float samples' lower/upper
_ALPHA = 15


def _float_dfd(bits: int) -> tuple[tuple[int, int, int, int, int, int], ...]:
    q = 0x8 | 0x4  # FLOAT | SIGNED
    return tuple(
        (k * bits, bits, ch, q, _F32_M1, _F32_P1) for k, ch in enumerate((0, 1, 2, _ALPHA))
    )


_U8_DFD = tuple((8 * k, 8, ch, 0, 0, 255) for k, ch in enumerate((0, 1, 2, _ALPHA)))
#: E5B9G9R9 as in the Khronos Data Format Specification's example: per channel a 9-bit
#: mantissa (upper 8448 = 256·33, i.e. 1.0 at exponent 15 + 9 − 1) and the shared
#: exponent sample (EXPONENT qualifier, lower 15 = bias, upper 31)
_E5_DFD = tuple(s for k in range(3) for s in ((9 * k, 9, k, 0, 0, 8448), (27, 5, k, 0x2, 15, 31)))

ENCODINGS: Registry[Encoding] = Registry("encoding")
_h = _float_encoder("float16")
ENCODINGS.add("rgba16f", Encoding(
    "rgba16f", "RGBA half float", 8, 2, 97, 10,
    (GL_HALF_FLOAT, GL_RGBA, GL_RGBA16F, GL_RGBA), _h[0], _h[1], _float_dfd(16),
), "half", "r16g16b16a16_sfloat")  # fmt: skip
_f = _float_encoder("float32")
ENCODINGS.add("rgba32f", Encoding(
    "rgba32f", "RGBA single float", 16, 4, 109, 2,
    (GL_FLOAT, GL_RGBA, GL_RGBA32F, GL_RGBA), _f[0], _f[1], _float_dfd(32),
), "float", "r32g32b32a32_sfloat")  # fmt: skip
ENCODINGS.add("rgb9e5", Encoding(
    "rgb9e5", "shared-exponent RGB (E5B9G9R9)", 4, 4, 123, 67,
    (GL_UNSIGNED_INT_5_9_9_9_REV, GL_RGB, GL_RGB9_E5, GL_RGB), encode_rgb9e5, decode_rgb9e5,
    _E5_DFD,
), "e5b9g9r9", "r9g9b9e5")  # fmt: skip
ENCODINGS.add("rgbm", Encoding(
    "rgbm", "RGBM, 8 bit (L = rgb · M · range)", 4, 1, 37, 28,
    (GL_UNSIGNED_BYTE, GL_RGBA, GL_RGBA8, GL_RGBA), encode_rgbm, decode_rgbm, _U8_DFD,
    range=8.0, ldr=True,
))  # fmt: skip
ENCODINGS.add("rgbd", Encoding(
    "rgbd", "RGBD, 8 bit (L = rgb / D)", 4, 1, 37, 28,
    (GL_UNSIGNED_BYTE, GL_RGBA, GL_RGBA8, GL_RGBA), encode_rgbd, decode_rgbd, _U8_DFD,
    range=255.0, ldr=True,
))  # fmt: skip


def encoded(enc: Encoding, level: ArrayLike) -> NDArray[np.uint8]:
    """``level`` as ``enc``'s texel bytes: float radiance ``(..., C)`` is encoded, uint8
    texels ``(..., texel_bytes)`` (already encoded, e.g. by :func:`envmap.export.export`
    once for every container it writes) pass through."""
    a = np.asarray(level)
    if a.dtype == np.uint8 and a.shape[-1] == enc.texel_bytes:
        return a
    return enc.to_bytes(a)


def by_code(field: str, code: int) -> Encoding | None:
    """The float encoding whose ``field`` (``vk_format`` / ``dxgi_format``) is ``code``
    (the LDR packings share one code and are told apart by the file's metadata)."""
    for _, e in ENCODINGS.items():
        if getattr(e, field) == code:
            return e
    return None
