"""Ray–triangle-mesh intersection: a bounding volume hierarchy traversed in numpy.

Build (:func:`build_bvh`): a complete binary tree over the triangles, built level by
level with vectorised operations.  At each level every node's triangles are sorted by
their centroid along the longest axis of the node's centroid bounds and split at the
middle index, so all leaves sit at depth ``D = ⌈log2(n / leaf_size)⌉`` and hold at most
``leaf_size`` triangles.  Node boxes are the unions of their triangles' boxes, computed
bottom-up.  Nodes are stored heap-style (children of ``k`` are ``2k + 1`` and ``2k + 2``).

Traversal (:func:`intersect_mesh`): every ray has its own stack of (node, entry
distance); each iteration pops one node for every active ray at once (a wavefront of
rays), skips it when its box is entered beyond the ray's current nearest hit, tests the
leaf's triangles (Möller–Trumbore 1997) or pushes the children that the ray enters,
nearest last so it is popped first.  Shadow rays (``any_hit=True``) stop at their first
hit before ``tmax``.  Rays are processed in chunks over a thread pool (numpy releases the
GIL).  Needs only numpy (trimesh is used by :mod:`envmap.shading` to load files).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]
TMIN = 1e-9


@dataclass(frozen=True)
class BVH:
    """A mesh and its tree: ``vertices (V, 3)``, ``faces (F, 3)``; heap-ordered node
    boxes ``lo, hi (2^{D+1} − 1, 3)``; ``leaves (2^D, leaf_size)`` triangle ids (−1 =
    empty); per-leaf triangle data ``v0, e1, e2 (2^D, leaf_size, 3)``."""

    vertices: F64
    faces: I64
    lo: F64
    hi: F64
    leaves: I64
    v0: F64
    e1: F64
    e2: F64
    depth: int

    @property
    def first_leaf(self) -> int:
        return (1 << self.depth) - 1


class MeshHit(NamedTuple):
    """Nearest hits: ``t (n,)`` (inf = miss), triangle ``tri (n,)`` (−1 = miss) and
    barycentrics ``b1, b2 (n,)`` (the point is ``(1 − b1 − b2) v0 + b1 v1 + b2 v2``)."""

    t: F64
    tri: I64
    b1: F64
    b2: F64


def build_bvh(vertices: ArrayLike, faces: ArrayLike, leaf_size: int = 8) -> BVH:
    """Build the tree of the module doc for ``vertices (V, 3)`` and ``faces (F, 3)``."""
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    n = len(f)
    if n == 0 or f.ndim != 2 or f.shape[1] != 3 or v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"a mesh needs (V, 3) vertices and ≥ 1 (F, 3) faces, got {f.shape}")
    tri = v[f]  # (F, 3, 3)
    cen = tri.mean(axis=1)
    depth = max(0, math.ceil(math.log2(max(n / leaf_size, 1.0))))
    order = np.arange(n)
    for level in range(depth):
        k = 1 << level
        bounds = (np.arange(k + 1) * n) >> level  # segment i = [b_i, b_{i+1})
        seg = np.repeat(np.arange(k), np.diff(bounds))
        c = cen[order]
        lo = np.minimum.reduceat(c, bounds[:-1], axis=0)
        hi = np.maximum.reduceat(c, bounds[:-1], axis=0)
        axis = np.argmax(hi - lo, axis=1)
        key = c[np.arange(n), axis[seg]]
        order = order[np.lexsort((key, seg))]
    n_leaf = 1 << depth
    bounds = (np.arange(n_leaf + 1) * n) >> depth
    size = int(np.max(np.diff(bounds)))
    slot = np.arange(n) - bounds[:-1][np.repeat(np.arange(n_leaf), np.diff(bounds))]
    leaves = np.full((n_leaf, size), -1, dtype=np.int64)
    leaves[np.repeat(np.arange(n_leaf), np.diff(bounds)), slot] = order
    # leaf boxes, then internal boxes bottom-up
    n_nodes = 2 * n_leaf - 1
    lo = np.full((n_nodes, 3), np.inf)
    hi = np.full((n_nodes, 3), -np.inf)
    tlo, thi = tri.min(axis=1), tri.max(axis=1)
    ok = leaves >= 0
    safe = np.where(ok, leaves, 0)
    first = n_leaf - 1
    lo[first:] = np.where(ok[..., None], tlo[safe], np.inf).min(axis=1)
    hi[first:] = np.where(ok[..., None], thi[safe], -np.inf).max(axis=1)
    for level in range(depth - 1, -1, -1):
        a, b = (1 << level) - 1, (1 << (level + 1)) - 1
        kids = 2 * np.arange(a, b) + 1
        lo[a:b] = np.minimum(lo[kids], lo[kids + 1])
        hi[a:b] = np.maximum(hi[kids], hi[kids + 1])
    t0 = np.where(ok[..., None], tri[safe, 0], np.nan)
    e1 = np.where(ok[..., None], tri[safe, 1] - tri[safe, 0], 0.0)
    e2 = np.where(ok[..., None], tri[safe, 2] - tri[safe, 0], 0.0)
    return BVH(v, f, lo, hi, leaves, t0, e1, e2, depth)


def _slab(o: F64, inv: F64, lo: F64, hi: F64) -> tuple[F64, F64]:
    """Entry and exit distances ``(m,)`` of rays into boxes (slab method, per axis)."""
    t1 = (lo - o) * inv
    t2 = (hi - o) * inv
    a = np.fmin(t1, t2)
    z = np.fmax(t1, t2)
    tn = np.fmax(np.fmax(a[:, 0], a[:, 1]), a[:, 2])
    tf = np.fmin(np.fmin(z[:, 0], z[:, 1]), z[:, 2])
    return tn, tf


def _cross(a: F64, b: F64) -> F64:
    """Row-wise cross product of ``(..., 3)`` arrays (no axis juggling)."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


def _dot(a: F64, b: F64) -> F64:
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def _chunk(bvh: BVH, o: F64, d: F64, tmax: F64, any_hit: bool, tmin: float) -> MeshHit:
    n = len(o)
    with np.errstate(divide="ignore"):
        inv = 1.0 / d
    best = tmax.copy()
    tri = np.full(n, -1, dtype=np.int64)
    b1 = np.zeros(n)
    b2 = np.zeros(n)
    cap = 2 * bvh.depth + 2
    # flat stacks: entry k of ray i at i·cap + k
    stack = np.zeros(n * cap, dtype=np.int64)
    stack_t = np.zeros(n * cap)
    sp = np.zeros(n, dtype=np.int64)
    tn, tf = _slab(o, inv, bvh.lo[:1], bvh.hi[:1])
    enter = (tn <= tf) & (tf > tmin) & (tn < best)
    sp[enter] = 1
    stack_t[::cap] = tn
    first = bvh.first_leaf
    act = np.flatnonzero(sp > 0)
    while act.size:
        sp[act] -= 1
        top = act * cap + sp[act]
        node = stack[top]
        alive = stack_t[top] < best[act]
        leaf = alive & (node >= first)
        inner = alive & (node < first)
        if np.any(leaf):
            r = act[leaf]
            li = node[leaf] - first
            v0, e1, e2 = bvh.v0[li], bvh.e1[li], bvh.e2[li]  # (m, k, 3)
            dr = d[r][:, None, :]
            p = _cross(dr, e2)
            det = _dot(e1, p)
            with np.errstate(divide="ignore", invalid="ignore"):
                idet = 1.0 / det
                s = o[r][:, None, :] - v0
                u = _dot(s, p) * idet
                q = _cross(s, e1)
                w = _dot(dr, q) * idet
                t = _dot(e2, q) * idet
                good = (u >= 0) & (w >= 0) & (u + w <= 1) & (t > tmin) & np.isfinite(t)
            t = np.where(good, t, np.inf)
            j = np.argmin(t, axis=1)
            rows = np.arange(len(r))
            tj = t[rows, j]
            upd = tj < best[r]
            ru = r[upd]
            best[ru] = tj[upd]
            tri[ru] = bvh.leaves[li[upd], j[upd]]
            b1[ru] = u[rows[upd], j[upd]]
            b2[ru] = w[rows[upd], j[upd]]
            if any_hit:
                sp[ru] = 0
        if np.any(inner):
            r = act[inner]
            c1 = 2 * node[inner] + 1
            orr, ir, br = o[r], inv[r], best[r]
            tn1, tf1 = _slab(orr, ir, bvh.lo[c1], bvh.hi[c1])
            tn2, tf2 = _slab(orr, ir, bvh.lo[c1 + 1], bvh.hi[c1 + 1])
            h1 = (tn1 <= tf1) & (tf1 > tmin) & (tn1 < br)
            h2 = (tn2 <= tf2) & (tf2 > tmin) & (tn2 < br)
            near1 = tn1 <= tn2
            # push the far child first, the near one last (popped next)
            for push_first in (True, False):
                take_1 = near1 != push_first  # first push: the far child
                hit = np.where(take_1, h1, h2)
                rr = r[hit]
                pos = rr * cap + sp[rr]
                stack[pos] = np.where(take_1, c1, c1 + 1)[hit]
                stack_t[pos] = np.where(take_1, tn1, tn2)[hit]
                sp[rr] += 1
        act = act[sp[act] > 0]
    return MeshHit(np.where(tri >= 0, best, np.inf), tri, b1, b2)


def intersect_mesh(
    bvh: BVH,
    origins: ArrayLike,
    dirs: ArrayLike,
    tmax: ArrayLike = np.inf,
    *,
    any_hit: bool = False,
    tmin: float = TMIN,
    chunk: int = 1 << 15,
    threads: int | None = None,
) -> MeshHit:
    """Nearest (or, with ``any_hit``, some) hit before ``tmax`` of rays ``origins,
    dirs (n, 3)`` (``dirs`` unit) with the mesh of ``bvh``; see the module doc."""
    from concurrent.futures import ThreadPoolExecutor

    d = np.ascontiguousarray(np.asarray(dirs, dtype=np.float64).reshape(-1, 3))
    o = np.ascontiguousarray(np.broadcast_to(np.asarray(origins, dtype=np.float64), d.shape))
    tm = np.ascontiguousarray(np.broadcast_to(np.asarray(tmax, dtype=np.float64), d.shape[:1]))
    n = len(d)
    t = np.empty(n)
    tri = np.empty(n, dtype=np.int64)
    b1 = np.empty(n)
    b2 = np.empty(n)

    def work(s: int) -> None:
        sl = slice(s, s + chunk)
        t[sl], tri[sl], b1[sl], b2[sl] = _chunk(bvh, o[sl], d[sl], tm[sl], any_hit, tmin)

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1
    with ThreadPoolExecutor(max(1, threads or cores)) as ex:
        list(ex.map(work, range(0, n, chunk)))
    return MeshHit(t, tri, b1, b2)


def intersect_brute(vertices: ArrayLike, faces: ArrayLike, o: ArrayLike, d: ArrayLike) -> MeshHit:
    """Reference: every ray against every triangle (Möller–Trumbore), ``(n, F)`` memory;
    for tests on small meshes."""
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    o = np.asarray(o, float).reshape(-1, 3)
    d = np.asarray(d, float).reshape(-1, 3)
    v0, e1, e2 = v[f[:, 0]], v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]
    p = np.cross(d[:, None, :], e2[None])
    det = np.einsum("fi,nfi->nf", e1, p)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = o[:, None, :] - v0[None]
        u = np.einsum("nfi,nfi->nf", s, p) / det
        q = np.cross(s, e1[None])
        w = np.einsum("ni,nfi->nf", d, q) / det
        t = np.einsum("fi,nfi->nf", e2, q) / det
        good = (u >= 0) & (w >= 0) & (u + w <= 1) & (t > TMIN) & np.isfinite(t)
    t = np.where(good, t, np.inf)
    j = np.argmin(t, axis=1)
    r = np.arange(len(o))
    tj = t[r, j]
    hit = np.isfinite(tj)
    return MeshHit(
        tj, np.where(hit, j, -1), np.where(hit, u[r, j], 0.0), np.where(hit, w[r, j], 0.0)
    )
