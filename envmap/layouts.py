"""Cube-map layouts of a single image, as data (docs/conventions.md §2.2.1).

A layout says where each of the six faces (+X, −X, +Y, −Y, +Z, −Z, the internal order of
:class:`envmap.projections.CubeMap`) sits in one image, in cells of ``N × N`` texels:

========  ========  ===========================================================
layout    size      placement ``(column, row)`` in units of N
========  ========  ===========================================================
hcross    4N × 3N   +Y (1,0); −X (0,1), +Z (1,1), +X (2,1), −Z (3,1); −Y (1,2)
vcross    3N × 4N   +Y (1,0); −X (0,1), +Z (1,1), +X (2,1); −Y (1,2); −Z (1,3)
                    **rotated 180°**
hstrip    6N × N    faces 0..5 left → right
vstrip    N × 6N    faces 0..5 top → bottom
faces     6 images  one ``N × N`` image per face (``faces_to_image`` returns the
                    ``(6, N, N, C)`` stack itself)
========  ========  ===========================================================

Unused cells are 0.  Faces are placed exactly as the cube map stores them (``s`` right,
``t`` down) unless a cell states a rotation.  Layouts are only used at I/O time; inside
envmap a cube map is always ``(6, N, N, C)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import UsageError
from .registry import Registry


@dataclass(frozen=True)
class Cell:
    """One face placed in a layout: face index, cell column and row, 180° rotation."""

    face: int
    col: int
    row: int
    rot180: bool = False


@dataclass(frozen=True)
class CubeLayout:
    """A cube layout: ``cols × rows`` cells of ``N × N`` texels holding the six faces.

    ``separate`` marks the ``faces`` layout (six separate images, no atlas).
    """

    name: str
    description: str
    cols: int
    rows: int
    cells: tuple[Cell, ...]
    separate: bool = False

    def image_shape(self, size: int) -> tuple[int, int]:
        """``(H, W)`` of the single image for face size ``size``."""
        return self.rows * size, self.cols * size

    def face_size(self, shape: tuple[int, ...]) -> int | None:
        """Face size ``N`` of an image of shape ``(H, W, ...)``, or ``None`` if it
        does not fit this layout."""
        if self.separate or len(shape) < 2:
            return None
        h, w = int(shape[0]), int(shape[1])
        if h < 1 or h % self.rows or w % self.cols:
            return None
        n = h // self.rows
        return n if w // self.cols == n else None


def _strip(horizontal: bool) -> tuple[Cell, ...]:
    return tuple(Cell(f, f, 0) if horizontal else Cell(f, 0, f) for f in range(6))


# face indices: 0 +X, 1 −X, 2 +Y, 3 −Y, 4 +Z, 5 −Z
LAYOUTS: Registry[CubeLayout] = Registry("cube layout")
LAYOUTS.add(
    "hcross",
    CubeLayout(
        "hcross",
        "horizontal cross 4N×3N: +Y above; −X +Z +X −Z; −Y below (seamless)",
        4,
        3,
        (Cell(2, 1, 0), Cell(1, 0, 1), Cell(4, 1, 1), Cell(0, 2, 1), Cell(5, 3, 1), Cell(3, 1, 2)),
    ),
    "horizontal_cross",
    "cross",
)
LAYOUTS.add(
    "vcross",
    CubeLayout(
        "vcross",
        "vertical cross 3N×4N: +Y; −X +Z +X; −Y; −Z rotated 180° (seamless)",
        3,
        4,
        (
            Cell(2, 1, 0),
            Cell(1, 0, 1),
            Cell(4, 1, 1),
            Cell(0, 2, 1),
            Cell(3, 1, 2),
            Cell(5, 1, 3, rot180=True),
        ),
    ),
    "vertical_cross",
)
LAYOUTS.add(
    "hstrip",
    CubeLayout("hstrip", "horizontal strip 6N×N: +X −X +Y −Y +Z −Z", 6, 1, _strip(True)),
    "strip",
    "horizontal_strip",
)
LAYOUTS.add(
    "vstrip",
    CubeLayout("vstrip", "vertical strip N×6N: +X −X +Y −Y +Z −Z", 1, 6, _strip(False)),
    "vertical_strip",
    "column",
)
LAYOUTS.add(
    "faces",
    CubeLayout(
        "faces",
        "six separate N×N images (file pattern with {face} → px nx py ny pz nz)",
        1,
        1,
        tuple(Cell(f, 0, 0) for f in range(6)),
        separate=True,
    ),
    "separate",
)

#: names substituted for ``{face}`` in the ``faces`` layout's path pattern
FACE_FILE_NAMES = ("px", "nx", "py", "ny", "pz", "nz")


def get(layout: str | CubeLayout) -> CubeLayout:
    """The layout registered as ``layout`` (a :class:`CubeLayout` passes through)."""
    if isinstance(layout, CubeLayout):
        return layout
    return LAYOUTS.get(layout)


def names() -> list[str]:
    """Canonical layout names in registry order."""
    return LAYOUTS.names()


def _rot(face: NDArray, rot180: bool) -> NDArray:
    return face[::-1, ::-1] if rot180 else face


def faces_to_image(faces: ArrayLike, layout: str | CubeLayout) -> NDArray:
    """Assemble six cube faces into one image.

    Parameters
    ----------
    faces : array_like, shape (6, N, N, C)
        Faces +X, −X, +Y, −Y, +Z, −Z (any dtype; kept).
    layout : str or CubeLayout
        A registered layout name (see :func:`names`).

    Returns
    -------
    ndarray, shape (rows·N, cols·N, C)
        The layout image, unused cells 0.  For ``faces`` the ``(6, N, N, C)`` stack
        itself (a copy).

    Raises
    ------
    UsageError
        If ``faces`` is not ``(6, N, N, C)``.
    """
    lay = get(layout)
    f = np.asarray(faces)
    if f.ndim != 4 or f.shape[0] != 6 or f.shape[1] != f.shape[2] or f.shape[1] < 1:
        raise UsageError(f"cube faces must have shape (6, N, N, C), got {f.shape}")
    if lay.separate:
        return f.copy()
    n = f.shape[1]
    out = np.zeros((lay.rows * n, lay.cols * n, f.shape[3]), dtype=f.dtype)
    for c in lay.cells:
        out[c.row * n : (c.row + 1) * n, c.col * n : (c.col + 1) * n] = _rot(f[c.face], c.rot180)
    return out


def image_to_faces(img: ArrayLike, layout: str | CubeLayout) -> NDArray:
    """Cut the six cube faces out of a layout image (inverse of :func:`faces_to_image`).

    Parameters
    ----------
    img : array_like, shape (H, W, C) or (H, W)
        The layout image (``faces``: the ``(6, N, N, C)`` stack).
    layout : str or CubeLayout

    Returns
    -------
    ndarray, shape (6, N, N, C)
        Faces +X, −X, +Y, −Y, +Z, −Z, same dtype as ``img`` (a copy).

    Raises
    ------
    UsageError
        Naming the image shape and the shape the layout needs.
    """
    lay = get(layout)
    a = np.asarray(img)
    if lay.separate:
        if a.ndim == 3 and a.shape[0] == 6:
            a = a[..., None]
        if a.ndim != 4 or a.shape[0] != 6 or a.shape[1] != a.shape[2]:
            raise UsageError(f"layout 'faces' needs a (6, N, N, C) stack, got shape {a.shape}")
        return a.copy()
    if a.ndim == 2:
        a = a[..., None]
    n = lay.face_size(a.shape) if a.ndim == 3 else None
    if n is None:
        hw = f"{a.shape[1]}x{a.shape[0]}" if a.ndim >= 2 else str(a.shape)
        raise UsageError(
            f"a {hw} (WxH) image does not fit cube layout {lay.name!r}, which needs "
            f"{lay.cols}N x {lay.rows}N pixels"
        )
    out = np.empty((6, n, n, a.shape[2]), dtype=a.dtype)
    for c in lay.cells:
        out[c.face] = _rot(a[c.row * n : (c.row + 1) * n, c.col * n : (c.col + 1) * n], c.rot180)
    return out


def detect_layout(shape: tuple[int, ...]) -> str | None:
    """The layout an image of shape ``(H, W, ...)`` fits, from its aspect ratio.

    4:3 → ``hcross``, 3:4 → ``vcross``, 6:1 → ``hstrip``, 1:6 → ``vstrip``; ``None`` for
    any other shape (the ``faces`` layout is never detected from one image).
    """
    for name, lay in LAYOUTS.items():
        if lay.face_size(tuple(shape)) is not None:
            return name
    return None


__all__ = [
    "FACE_FILE_NAMES",
    "LAYOUTS",
    "Cell",
    "CubeLayout",
    "detect_layout",
    "faces_to_image",
    "get",
    "image_to_faces",
    "names",
]
