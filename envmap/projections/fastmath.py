"""Float32 elementary functions for the map-building hot path (convert's first call).

numpy's float32 ``arctan2`` runs at ~30 ns per element on the project VM (a scalar
libm loop), 100× its multiply; the remap maps of a 2048×1024 conversion need two per
texel.  :func:`atan2_f32` gets the same numbers to float rounding at ~4 ns per
element from vectorised pieces: OpenCV's ``cv2.phase`` as a start (SIMD, max error
≈ 1.7e-4 rad) and one exact correction step.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: (y·c − x·s)/(x·c + y·s) is never taken over a denominator below this (x = y = 0)
_TINY = np.float32(np.finfo(np.float32).tiny)
#: a correction larger than this means cv2.phase's start was not within its 1.7e-4
_FAR = np.float32(1e-3)


def atan2_f32(y: NDArray[np.float32], x: NDArray[np.float32]) -> NDArray[np.float32]:
    """``atan2(y, x)`` of float32 arrays modulo 2π: the angle in ``[0, 2π)`` as
    ``cv2.phase`` gives it, plus a correction below 2e-4 rad (so within 2e-4 of that
    range); a caller that needs ``(−π, π]`` or ``[0, 2π)`` exactly reduces it itself.

    Method: ``φ₀ = cv2.phase(x, y)``; with ``c, s = cos φ₀, sin φ₀``
    (``cv2.polarToCart``: the angle of ``(c, s)`` is ``φ₀`` within 7e-8 rad, as with
    numpy's float32 ``cos``/``sin``, at a third of their cost; the length of
    ``(c, s)`` does not matter), ``tan(θ − φ₀) = (y c − x s)/(x c + y s)`` exactly,
    and ``|θ − φ₀| ≤ 1.7e-4`` makes ``atan(e) = e`` to ``e³/3 < 2e-12``.  So
    ``θ = φ₀ + e``, within 4e-7 rad of the float64 ``arctan2`` (3.2e-7 measured, near
    2π where half a float32 ulp is 2.4e-7; ``tests/test_fastmath.py``).  ``x = y = 0``
    gives 0 (like ``arctan2``); where the start was not that close (``cv2.phase`` of
    vectors shorter than ~1e-8) the correction shows it and numpy's ``arctan2`` is
    used.

    Parameters
    ----------
    y, x : ndarray of float32, same shape
        Contiguous is fastest; any shape.

    Returns
    -------
    ndarray of float32, the shape of ``x``
    """
    import cv2

    shape = np.shape(x)
    xf = np.ascontiguousarray(x, dtype=np.float32).reshape(-1)
    yf = np.ascontiguousarray(y, dtype=np.float32).reshape(-1)
    if xf.size == 0:
        return np.zeros(shape, dtype=np.float32)
    phi = np.asarray(cv2.phase(xf, yf)).reshape(-1)
    c, s = (np.asarray(a).reshape(-1) for a in cv2.polarToCart(None, phi))
    num = yf * c
    num -= xf * s
    c *= xf
    s *= yf
    c += s  # x·c + y·s = r cos(θ − φ₀) > 0 unless x = y = 0
    np.maximum(c, _TINY, out=c)
    num /= c
    phi += num
    # cv2.phase adds an epsilon to its ratio's denominator: for |(x, y)| below ~1e-8
    # its start can be far off (and the correction then wrong); those few, numpy's
    far = np.abs(num) > _FAR
    if far.any():
        phi[far] = np.mod(np.arctan2(yf[far], xf[far]), np.float32(2 * np.pi))
    return phi.reshape(shape)
