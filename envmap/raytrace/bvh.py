"""Ray–triangle-mesh intersection: a bounding volume hierarchy traversed in numpy.

Build (:func:`build_bvh`): a complete binary tree over the triangles, built level by
level with vectorised operations.  At each level every node's triangles are sorted by
their centroid along the longest axis of the node's centroid bounds and split at the
middle index, so all leaves sit at depth ``D = ⌈log2(n / leaf_size)⌉`` and hold at most
``leaf_size`` triangles.  Node boxes are the unions of their triangles' boxes, computed
bottom-up.  Nodes are stored heap-style (children of ``k`` are ``2k + 1`` and ``2k + 2``).

Traversal (:func:`intersect_mesh`): a wavefront of rays, each with its current node
and its own stack of (far child, entry distance).  Every iteration handles one node for
every active ray at once: a leaf's triangles are tested in one vectorised
ray × leaf-triangles batch (Möller–Trumbore 1997); an inner node's two child boxes are
slab-tested together, the nearer entered child becomes the ray's next node and the
farther one, if also entered, is pushed; a ray without a next node pops its stack,
dropping entries entered beyond its current nearest hit (so primary rays stop early).
Shadow rays (``any_hit=True``) stop at their first hit before ``tmax``.  The per-ray and
per-node data are laid out as structure of arrays (``(…, m)`` blocks with the rays
contiguous: numpy's inner loops then run over the rays, ~3× faster than over ``(m, 3)``
rows).  The visiting order is the same as a stack that pushes the far child, then the
near one, so results (including ties between equal distances) do not depend on the
layout.  Rays are processed in chunks over a thread pool (numpy releases the GIL).
Needs only numpy (:mod:`envmap.shading` loads mesh files with trimesh).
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
    empty); for traversal, in structure-of-arrays form (node or leaf index last):
    ``kids (12, 2^D − 1)``, the boxes of each inner node's two children (rows
    [child][lo, hi][x, y, z]), and ``rows (9 · leaf_size, 2^D)``, each leaf's triangles
    (rows [v0, e1 = v1 − v0, e2 = v2 − v0][x, y, z][slot]; empty slots v0 = NaN)."""

    vertices: F64
    faces: I64
    lo: F64
    hi: F64
    leaves: I64
    depth: int
    kids: F64
    rows: F64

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
    # structure-of-arrays copies for traversal: the node / leaf index is the last axis,
    # so gathered blocks are (…, m) with the m rays contiguous (fast numpy inner loops)
    inner = np.arange(first)
    kids = np.stack([np.stack([lo[2 * inner + c], hi[2 * inner + c]]) for c in (1, 2)])
    kids = np.ascontiguousarray(kids.transpose(0, 1, 3, 2).reshape(12, first))
    rows = np.stack([t0, e1, e2]).transpose(0, 3, 2, 1)  # (3 vec, 3 xyz, slot, leaf)
    rows = np.ascontiguousarray(rows.reshape(9 * size, n_leaf))
    return BVH(v, f, lo, hi, leaves, depth, kids, rows)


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


def _leaf_hits(bvh: BVH, li: I64, o: F64, d: F64, tmin: float) -> tuple[F64, F64, F64]:
    """Möller–Trumbore of rays ``o, d (3, m)`` against the triangles of leaves ``li``:
    ``t, u, w (leaf_size, m)`` (t = inf where missed), written out per component (the
    same operations, in the same order, as :func:`intersect_brute`'s vector form)."""
    k = bvh.leaves.shape[1]
    tr = np.take(bvh.rows, li, axis=1).reshape(9, k, len(li))
    v0x, v0y, v0z, ax, ay, az, bx, by, bz = tr
    dx, dy, dz = d
    px = dy * bz - dz * by  # p = d × e2
    py = dz * bx - dx * bz
    pz = dx * by - dy * bx
    det = ax * px + ay * py + az * pz
    with np.errstate(divide="ignore", invalid="ignore"):
        idet = 1.0 / det
        sx, sy, sz = o[0] - v0x, o[1] - v0y, o[2] - v0z
        u = (sx * px + sy * py + sz * pz) * idet
        qx = sy * az - sz * ay  # q = s × e1
        qy = sz * ax - sx * az
        qz = sx * ay - sy * ax
        w = (dx * qx + dy * qy + dz * qz) * idet
        t = (bx * qx + by * qy + bz * qz) * idet
        good = (u >= 0) & (w >= 0) & (u + w <= 1) & (t > tmin) & np.isfinite(t)
    return np.where(good, t, np.inf), u, w


def _chunk(bvh: BVH, o: F64, d: F64, tmax: F64, any_hit: bool, tmin: float) -> MeshHit:
    n = len(o)
    with np.errstate(divide="ignore"):
        inv = 1.0 / d
    ray = np.ascontiguousarray(np.concatenate([o, inv, d], axis=1).T)  # (9, n): o, 1/d, d
    best = tmax.copy()
    tri = np.full(n, -1, dtype=np.int64)
    b1 = np.zeros(n)
    b2 = np.zeros(n)
    cap = 2 * bvh.depth + 2
    # flat stacks of the far children: entry k of ray i at i·cap + k
    stack = np.zeros(n * cap, dtype=np.int64)
    stack_t = np.zeros(n * cap)
    sp = np.zeros(n, dtype=np.int64)
    tn, tf = _slab(o, inv, bvh.lo[:1], bvh.hi[:1])
    enter = (tn <= tf) & (tf > tmin) & (tn < best)
    cur = np.where(enter, 0, -1)  # the node each ray visits next (−1: pop the stack)
    first = bvh.first_leaf
    act = np.flatnonzero(enter)
    while act.size:
        # rays without a current node pop one; entries beyond the nearest hit are dropped
        pop = act[cur[act] < 0]
        if pop.size:
            sp[pop] -= 1
            top = pop * cap + sp[pop]
            ok = stack_t[top] < best[pop]
            cur[pop[ok]] = stack[top[ok]]
        go = act[cur[act] >= 0]
        node = cur[go]
        is_leaf = node >= first
        if np.any(is_leaf):
            r = go[is_leaf]
            li = node[is_leaf] - first
            rd = np.take(ray, r, axis=1)
            t, u, w = _leaf_hits(bvh, li, rd[0:3], rd[6:9], tmin)
            j = np.argmin(t, axis=0)
            rows = np.arange(len(r))
            tj = t[j, rows]
            upd = tj < best[r]
            ru = r[upd]
            best[ru] = tj[upd]
            tri[ru] = bvh.leaves[li[upd], j[upd]]
            b1[ru] = u[j[upd], rows[upd]]
            b2[ru] = w[j[upd], rows[upd]]
            cur[r] = -1
            if any_hit:
                sp[ru] = 0
        if not np.all(is_leaf):
            inner = ~is_leaf
            r = go[inner]
            k = node[inner]
            rb = np.take(ray[:6], r, axis=1)  # (6, m): o, 1/d
            # slab test of both children at once: (child, lo/hi, xyz, m)
            ts = (np.take(bvh.kids, k, axis=1).reshape(2, 2, 3, len(k)) - rb[0:3]) * rb[3:6]
            a = np.fmin(ts[:, 0], ts[:, 1])
            z = np.fmax(ts[:, 0], ts[:, 1])
            tn = np.fmax(np.fmax(a[:, 0], a[:, 1]), a[:, 2])  # (2, m)
            tf = np.fmin(np.fmin(z[:, 0], z[:, 1]), z[:, 2])
            h = (tn <= tf) & (tf > tmin) & (tn < best[r])
            near1 = tn[0] <= tn[1]  # ties: child 1 first
            h_near = np.where(near1, h[0], h[1])
            h_far = np.where(near1, h[1], h[0])
            c1 = 2 * k + 1
            near = c1 + ~near1  # c1 where child 1 is nearer, else c1 + 1
            far = (2 * c1 + 1) - near
            # both entered: the far child waits on the stack, the near one is next
            both = np.flatnonzero(h_near & h_far)
            rr = r[both]
            pos = rr * cap + sp[rr]
            stack[pos] = far[both]
            stack_t[pos] = np.where(near1[both], tn[1, both], tn[0, both])
            sp[rr] += 1
            cur[r] = np.where(h_near, near, np.where(h_far, far, -1))
        act = act[(cur[act] >= 0) | (sp[act] > 0)]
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
