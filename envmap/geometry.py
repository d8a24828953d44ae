"""Vector and rotation helpers in envmap's one world frame (+Y up, forward F = +Z).

All functions take directions as arrays ``(..., 3)`` with the vector on the last axis
and broadcast over leading axes (docs/conventions.md §0, §1.1).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import UsageError

FORWARD = np.array([0.0, 0.0, 1.0])
UP = np.array([0.0, 1.0, 0.0])


def normalize(v: ArrayLike) -> NDArray[np.floating]:
    """Unit vectors along ``v`` ``(..., 3)``; zero or non-finite inputs give NaN.

    Any finite non-zero vector normalises, however large or small its components.

    The dtype is kept for float32/float64 input (others become float64).
    """
    v = np.asarray(v)
    if not np.issubdtype(v.dtype, np.floating):
        v = v.astype(np.float64)
    # divide by the largest |component| first, so that finite vectors whose squared
    # norm would over- or underflow (1e200, 1e-200) still normalise
    m = np.max(np.abs(v), axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        v = v / m
        n = np.sqrt(np.sum(v * v, axis=-1, keepdims=True))
        out = v / n
    bad = ~(np.isfinite(n) & (n > 0) & np.isfinite(m))
    if np.any(bad):
        out = np.where(bad, np.nan, out)
    return out


def angle_between(a: ArrayLike, b: ArrayLike) -> NDArray[np.floating]:
    """Angle in radians between unit vectors, ``atan2(|a×b|, a·b)`` (docs/conventions.md §0)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    c = np.cross(a, b)
    return np.arctan2(np.sqrt(np.sum(c * c, axis=-1)), np.sum(a * b, axis=-1))


def reflect(dirs: ArrayLike, normals: ArrayLike) -> NDArray[np.floating]:
    """Mirror ``d = dirs (..., 3)`` about the normals ``n = normals (..., 3)``:
    ``2 (d·n) n − d`` (both pointing away)."""
    d = np.asarray(dirs)
    n = np.asarray(normals)
    return 2.0 * np.sum(d * n, axis=-1, keepdims=True) * n - d


def rot_y(theta: float) -> NDArray[np.float64]:
    """``R_y(θ)`` of docs/conventions.md §1.1 (radians; ``R_y(90°)`` maps +Z → +X)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_x(theta: float) -> NDArray[np.float64]:
    """Rotation about +X by ``θ`` radians (right-handed; +Y → +Z at 90°)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_z(theta: float) -> NDArray[np.float64]:
    """Rotation about +Z by ``θ`` radians (right-handed; +X → +Y at 90°)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def yaw_pitch_roll(yaw: float, pitch: float = 0.0, roll: float = 0.0) -> NDArray[np.float64]:
    """World-from-probe rotation from angles in **degrees**.

    ``Q = R_y(yaw) · R_x(−pitch) · R_z(roll)``: yaw turns about +Y (positive yaw brings
    F = +Z toward +X, docs/conventions.md §1.1), pitch tilts F upward toward +Y, roll turns about
    the forward axis.  Applying ``Q`` to a map means ``L_world(d) = L_map(Q⁻¹ d)``: the
    content seen at F moves to ``Q F``.
    """
    y, p, r = np.deg2rad([yaw, pitch, roll])
    return rot_y(y) @ rot_x(-p) @ rot_z(r)


def as_rotation(rotation: object) -> NDArray[np.float64] | None:
    """Normalise a rotation argument to a 3×3 float64 matrix (or ``None`` for identity).

    Accepts ``None``, a 3×3 matrix, a ``(yaw, pitch, roll)`` triple in degrees, a
    ``"yaw,pitch,roll"`` string, or a :class:`scipy.spatial.transform.Rotation`.

    Raises
    ------
    UsageError
        If the value is none of these, or the matrix is not a proper rotation.
    """
    if rotation is None:
        return None
    if hasattr(rotation, "as_matrix"):
        m = np.asarray(rotation.as_matrix(), dtype=np.float64)  # type: ignore[union-attr]
    elif isinstance(rotation, str):
        try:
            parts = [float(x) for x in rotation.split(",")]
        except ValueError:
            raise UsageError(f"rotation {rotation!r} is not 'YAW,PITCH,ROLL' in degrees") from None
        if not 1 <= len(parts) <= 3:
            raise UsageError(f"rotation {rotation!r} is not 'YAW,PITCH,ROLL' in degrees")
        m = yaw_pitch_roll(*parts)
    else:
        arr = np.asarray(rotation, dtype=np.float64)
        if arr.shape == (3, 3):
            m = arr
        elif arr.ndim == 1 and 1 <= arr.shape[0] <= 3:
            m = yaw_pitch_roll(*arr.tolist())
        else:
            raise UsageError(
                "rotation must be a 3×3 matrix or (yaw, pitch, roll) degrees, "
                f"got shape {arr.shape}"
            )
    if not np.all(np.isfinite(m)):
        raise UsageError("rotation matrix has non-finite entries")
    if not np.allclose(m @ m.T, np.eye(3), atol=1e-6) or np.linalg.det(m) < 0:
        raise UsageError("rotation matrix is not orthonormal with determinant +1")
    return m


def rotation_is_identity(m: NDArray[np.float64] | None) -> bool:
    return m is None or bool(np.allclose(m, np.eye(3), atol=1e-15))


def fmt_vec(v: Sequence[float]) -> str:
    return "(" + ", ".join(f"{x:.4g}" for x in v) + ")"
