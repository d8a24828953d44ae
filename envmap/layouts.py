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

Unused cells are 0.  A layout image shows the faces in a **view**
(:data:`CUBE_VIEWS`, docs/conventions.md §2.2.1): by default ``inside``, each face as
seen from the centre (not mirrored, the lat-long's orientation: the cross's middle face
is +Z with −X to its right), which is what HDRShop, cmft, CubeMapGen, Unity and three.js
exchange and what Filament's ``cmgen`` reads by default; ``gl`` places the faces exactly
as the cube map stores them (the OpenGL table, mirrored from the centre; ``cmgen
--no-mirror``).  In a slot table above, "+X" etc. name the slots; in the ``inside`` view
slot +X holds envmap's −X face and slot −X its +X face, every face flipped left↔right
(a left-handed tool's labels, ``x → −x``).  Layouts are only used at I/O time; inside
envmap a cube map is always ``(6, N, N, C)`` in the OpenGL table.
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


@dataclass(frozen=True)
class CubeView:
    """How a layout shows the faces: slot ``g`` holds envmap face ``source[g]``,
    flipped left↔right if ``flip``.  Each view is its own inverse (``source`` an
    involution), so the same table cuts the faces out again."""

    name: str
    description: str
    source: tuple[int, ...]
    flip: bool

    def apply(self, faces: NDArray) -> NDArray:
        """``(6, N, N, C)`` faces → the slot stack (or back: the view is an involution)."""
        out = faces[list(self.source)]
        return out[:, :, ::-1] if self.flip else out


#: the views of cube layout images (docs/conventions.md §2.2.1)
CUBE_VIEWS: Registry[CubeView] = Registry("cube view")
CUBE_VIEWS.add(
    "inside",
    CubeView(
        "inside",
        "each face as seen from the centre (HDRShop, cmft, cmgen's default, Unity, three.js)",
        (1, 0, 2, 3, 4, 5),
        True,
    ),
    "centre",
    "unmirrored",
)
CUBE_VIEWS.add(
    "gl",
    CubeView(
        "gl",
        "the faces as the OpenGL table stores them (mirrored from the centre; cmgen --no-mirror)",
        (0, 1, 2, 3, 4, 5),
        False,
    ),
    "opengl",
    "literal",
)


def faces_to_image(faces: ArrayLike, layout: str | CubeLayout, view: str = "inside") -> NDArray:
    """Assemble six cube faces into one image.

    Parameters
    ----------
    faces : array_like, shape (6, N, N, C)
        Faces +X, −X, +Y, −Y, +Z, −Z (any dtype; kept).
    layout : str or CubeLayout
        A registered layout name (see :func:`names`).
    view : str
        :data:`CUBE_VIEWS`: ``inside`` (default, the view from the centre) or ``gl``
        (the faces as stored).

    Returns
    -------
    ndarray, shape (rows·N, cols·N, C)
        The layout image, unused cells 0.  For ``faces`` the ``(6, N, N, C)`` stack of
        the six images (a copy).

    Raises
    ------
    UsageError
        If ``faces`` is not ``(6, N, N, C)``.
    """
    lay = get(layout)
    f = np.asarray(faces)
    if f.ndim != 4 or f.shape[0] != 6 or f.shape[1] != f.shape[2] or f.shape[1] < 1:
        raise UsageError(f"cube faces must have shape (6, N, N, C), got {f.shape}")
    f = CUBE_VIEWS.get(view).apply(f)
    if lay.separate:
        return f.copy()
    n = f.shape[1]
    out = np.zeros((lay.rows * n, lay.cols * n, f.shape[3]), dtype=f.dtype)
    for c in lay.cells:
        out[c.row * n : (c.row + 1) * n, c.col * n : (c.col + 1) * n] = _rot(f[c.face], c.rot180)
    return out


def image_to_faces(img: ArrayLike, layout: str | CubeLayout, view: str = "inside") -> NDArray:
    """Cut the six cube faces out of a layout image (inverse of :func:`faces_to_image`).

    Parameters
    ----------
    img : array_like, shape (H, W, C) or (H, W)
        The layout image (``faces``: the ``(6, N, N, C)`` stack).
    layout : str or CubeLayout
    view : str
        :data:`CUBE_VIEWS` the image shows its faces in (default ``inside``).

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
        return np.ascontiguousarray(CUBE_VIEWS.get(view).apply(a))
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
    return np.ascontiguousarray(CUBE_VIEWS.get(view).apply(out))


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
