"""Independent helpers shared by the projection contract tests (written from
docs/conventions.md, deliberately not calling envmap's own geometry code)."""

from __future__ import annotations

import numpy as np

from envmap.errors import UsageError


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def random_dirs(n: int, seed: int) -> np.ndarray:
    """``n`` random unit directions ``(n, 3)`` (normal samples, normalised)."""
    return unit(np.random.default_rng(seed).normal(size=(n, 3)))


def angle(a, b) -> np.ndarray:
    """docs/conventions.md §0: ``atan2(|a×b|, a·b)``, stable near 0 and π (``acos`` would lose
    half the digits)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def allowed_shapes(proj, sizes) -> list[tuple[int, ...]]:
    """``proj.shape(size)`` for the sizes the projection accepts (octahedral: even)."""
    out = []
    for n in sizes:
        try:
            out.append(proj.check_shape(proj.shape(n)))
        except UsageError:
            pass
    return out
