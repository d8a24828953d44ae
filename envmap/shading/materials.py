"""Materials of the course model (docs/conventions.md §5.1) and their energy-normalised variant.

Per RGB channel, with unit ``N`` (normal), ``L`` (to the light), ``E`` (to the eye):

* ambient ``C_A C_D k_A``; diffuse ``C_L C_D k_D max(N·L, 0)``;
* specular ``C_L C_S k_S · S · lobe``, ``lobe = max(R·E, 0)^h`` (Phong,
  ``R = 2(L·N)N − L``) or ``max(N·H, 0)^h`` (Blinn–Phong, ``H = normalize(L + E)``);
  zero when ``N·L ≤ 0``.

``S = 1`` for the course's literal form.  The energy-normalised variant
(``normalized = true``) uses the factor that makes a constant environment seen at normal
incidence reflect exactly ``k_S C_S`` (the same factors as
:func:`probes_synth.reference_shading`): ``S = (h + 1)/2`` for Phong (§5.3, envmap's IBL
default) and ``S = (h + 2) / (8 (1 − 2^{−(h+2)/2}))`` for Blinn–Phong.

Image-based specular (§5.3) reads the prefiltered map ``P_n`` at the reflected eye vector
with the Phong exponent ``n(h) = h`` (Phong) or ``h/4`` (Blinn–Phong, §3.3), scaled by
``1`` (normalised) or ``1/S`` (literal).  The specular models are in :data:`SPECULAR_MODELS`,
named materials in :data:`MATERIALS` (scene files pick one with ``kind``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import UsageError
from ..registry import Registry

F64 = NDArray[np.float64]
Vec3 = tuple[float, float, float]


def _rowdot(a: F64, b: F64) -> F64:
    """Row-wise dot products ``(...,)`` of ``(..., 3)`` arrays (einsum: ~3× faster than
    ``sum(a * b, axis=-1)``, no temporary)."""
    return np.einsum("...i,...i->...", a, b)


@dataclass(frozen=True)
class SpecularModel:
    """A specular lobe: ``cosine(N, L, E)`` (the base of ``^h``, ≥ 0), the
    normalisation ``scale(h)`` and the equivalent Phong exponent ``phong_n(h)``."""

    name: str
    cosine: Callable[[F64, F64, F64], F64]
    scale: Callable[[F64], F64]
    phong_n: Callable[[F64], F64]


def _phong_cos(n: F64, lt: F64, e: F64) -> F64:
    r = 2.0 * _rowdot(lt, n)[..., None] * n - lt
    return np.maximum(_rowdot(r, e), 0.0)


def _blinn_cos(n: F64, lt: F64, e: F64) -> F64:
    hv = lt + e
    with np.errstate(invalid="ignore", divide="ignore"):
        hv = hv / np.linalg.norm(hv, axis=-1, keepdims=True)
    return np.maximum(np.nan_to_num(_rowdot(n, hv)), 0.0)


def blinn_scale(h: F64) -> F64:
    """``(h + 2) / (8 (1 − 2^{−(h+2)/2}))``: 1 over the Blinn lobe's hemisphere integral
    ``(1/π) ∫ (N·H)^h dω`` at ``E = N``."""
    h = np.asarray(h, dtype=np.float64)
    return (h + 2.0) / (8.0 * (1.0 - 2.0 ** (-(h + 2.0) / 2.0)))


#: specular models (§5.1): ``phong`` and ``blinn_phong``
SPECULAR_MODELS: Registry[SpecularModel] = Registry("specular model")
SPECULAR_MODELS.add(
    "phong",
    SpecularModel("phong", _phong_cos, lambda h: (np.asarray(h, float) + 1.0) / 2.0, lambda h: h),
)
SPECULAR_MODELS.add(
    "blinn_phong",
    SpecularModel("blinn_phong", _blinn_cos, blinn_scale, lambda h: np.asarray(h, float) / 4.0),
    "blinn",
)


@dataclass(frozen=True)
class Material:
    """Course material.

    Attributes
    ----------
    model : str
        Specular model (:data:`SPECULAR_MODELS`): ``phong`` or ``blinn_phong``.
    C_D, C_S : (3,) float
        Diffuse and specular colours (linear RGB).
    k_A, k_D, k_S : float
        Ambient, diffuse and specular coefficients in [0, 1].
    exponent : float
        Material (shininess) exponent ``h ≥ 1``; the prefiltered lobe's own Phong
        exponent is ``n(h)`` (:meth:`ibl_exponent`).
    normalized : bool
        Energy-normalised specular (module doc); False = the course's literal form.
    texture : texture, optional
        Replaces ``C_D`` (:mod:`envmap.shading.textures`).
    bump : HeightMap, optional
        Perturbs the normal (Blinn 1978).
    """

    model: str = "phong"
    C_D: Vec3 = (0.8, 0.8, 0.8)
    C_S: Vec3 = (1.0, 1.0, 1.0)
    k_A: float = 0.0
    k_D: float = 0.7
    k_S: float = 0.3
    exponent: float = 32.0
    normalized: bool = False
    texture: Any = None
    bump: Any = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "model", SPECULAR_MODELS.canonical(self.model))
        for k in ("k_A", "k_D", "k_S"):
            v = float(getattr(self, k))
            if not 0.0 <= v <= 1.0:
                raise UsageError(f"{k} must be in [0, 1], got {getattr(self, k)}")
            object.__setattr__(self, k, v)
        if not float(self.exponent) >= 1.0:
            raise UsageError(f"exponent must be ≥ 1, got {self.exponent}")
        for k in ("C_D", "C_S"):
            c = np.asarray(getattr(self, k), dtype=np.float64)
            if c.shape != (3,) or not np.all(np.isfinite(c)) or np.any(c < 0):
                raise UsageError(f"{k} must be 3 finite numbers ≥ 0, got {getattr(self, k)!r}")
            object.__setattr__(self, k, tuple(float(x) for x in c))

    @property
    def specular_model(self) -> SpecularModel:
        return SPECULAR_MODELS.get(self.model)

    def specular_scale(self) -> float:
        """``S`` of the module doc (1 for the literal course form)."""
        return float(self.specular_model.scale(self.exponent)) if self.normalized else 1.0

    def ibl_specular_factor(self) -> float:
        """Factor on ``k_S C_S P_{n(h)}(R_E)`` for image-based specular: 1 (normalised)
        or ``1/S`` (literal course sum, §5.3)."""
        return 1.0 if self.normalized else 1.0 / float(self.specular_model.scale(self.exponent))

    def ibl_exponent(self) -> float:
        """Phong exponent ``n(h)`` of the prefiltered lobe: ``h`` or ``h/4`` (§3.3)."""
        return float(self.specular_model.phong_n(self.exponent))


#: material presets; a scene file's ``kind`` picks one and its keys override fields
MATERIALS: Registry[Callable[..., Material]] = Registry("material kind")
MATERIALS.add("phong", lambda **kw: Material(**{"model": "phong", **kw}))
MATERIALS.add("blinn_phong", lambda **kw: Material(**{"model": "blinn_phong", **kw}), "blinn")
MATERIALS.add(
    "phong_normalized",
    lambda **kw: Material(**{"model": "phong", "normalized": True, **kw}),
    "phong_normalised",
)
MATERIALS.add(
    "blinn_phong_normalized",
    lambda **kw: Material(**{"model": "blinn_phong", "normalized": True, **kw}),
    "blinn_phong_normalised",
)
MATERIALS.add(
    "lambert",
    lambda **kw: Material(**{"model": "phong", "k_D": 1.0, "k_S": 0.0, **kw}),
    "diffuse",
)


def course_terms(
    n: F64, lt: F64, e: F64, c_l: F64, mat: MaterialArrays, cos_a: F64 | None = None
) -> tuple[F64, F64]:
    """Diffuse and specular course terms ``(m, 3)`` each for one light sample per point.

    ``n, lt, e (m, 3)`` unit; ``c_l (m, 3)`` the light colour at the point (after falloff
    and shadowing); ``cos_a (m,)`` = N·L when the caller has it.  ``I_D = I_S = 0``
    where ``N·L ≤ 0``.
    """
    if cos_a is None:
        cos_a = _rowdot(n, lt)
    lit = cos_a > 0
    # max(N·L, 0) is already 0 where unlit: a product, no select
    diff = c_l * mat.kd_cd * np.maximum(cos_a, 0.0)[:, None]
    spec = np.zeros_like(diff)
    glossy = lit & mat.glossy  # the specular term only where it can be
    for name, sel in mat.by_model(glossy):
        base = SPECULAR_MODELS.get(name).cosine(n[sel], lt[sel], e[sel])
        hs = mat.h[sel]
        with np.errstate(under="ignore", divide="ignore"):
            # base ** h with one exponent per point; exp(h ln b) is the same and faster
            lobe = np.exp(hs * np.log(base)) if hs.size else base
        spec[sel] = c_l[sel] * mat.ks_cs[sel] * (mat.spec_scale[sel] * lobe)[:, None]
    return diff, spec


@dataclass(frozen=True)
class MaterialArrays:
    """Per-point material values ``(m, …)`` gathered from the hit objects' materials
    (textures applied): ``kd_cd``, ``ks_cs``, ``ka_cd`` ``(m, 3)``; ``h``,
    ``spec_scale``, ``ibl_factor``, ``ibl_n`` ``(m,)``; ``model`` ``(m,)`` int index
    into ``models``; ``glossy (m,)``: any ``ks_cs > 0``."""

    kd_cd: F64
    ks_cs: F64
    ka_cd: F64
    h: F64
    spec_scale: F64
    ibl_factor: F64
    ibl_n: F64
    model: NDArray[np.int64]
    models: tuple[str, ...]
    glossy: NDArray[np.bool_]  # any(ks_cs > 0) per point

    def by_model(self, where: NDArray[np.bool_] | None = None) -> list[tuple[str, NDArray]]:
        """``(model name, indices)`` of the points (among ``where``) of each model."""
        out = []
        for i, name in enumerate(self.models):
            sel = self.model == i
            if where is not None:
                sel &= where
            if np.any(sel):
                out.append((name, np.flatnonzero(sel)))
        return out

    def subset(self, sel: NDArray) -> MaterialArrays:
        return MaterialArrays(
            self.kd_cd[sel], self.ks_cs[sel], self.ka_cd[sel], self.h[sel],
            self.spec_scale[sel], self.ibl_factor[sel], self.ibl_n[sel], self.model[sel],
            self.models, self.glossy[sel],
        )  # fmt: skip


def gather(mats: list[Material], index: NDArray[np.int64], c_d: F64) -> MaterialArrays:
    """:class:`MaterialArrays` for points whose material is ``mats[index]`` and whose
    diffuse colour (after texturing) is ``c_d (m, 3)``."""
    models = tuple(SPECULAR_MODELS.names())
    tab = np.array(
        [
            (*m.C_S, m.k_A, m.k_D, m.k_S, m.exponent, m.specular_scale(), m.ibl_specular_factor(),
             m.ibl_exponent(), models.index(m.model))
            for m in mats
        ],
        dtype=np.float64,
    ).reshape(len(mats), 11)  # fmt: skip
    t = tab[index]
    return MaterialArrays(
        kd_cd=t[:, 4:5] * c_d,
        ks_cs=t[:, 5:6] * t[:, 0:3],
        ka_cd=t[:, 3:4] * c_d,
        h=t[:, 6],
        spec_scale=t[:, 7],
        ibl_factor=t[:, 8],
        ibl_n=t[:, 9],
        model=t[:, 10].astype(np.int64),
        models=models,
        glossy=((tab[:, 5] * np.max(tab[:, 0:3], axis=1)) > 0)[index],  # k_S·max C_S > 0
    )
