"""Checks that an image read by its shape alone is what its shape says (issue 16).

A 4:3 photo fits the ``hcross`` layout and a 2:1 photo the lat-long, so
:func:`envmap.load` would read either silently.  These scores tell such a photo from
a probe; :func:`warn_if_unlike` logs a warning naming the file and what to pass.

* **Unused cross cells** (:func:`unused_cell_share`): a cross has six unused cells,
  which tools write empty or constant.  The score is the share of their pixels whose
  log luminance differs from the cell's median by more than :data:`CELL_REL`; a photo
  fills them.
* **Lat-long wrap and poles** (:func:`latlong_scores`): in a lat-long the first and
  last columns are neighbours, and the first and last rows each see one point (a pole)
  across their whole width.  ``seam`` is the mean |Δ log Y| across the wrap over the
  mean between adjacent columns (≈ 1 for a probe); ``pole`` is the mean deviation of
  the two edge rows from their own mean over that of all rows (≈ 0 for a probe).
"""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray

from .. import layouts as _layouts

log = logging.getLogger("envmap")

#: a pixel of an unused cell "has content" when its log luminance (channel mean, plus
#: CELL_FLOOR × the faces' median) is this far from the cell's median (±22 %)
CELL_REL, CELL_FLOOR = 0.2, 0.01
#: warn when more than this share of the unused cells' pixels has content: envmap's
#: crosses of the real probes measure 0, 4:3 crops of those probes 0.26–0.71
#: (tests/test_inferred.py); 0.1 leaves room for a lossy cross's ringing at cell edges
CELL_SHARE = 0.1
#: warn for a lat-long read by its shape when both scores exceed these: the three real
#: probes of tests/data and the probes_synth scenes measure seam ≤ 1.91, pole ≤ 1.15
#: (seam ≤ 0.69 where pole > 0.2); 2:1 crops of the real probes seam ≥ 3.0, pole ≥ 0.45
SEAM_RATIO, POLE_RATIO = 2.5, 0.3


def _log_y(px: NDArray) -> NDArray[np.float64]:
    y = np.nan_to_num(np.asarray(px, dtype=np.float64)[..., :3].mean(axis=-1), nan=0.0)
    y = np.maximum(np.minimum(y, np.finfo(np.float32).max), 0.0)
    return np.log(y + 1e-3 * max(float(np.median(y)), 1e-6))


def unused_cell_share(img: NDArray, layout: str) -> float:
    """Share of the unused cells' pixels with content (module doc); 0 for a strip."""
    lay = _layouts.get(layout)
    n = lay.face_size(img.shape)
    if n is None:
        return 0.0
    used = {(c.col, c.row) for c in lay.cells}
    a = np.asarray(img)
    a = a if a.ndim == 3 else a[..., None]

    step = max(1, n // 128)  # every step-th pixel of a cell: the share, not its detail

    def cell(col: int, row: int) -> NDArray[np.float64]:
        c = a[row * n : (row + 1) * n : step, col * n : (col + 1) * n : step]
        y = np.nan_to_num(c.astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        return np.maximum(y[..., :3].mean(axis=-1), 0.0)

    faces = np.stack([cell(c, r) for c, r in used])
    floor = CELL_FLOOR * (float(np.median(faces)) or 1.0)  # near-black noise stays flat
    hits = total = 0
    for col in range(lay.cols):
        for row in range(lay.rows):
            if (col, row) in used:
                continue
            y = np.log(cell(col, row) + floor)
            hits += int(np.count_nonzero(np.abs(y - np.median(y)) > CELL_REL))
            total += y.size
    return hits / total if total else 0.0


def latlong_scores(px: NDArray) -> tuple[float, float]:
    """``(seam, pole)`` of an ``(H, W, C)`` image read as a lat-long (module doc), over
    every row up to 256 rows, else every k-th row plus the two edge rows."""
    step = max(1, px.shape[0] // 256)
    y = _log_y(np.concatenate([px[:1], px[1:-1:step], px[-1:]]))
    adj = float(np.abs(np.diff(y, axis=1)).mean())
    seam = float(np.abs(y[:, 0] - y[:, -1]).mean()) / max(adj, 1e-12)
    edge = y[[0, -1]]
    rows = float(np.abs(edge - edge.mean(axis=1, keepdims=True)).mean())
    allr = float(np.abs(y - y.mean(axis=1, keepdims=True)).mean())
    return seam, rows / max(allr, 1e-12)


def warn_if_unlike(path: str, pixels: NDArray, projection: str, layout: str | None,
                   by_shape: bool) -> None:  # fmt: skip
    """Log a warning when ``pixels`` do not look like the ``projection``/``layout`` they
    are read as: a cross whose unused cells hold content (always checked), a lat-long
    read by its 2:1 shape alone whose wrap and poles are not a probe's."""
    lay = None if layout in (None, "faces") else _layouts.get(layout)
    if lay is not None and len(lay.cells) < lay.cols * lay.rows:
        share = unused_cell_share(pixels, layout)
        if share > CELL_SHARE:
            log.warning(
                "%s: read as a cube map in layout %s, but its unused cells are not empty "
                "(%.0f%% of their pixels hold content, which is dropped): if it is a photo "
                "or another projection, give the projection (--from / projection=)",
                path,
                layout,
                100 * share,
            )
    elif projection == "latlong" and by_shape and min(pixels.shape[:2]) >= 8:
        seam, pole = latlong_scores(pixels)
        if seam > SEAM_RATIO and pole > POLE_RATIO:
            log.warning(
                "%s: read as a lat-long by its 2:1 shape, but it does not wrap (the "
                "left and right edges differ %.1f× more than neighbouring columns) and "
                "its top and bottom rows are not poles: if it is a photo or another "
                "projection, give the projection (--from / projection=)",
                path,
                seam,
            )
