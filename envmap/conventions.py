"""Pixel and orientation conventions of other tools, applied at I/O time only.

Inside envmap every map uses texel centres (docs/conventions.md §1.2) and envmap's directions
(§1.1, §2).  A *convention* describes how another tool's file differs, per projection,
as data (a :class:`Rule`); :meth:`Convention.to_internal` turns a map *as read* from such
a file into envmap's convention and :meth:`Convention.from_internal` does the reverse
before writing.

=========  =====================================================================
preset     meaning (docs/conventions.md §1.3, §2.2.2)
=========  =====================================================================
envmap     envmap itself (identity); cube layout images show each face as seen from the
           centre (``envmap.layouts.CUBE_VIEWS`` ``inside``)
gl         envmap's, with cube layout images holding the OpenGL-table faces literally
openexr    OpenEXR ``LatLongMap`` / ``CubeMap``: sample-border texel positions
           ``i/(W−1)``, ``j/(H−1)``; cube faces stacked top → bottom (+X −X +Y −Y +Z −Z),
           each a non-mirrored view from the centre (±X, ±Z flipped left↔right and ±Y
           top↔bottom relative to envmap faces); files carry the ``envmap`` attribute
oiio       OIIO ``TextureSystem`` y-up: identical, texel centres; a file that says
           ``oiio:sampleborder = 1`` is read with sample-border positions
mitsuba    Mitsuba 3 ``envmap``: lat-long columns at texel centres, rows at ``j/(H−1)``
blender    Blender/Cycles equirectangular: ``img_env(u) = img_B(u + 0.25)``
           (Blender's environment is envmap's rotated by ``R_y(+90°)``)
lh         left-handed cube producers (cmft, CubeMapGen, DirectX) with ``z → −z``;
           cmft lat-long: ``M·d_cmft(u, v) = d_env(u + 0.5, v)``, ``M = diag(1, 1, −1)``
           (a half turn: ``img_env(u) = img_cmft(u + 0.5)``)
=========  =====================================================================

Flips, face reorders and ``u`` shifts by a whole number of columns (a quarter turn of
a lat-long whose width is a multiple of 4, a half turn of one whose width is even) are
exact permutations (no resampling).  Sample-border grids are
resampled: reading interpolates the file grid separably in image space (texel centres
always lie inside the sample-border grid); writing looks the internal map up at the
directions of the file's texels with :func:`envmap.sampling.sample`, so seams and poles
are handled by the projection's wrap rule.  Other ``u`` shifts are direction lookups
too (equivalent to ``convert(..., transform=R_y)``, but keeping any ``W × H``).
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .envmap import EnvMap
from .errors import UsageError
from .projections.cubemap import face_st_to_dir
from .registry import Registry

#: filter used when a conversion needs a direction lookup (see module docstring)
LOOKUP_FILTER = "bilinear"


# -------------------------------------------------------------------------------------
# Pixel grids: where texel i of n lies in [0, 1]
# -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PixelGrid(ABC):
    """Positions of the ``count`` texels of one image axis in texture coordinates."""

    name: str
    description: str

    @abstractmethod
    def positions(self, count: int) -> NDArray[np.float64]:
        """Coordinates ``(count,)`` in ``[0, 1]`` of texels ``0 … count−1``."""

    @abstractmethod
    def index_of(self, c: NDArray[np.float64], count: int) -> NDArray[np.float64]:
        """Continuous texel index of coordinates ``c`` (inverse of :meth:`positions`)."""

    @abstractmethod
    def period(self, count: int) -> int:
        """Number of distinct texels around a periodic axis (lat-long ``u``)."""


@dataclass(frozen=True)
class TexelCentres(PixelGrid):
    def positions(self, count: int) -> NDArray[np.float64]:
        return (np.arange(count, dtype=np.float64) + 0.5) / count

    def index_of(self, c: NDArray[np.float64], count: int) -> NDArray[np.float64]:
        return np.asarray(c, dtype=np.float64) * count - 0.5

    def period(self, count: int) -> int:
        return count


@dataclass(frozen=True)
class SampleBorder(PixelGrid):
    def positions(self, count: int) -> NDArray[np.float64]:
        if count == 1:
            return np.array([0.5])
        return np.arange(count, dtype=np.float64) / (count - 1)

    def index_of(self, c: NDArray[np.float64], count: int) -> NDArray[np.float64]:
        return np.asarray(c, dtype=np.float64) * max(count - 1, 0)

    def period(self, count: int) -> int:
        return max(count - 1, 1)  # first and last texel are the same longitude


GRIDS: Registry[PixelGrid] = Registry("pixel grid")
GRIDS.add("centre", TexelCentres("centre", "texel (i, j) at ((i+0.5)/W, (j+0.5)/H)"), "center")
GRIDS.add(
    "border",
    SampleBorder("border", "texel (i, j) at (i/(W−1), j/(H−1))"),
    "sampleborder",
    "sample_border",
)


def _keys_weights(t: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    """Keys cubic convolution weights (a = −0.5) for taps −1, 0, 1, 2 at offset t."""
    a = -0.5

    def near(x: NDArray) -> NDArray:  # |x| ≤ 1
        return (a + 2) * x**3 - (a + 3) * x**2 + 1

    def far(x: NDArray) -> NDArray:  # 1 < |x| < 2
        return a * x**3 - 5 * a * x**2 + 8 * a * x - 4 * a

    return [far(1 + t), near(t), near(1 - t), far(2 - t)]


def interp_axis(
    a: NDArray, x: NDArray[np.float64], axis: int, period: int | None = None
) -> NDArray[np.float32]:
    """Cubic (Keys) interpolation of ``a`` along ``axis`` at continuous indices ``x``.

    Neighbours are taken modulo ``period`` (lat-long ``u``), or else beyond the ends
    extrapolated linearly (``a[−k] = 2 a[0] − a[k]``), which keeps linear functions
    exact at the edges and odd ones across a lat-long pole.  Accumulates in float64,
    returns float32 with ``a.shape[axis]`` replaced by ``len(x)``.
    """
    n = a.shape[axis]
    x = np.asarray(x, dtype=np.float64)
    i0 = np.floor(x).astype(np.int64)
    t = x - i0
    shape = [1] * a.ndim
    shape[axis] = x.size
    out = np.zeros(a.shape[:axis] + (x.size,) + a.shape[axis + 1 :], dtype=np.float64)
    a64 = np.asarray(a, dtype=np.float64)
    for k, w in zip((-1, 0, 1, 2), _keys_weights(t), strict=True):
        idx = i0 + k
        if period:
            tap = np.take(a64, np.mod(idx, period), axis=axis)
        else:
            lo, hi = idx < 0, idx > n - 1
            edge = np.where(lo, 0, n - 1)
            mirror = np.clip(np.where(lo, -idx, 2 * (n - 1) - idx), 0, n - 1)
            inside = np.take(a64, np.clip(idx, 0, n - 1), axis=axis)
            ghost = 2 * np.take(a64, edge, axis=axis) - np.take(a64, mirror, axis=axis)
            tap = np.where((lo | hi).reshape(shape), ghost, inside)
        out += tap * w.reshape(shape)
    return out.astype(np.float32)


# -------------------------------------------------------------------------------------
# Rules: what a convention does to one projection
# -------------------------------------------------------------------------------------
class Rule(ABC):
    """How one projection's pixels differ in a convention (frozen data subclasses)."""

    @abstractmethod
    def exact(self, shape: tuple[int, ...]) -> bool:
        """Whether converting a map of this image shape is an exact pixel permutation."""

    @abstractmethod
    def to_internal(self, em: EnvMap) -> NDArray:
        """Pixels in envmap's convention from pixels as stored in the file."""

    @abstractmethod
    def from_internal(self, em: EnvMap) -> NDArray:
        """Pixels as the file stores them from an internal map."""

    def with_sample_border(self) -> Rule:
        """The same rule with sample-border texel positions (``oiio:sampleborder=1``)."""
        return self

    def attributes(self) -> dict[str, Any]:
        """File attributes this convention writes (OIIO names)."""
        return {}

    #: cube layout files of this convention use (None: any; hstrip by default)
    layout: str | None = None


@dataclass(frozen=True)
class Identity(Rule):
    """Pixels are stored exactly as envmap stores them."""

    def exact(self, shape: tuple[int, ...]) -> bool:
        return True

    def to_internal(self, em: EnvMap) -> NDArray:
        return em.pixels

    def from_internal(self, em: EnvMap) -> NDArray:
        return em.pixels


def _lookup(em: EnvMap, dirs: NDArray[np.float64]) -> NDArray[np.float32]:
    from .sampling import sample  # leaf dependency, loaded when a lookup is needed

    return sample(em, dirs, filter=LOOKUP_FILTER)


@dataclass(frozen=True)
class LatLongRule(Rule):
    """Lat-long: per-axis pixel grid and a ``u`` shift ``img_env(u) = img_file(u + s)``.

    ``file_attributes`` are extra attributes written to files (``(name, value)`` pairs).
    """

    u_grid: str = "centre"
    v_grid: str = "centre"
    u_shift: float = 0.0
    file_attributes: tuple[tuple[str, Any], ...] = ()

    def _grids(self) -> tuple[PixelGrid, PixelGrid]:
        return GRIDS.get(self.u_grid), GRIDS.get(self.v_grid)

    def _centred(self) -> bool:
        return all(isinstance(g, TexelCentres) for g in self._grids())

    def _roll(self, w: int) -> int | None:
        """Columns of an exact shift for width ``w`` (None if not a whole number)."""
        k = self.u_shift * w
        return int(round(k)) if abs(k - round(k)) < 1e-9 else None

    def exact(self, shape: tuple[int, ...]) -> bool:
        return self._centred() and self._roll(int(shape[-1])) is not None

    def with_sample_border(self) -> Rule:
        return dataclasses.replace(self, u_grid="border", v_grid="border")

    def attributes(self) -> dict[str, Any]:
        return dict(self.file_attributes)

    def to_internal(self, em: EnvMap) -> NDArray:
        px = em.pixels
        h, w = em.shape
        gu, gv = self._grids()
        centre = GRIDS.get("centre")
        if not isinstance(gv, TexelCentres):  # file rows → texel-centre rows (clamped)
            px = interp_axis(px, gv.index_of(centre.positions(h), h), axis=0)
        if not isinstance(gu, TexelCentres):  # file columns → texel centres (periodic)
            px = interp_axis(px, gu.index_of(centre.positions(w), w), 1, gu.period(w))
        if self.u_shift == 0.0:
            return px
        k = self._roll(w)
        if k is not None:  # img_env[:, i] = img_file[:, i + k]
            return np.roll(px, -k, axis=1)
        uv = em.projection.texel_uv(em.shape).copy()
        uv[..., 0] += self.u_shift
        dirs, _ = em.projection.uv_to_dir(uv)
        return _lookup(EnvMap(px, em.projection), dirs)

    def from_internal(self, em: EnvMap) -> NDArray:
        h, w = em.shape
        k = self._roll(w)
        if self._centred() and k is not None:  # img_file[:, i] = img_env[:, i − k]
            return np.roll(em.pixels, k, axis=1) if k else em.pixels
        gu, gv = self._grids()
        uu, vv = np.meshgrid(gu.positions(w) - self.u_shift, gv.positions(h))
        dirs, _ = em.projection.uv_to_dir(np.stack([uu, vv], axis=-1))
        return _lookup(em, dirs)


#: envmap faces from file faces: (file face, flip left↔right, flip top↔bottom) per face
FaceTable = tuple[tuple[int, bool, bool], ...]
IDENTITY_FACES: FaceTable = tuple((f, False, False) for f in range(6))


def _flip(face: NDArray, lr: bool, tb: bool) -> NDArray:
    if lr:
        face = face[:, ::-1]
    if tb:
        face = face[::-1]
    return face


@dataclass(frozen=True)
class CubeRule(Rule):
    """Cube map: which file face (and flips) gives each envmap face, and the grid.

    ``faces[f] = (g, lr, tb)``: envmap face ``f`` is file face ``g`` flipped
    left↔right if ``lr`` and top↔bottom if ``tb``.  ``layout``: the one layout files of
    this convention use (``None``: any).
    """

    faces: FaceTable = IDENTITY_FACES
    grid: str = "centre"
    layout: str | None = None
    file_attributes: tuple[tuple[str, Any], ...] = ()

    def exact(self, shape: tuple[int, ...]) -> bool:
        return isinstance(GRIDS.get(self.grid), TexelCentres)

    def with_sample_border(self) -> Rule:
        return dataclasses.replace(self, grid="border")

    def attributes(self) -> dict[str, Any]:
        return dict(self.file_attributes)

    def to_internal(self, em: EnvMap) -> NDArray:
        src = em.pixels
        out = np.stack([_flip(src[g], lr, tb) for g, lr, tb in self.faces])
        grid = GRIDS.get(self.grid)
        if isinstance(grid, TexelCentres):
            return out
        n = em.shape[1]
        x = grid.index_of(GRIDS.get("centre").positions(n), n)
        return interp_axis(interp_axis(out, x, axis=1), x, axis=2)  # per face, clamped

    def from_internal(self, em: EnvMap) -> NDArray:
        n = em.shape[1]
        grid = GRIDS.get(self.grid)
        if isinstance(grid, TexelCentres):
            faces = em.pixels
        else:  # look the map up at the directions of the file's texels
            p = grid.positions(n)
            s, t = np.meshgrid(p, p)
            f = np.broadcast_to(np.arange(6)[:, None, None], (6, n, n))
            dirs = face_st_to_dir(f, np.broadcast_to(s, (6, n, n)), np.broadcast_to(t, (6, n, n)))
            faces = _lookup(em, dirs)
        out = np.empty_like(faces)
        for f, (g, lr, tb) in enumerate(self.faces):
            out[g] = _flip(faces[f], lr, tb)  # flips are their own inverse
        return out


# -------------------------------------------------------------------------------------
# Conventions
# -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Convention:
    """A named set of per-projection rules (``'*'``: every other projection).

    Attributes
    ----------
    name, description : str
    rules : tuple of (projection name, Rule)
    honours_sampleborder : bool
        Whether :meth:`for_file` switches to sample-border grids for a file that says
        ``oiio:sampleborder = 1`` (the ``oiio`` preset).
    cube_view : str
        :data:`envmap.layouts.CUBE_VIEWS` of its cube layout images: ``inside`` for
        envmap (the view from the centre), ``gl`` where the rules' face tables already
        give the file's faces (openexr, lh) and for the literal ``gl`` preset.
    """

    name: str
    description: str
    rules: tuple[tuple[str, Rule], ...]
    honours_sampleborder: bool = False
    cube_view: str = "gl"

    def rule(self, projection: str) -> Rule:
        """The rule for a projection name.

        Raises
        ------
        UsageError
            If the convention says nothing about that projection.
        """
        table = dict(self.rules)
        if projection in table:
            return table[projection]
        if "*" in table:
            return table["*"]
        valid = ", ".join(k for k in table)
        raise UsageError(
            f"convention {self.name!r} is defined for {valid} only, not for {projection}"
        )

    def applies_to(self, projection: str) -> bool:
        return projection in dict(self.rules) or "*" in dict(self.rules)

    def exact(self, projection: str, shape: tuple[int, ...]) -> bool:
        """Whether converting a ``projection`` map of image ``shape`` (without channels)
        is an exact pixel permutation (no resampling)."""
        return self.rule(projection).exact(tuple(shape))

    def cube_layout(self) -> str | None:
        """The cube layout files of this convention must use (``None``: any)."""
        return self.rule("cubemap").layout if self.applies_to("cubemap") else None

    def attributes(self, projection: str) -> dict[str, Any]:
        """File attributes (OIIO names) written with a map of ``projection``."""
        return self.rule(projection).attributes()

    def for_file(self, attrs: Mapping[str, Any]) -> Convention:
        """This convention specialised to a file's attributes (``oiio:sampleborder``)."""
        if self.honours_sampleborder and _as_int(attrs.get("oiio:sampleborder")) == 1:
            rules = tuple((k, r.with_sample_border()) for k, r in self.rules)
            return dataclasses.replace(self, rules=rules, honours_sampleborder=False)
        return self

    def to_internal(self, em: EnvMap) -> EnvMap:
        """An internal (texel-centre, envmap-oriented) map from ``em`` as read.

        ``em`` holds the file's pixels unchanged (a cube map: the faces as cut from the
        file by its layout, in the file's face order and orientation).
        """
        px = self.rule(em.projection.name).to_internal(em)
        return EnvMap(px, em.projection, {**em.meta, "convention": self.name})

    def from_internal(self, em: EnvMap) -> EnvMap:
        """``em`` with its pixels as a file in this convention stores them."""
        px = self.rule(em.projection.name).from_internal(em)
        return EnvMap(px, em.projection, {**em.meta, "convention": self.name})


def _as_int(v: Any) -> int | None:
    try:
        return int(v)
    except (TypeError, ValueError):
        return None


_LATLONG_ENV = ("textureformat", "LatLong Environment")
_CUBE_ENV = ("textureformat", "CubeFace Environment")
_SAMPLEBORDER = ("oiio:sampleborder", 1)

#: OpenEXR cube faces relative to envmap's (docs/conventions.md §2.2.2)
OPENEXR_FACES: FaceTable = (
    (0, True, False),
    (1, True, False),
    (2, False, True),
    (3, False, True),
    (4, True, False),
    (5, True, False),
)
#: left-handed producers with z → −z (docs/conventions.md §2.2.2): ±Z swap
LH_FACES: FaceTable = (
    (0, True, False),
    (1, True, False),
    (2, False, True),
    (3, False, True),
    (5, True, False),
    (4, True, False),
)

CONVENTIONS: Registry[Convention] = Registry("convention")
CONVENTIONS.add(
    "envmap",
    Convention(
        "envmap",
        "envmap's own convention (texel centres, docs/conventions.md §1–2); cube layout "
        "images show the faces as seen from the centre",
        (("*", Identity()),),
        cube_view="inside",
    ),
    "default",
    "internal",
)
CONVENTIONS.add(
    "gl",
    Convention(
        "gl",
        "envmap's, but cube layout images hold the faces as the OpenGL table stores them "
        "(mirrored from the centre: envmap's crosses and strips before issue 16, cmgen "
        "--no-mirror, cmgen's --extract face files)",
        (("*", Identity()),),
        cube_view="gl",
    ),
    "opengl",
    "literal",
)
CONVENTIONS.add(
    "openexr",
    Convention(
        "openexr",
        "OpenEXR LatLongMap/CubeMap: sample-border texels; cube faces stacked top→bottom, "
        "non-mirrored; writes the envmap attribute",
        (
            ("latlong", LatLongRule("border", "border", 0.0, (_LATLONG_ENV, _SAMPLEBORDER))),
            ("cubemap", CubeRule(OPENEXR_FACES, "border", "vstrip", (_CUBE_ENV, _SAMPLEBORDER))),
        ),
    ),
    "exr",
)
CONVENTIONS.add(
    "oiio",
    Convention(
        "oiio",
        "OpenImageIO texture system, y-up: texel centres (oiio:sampleborder=1 honoured)",
        (("latlong", LatLongRule()), ("cubemap", CubeRule()), ("*", Identity())),
        honours_sampleborder=True,
    ),
    "openimageio",
)
CONVENTIONS.add(
    "mitsuba",
    Convention(
        "mitsuba",
        "Mitsuba 3 envmap: lat-long columns at texel centres, rows at j/(H−1)",
        (("latlong", LatLongRule("centre", "border")),),
    ),
    "mitsuba3",
)
CONVENTIONS.add(
    "blender",
    Convention(
        "blender",
        "Blender/Cycles equirectangular: img_env(u) = img_blender(u + 0.25)",
        (("latlong", LatLongRule(u_shift=0.25)), ("mirror_ball", Identity())),
    ),
    "cycles",
)
CONVENTIONS.add(
    "lh",
    Convention(
        "lh",
        "left-handed producers (cmft, CubeMapGen, DirectX) with z → −z: cube faces "
        "flipped, ±Z swapped; cmft lat-long a half turn, img_env(u) = img_cmft(u + 0.5)",
        (("latlong", LatLongRule(u_shift=0.5)), ("cubemap", CubeRule(LH_FACES))),
    ),
    "left_handed",
    "cmft",
    "dx",
    "cubemapgen",
)


def get(name: str | Convention) -> Convention:
    """The convention registered as ``name`` (a :class:`Convention` passes through)."""
    if isinstance(name, Convention):
        return name
    return CONVENTIONS.get(name)


def names() -> list[str]:
    """Canonical convention names, in registry order."""
    return CONVENTIONS.names()


def detect(attrs: Mapping[str, Any]) -> str:
    """The convention a file's attributes imply when it carries no envmap metadata.

    A file with OpenEXR's ``envmap`` attribute is OpenEXR's: OIIO reports that attribute
    as ``textureformat`` ``"LatLong Environment"`` / ``"CubeFace Environment"`` together
    with ``oiio:sampleborder = 1`` (an OIIO texture of another format, e.g. a ``maketx``
    TIFF, has the ``textureformat`` without the sample border and uses texel centres).
    A file that only says ``oiio:sampleborder = 1`` is OIIO's with sample-border texels;
    anything else is envmap's.
    """
    border = _as_int(attrs.get("oiio:sampleborder")) == 1
    if border and str(attrs.get("textureformat", "")) in (_LATLONG_ENV[1], _CUBE_ENV[1]):
        return "openexr"
    if border:
        return "oiio"
    return "envmap"


__all__ = [
    "GRIDS",
    "CONVENTIONS",
    "Convention",
    "CubeRule",
    "Identity",
    "LatLongRule",
    "PixelGrid",
    "Rule",
    "detect",
    "get",
    "interp_axis",
    "names",
]
