"""The vectorised ray caster of a shading scene: nearest hits and shadow rays.

Analytic shapes go through :func:`envmap.raytrace.intersect` (packed once with
:func:`envmap.raytrace.pack_shapes`), meshes through
:func:`envmap.raytrace.intersect_mesh`; the nearest of all wins.  Rays are chunked over
a thread pool like :func:`envmap.raytrace.nearest_hits`.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..raytrace import PRIMITIVES, intersect, intersect_mesh, pack_shapes
from ..raytrace.primitives import usable_cores
from .materials import _rowdot
from .shapes import Mesh

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]
CHUNK = 1 << 15


class SceneHit(NamedTuple):
    """Nearest hits: ``t (n,)`` (inf = miss), ``shape (n,)`` index into the scene's
    shapes (−1 = miss), ``tri (n,)`` and barycentrics ``bary (n, 2)`` for meshes, and
    the geometric normal ``ng (n, 3)`` facing the ray."""

    t: F64
    shape: I64
    tri: I64
    bary: F64
    ng: F64


def _workers() -> int:
    return usable_cores()


@dataclass(frozen=True)
class Geometry:
    """Ray casting over ``shapes`` (analytic ones packed per primitive kind)."""

    shapes: tuple[Any, ...]

    def __post_init__(self) -> None:
        analytic = [i for i, s in enumerate(self.shapes) if not isinstance(s, Mesh)]
        meshes = [i for i, s in enumerate(self.shapes) if isinstance(s, Mesh)]
        packed = pack_shapes([self.shapes[i] for i in analytic]) if analytic else None
        object.__setattr__(self, "_analytic", np.array(analytic, dtype=np.int64))
        object.__setattr__(self, "_meshes", meshes)
        object.__setattr__(self, "_packed", packed)

    def _analytic_hits(self, o: F64, d: F64) -> tuple[F64, I64, F64]:
        n = len(o)
        if self._packed is None:
            return np.full(n, np.inf), np.full(n, -1, np.int64), np.zeros((n, 3))
        t = np.empty(n)
        k = np.empty(n, dtype=np.int64)
        ng = np.empty((n, 3))

        def work(s: int) -> None:
            h = intersect(self._packed, o[s : s + CHUNK], d[s : s + CHUNK])
            t[s : s + CHUNK], ng[s : s + CHUNK] = h.t, h.normal
            k[s : s + CHUNK] = np.where(h.obj >= 0, self._analytic[np.maximum(h.obj, 0)], -1)

        with ThreadPoolExecutor(_workers()) as ex:
            list(ex.map(work, range(0, n, CHUNK)))
        return t, k, ng

    def _analytic_blocked(
        self, o: F64, d: F64, tmax: F64, threads: int | None = None
    ) -> NDArray[np.bool_]:
        """Any analytic shape closer than ``tmax``: the distance kernels of
        :data:`envmap.raytrace.PRIMITIVES` only (no normals), chunked over threads."""
        out = np.zeros(len(o), dtype=bool)
        if self._packed is None:
            return out

        def work(s: int) -> None:
            sl = slice(s, s + CHUNK)
            for cls, (_, arrs) in self._packed.kinds.items():
                t = PRIMITIVES.get(cls).distances(o[sl], d[sl], *arrs)
                out[sl] |= np.min(t, axis=1) < tmax[sl]

        with ThreadPoolExecutor(threads or _workers()) as ex:
            list(ex.map(work, range(0, len(o), CHUNK)))
        return out

    def hit(self, origins: F64, dirs: F64) -> SceneHit:
        """Nearest hits of rays ``origins, dirs (n, 3)`` (``dirs`` unit)."""
        o = np.ascontiguousarray(origins, dtype=np.float64).reshape(-1, 3)
        d = np.ascontiguousarray(dirs, dtype=np.float64).reshape(-1, 3)
        t, shape, ng = self._analytic_hits(o, d)
        tri = np.full(len(o), -1, dtype=np.int64)
        bary = np.zeros((len(o), 2))
        for i in self._meshes:
            m = self.shapes[i]
            h = intersect_mesh(m.bvh, o, d, t)  # only hits nearer than the current best
            better = h.tri >= 0
            if not np.any(better):
                continue
            t = np.where(better, h.t, t)
            shape = np.where(better, i, shape)
            tri = np.where(better, h.tri, tri)
            bary[better] = np.stack([h.b1[better], h.b2[better]], axis=-1)
            f = m.faces[h.tri[better]]
            v = m.vertices
            fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
            fn /= np.linalg.norm(fn, axis=1, keepdims=True)
            ng[better] = np.where((_rowdot(fn, d[better]) > 0)[:, None], -fn, fn)
        return SceneHit(t, shape, tri, bary, ng)

    def occluded(
        self, origins: F64, dirs: F64, tmax: F64, threads: int | None = None
    ) -> NDArray[np.bool_]:
        """Whether anything lies on the rays strictly before ``tmax (n,)``; ``threads``
        (None: one per usable core) — 1 when the caller already runs on every core."""
        o = np.ascontiguousarray(origins, dtype=np.float64).reshape(-1, 3)
        d = np.ascontiguousarray(dirs, dtype=np.float64).reshape(-1, 3)
        tmax = np.broadcast_to(np.asarray(tmax, dtype=np.float64), (len(o),))
        blocked = self._analytic_blocked(o, d, tmax, threads)
        for i in self._meshes:
            free = ~blocked
            if not np.any(free):
                break
            h = intersect_mesh(
                self.shapes[i].bvh, o[free], d[free], tmax[free], any_hit=True, threads=threads
            )
            blocked[np.flatnonzero(free)[h.tri >= 0]] = True
        return blocked
