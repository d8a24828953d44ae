"""Orthonormal frames about unit vectors (for sampling about an axis and for tangents)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


def orthonormal_frame(n: F64) -> tuple[F64, F64]:
    """Two unit tangents ``t1, t2 (..., 3)`` with ``(t1, t2, n)`` right-handed and
    orthonormal, for unit ``n (..., 3)``; continuous except across ``n_z = 0``.

    References
    ----------
    Duff, Burgess, Christensen, Hery, Kensler, Liani, Villemin, "Building an
    Orthonormal Basis, Revisited", JCGT 6(1), 2017 (listing 3).
    """
    s = np.where(n[..., 2] >= 0, 1.0, -1.0)
    a = -1.0 / (s + n[..., 2])
    b = n[..., 0] * n[..., 1] * a
    t1 = np.stack([1.0 + s * n[..., 0] ** 2 * a, s * b, -s * n[..., 0]], axis=-1)
    t2 = np.stack([b, s + n[..., 1] ** 2 * a, -n[..., 1]], axis=-1)
    return t1, t2
