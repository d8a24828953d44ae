"""Image-based lighting (docs/conventions.md §5.3): diffuse from SH or an irradiance map,
specular from a prefiltered :class:`~envmap.prefilter.MipChain`, and an extracted sun
added back as a directional light.

* Diffuse: ``I_D^IBL = k_D C_D Ē(N)``, ``Ē = E/π`` — :func:`envmap.prefilter.sh_to_diffuse`
  of the SH coefficients, or a lookup in an irradiance map that stores Ē (§4.2).
* Specular: ``I_S^IBL = f · k_S C_S P_{n(h)}(R_E)`` with ``R_E = 2(N·E)N − E``, the
  Phong exponent ``n(h)`` of the material (``h`` or ``h/4``) and ``f = 1`` (normalised,
  the envmap default) or ``1/S`` (the course's literal sum, :mod:`materials`).  The
  chain is read at the fractional level of the material exponent whose lobe exponent
  is ``n``: for a chain built with lobe ``conv(h) = a·h + b`` that is ``(n − b)/a``, so a
  ``phong`` chain serves Blinn–Phong materials too (read at ``h/4``).
* Sun: :func:`envmap.prefilter.extract_sun` splits a compact bright source from the map;
  the SH and the chain are then made from the residual and the sun returns as a
  :class:`~envmap.lights.DirectionalLight` with ``C_L = E⊥/π``.  Counted once: when the
  chain carries the sun (:attr:`MipChain.suns <envmap.prefilter.MipChain>`, what
  :func:`prepare_environment` builds) its specular is the chain's exact lobe integral
  over the sun's cap and the light adds only the (shadowed) diffuse term
  (:attr:`Environment.sun_in_chain`); with a chain without suns the light adds the
  course's diffuse and specular terms, shadowed, as a point source.  The chain's sun
  highlight is shadowed with the light's own shadow ray (``render``), the rest of the
  IBL specular is not.

Directions are world-frame; lookups rotate them into the map's frame with
``meta['world_from_probe']`` (SH coefficients are already world-frame).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..envmap import EnvMap
from ..errors import UsageError
from ..lights import DirectionalLight
from .materials import SPECULAR_MODELS
from .specular_integrals import SPECULAR_INTEGRALS, equivalent_face, face_for

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class Environment:
    """A distant environment prepared for shading.

    Attributes
    ----------
    radiance : EnvMap or None
        The map itself (background; ``None``: black background).
    sh : SH or None
        Diffuse lighting (SH of the radiance, or of its residual when a sun is split).
    irradiance : EnvMap or None
        Alternative diffuse lighting: a map storing Ē (used when ``sh`` is None).
    chain : MipChain or None
        Specular lighting (prefiltered radiance).
    sun : DirectionalLight or None
        The extracted sun as a local light (``C_L = E⊥/π``).
    scale : float
        Multiplies every environment term and the background.
    residual : EnvMap or None
        The radiance less the chain's suns (what the chain was filtered from), read by
        the exact integrals of :data:`SPECULAR_INTEGRALS`; ``None``: ``radiance``.
    specular_integral : str
        :data:`SPECULAR_INTEGRALS` key: ``chain`` (default) reads the chain alone —
        §5.3's ``P_{n(h)}(R_E)``, full-sphere lobes, Blinn–Phong as Phong at ``h/4``,
        what engines do; ``exact`` stops every lobe at the surface's horizon and
        integrates the Blinn–Phong lobe exactly (view dependent): the reflectance
        integral of :func:`probes_synth.reference_shading`.
    """

    radiance: EnvMap | None = None
    sh: Any = None
    irradiance: EnvMap | None = None
    chain: Any = None
    sun: DirectionalLight | None = None
    scale: float = 1.0
    residual: EnvMap | None = None
    specular_integral: str = "chain"

    def _to_map(self, em: EnvMap, dirs: F64) -> F64:
        from ..geometry import rotation_is_identity

        if rotation_is_identity(em.world_from_probe):
            return dirs
        return dirs @ em.world_from_probe  # R⁻¹ d for rows (R orthonormal)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_quadratic", None if self.sh is None else _quadratic(self.sh))
        object.__setattr__(self, "specular_integral",
                           SPECULAR_INTEGRALS.canonical(self.specular_integral))  # fmt: skip
        object.__setattr__(self, "_copies", {})  # face size → coarse copy of the residual

    def diffuse(self, normals: F64) -> F64 | None:
        """``Ē(N) (m, 3)`` or None when the environment has no diffuse part."""
        if self._quadratic is not None:
            a, b, c = self._quadratic  # Ē = Nᵀ A N + b·N + c per channel
            n = np.asarray(normals, dtype=np.float64)
            out = n @ b + c
            for j in range(3):
                out += n[:, j : j + 1] * (n @ a[j])
            return self.scale * out[:, :3]
        if self.sh is not None:
            from ..prefilter import sh_to_diffuse

            return self.scale * sh_to_diffuse(self.sh, normals)[:, :3]
        if self.irradiance is not None:
            from ..sampling import sample

            em = self.irradiance
            return self.scale * sample(em, self._to_map(em, normals)).astype(float)[:, :3]
        return None

    def specular(
        self,
        dirs: F64,
        lobe_exponent: F64,
        normals: F64 | None = None,
        sun_visible: F64 | None = None,
    ) -> F64 | None:
        """``P_n(R_E) (m, 3)`` at reflected directions ``dirs = R_E (m, 3)`` for the
        lobes' own Phong exponents ``n = lobe_exponent (m,)``, or None without a chain.
        With the surface ``normals (m, 3)`` a chain's sun adds nothing where it is below
        the horizon (:meth:`MipChain.sun_term <envmap.prefilter.MipChain.sun_term>`), and
        ``sun_visible (m,)`` (0 … 1, the shadow test) scales its term."""
        if self.chain is None:
            return None
        h = chain_exponent_for(self.chain, lobe_exponent)
        lv0 = self.chain.levels[0]
        d = self._to_map(lv0, dirs)
        if normals is None or not self.sun_in_chain:
            return self.scale * self.chain.lookup(d, h).astype(np.float64)[:, :3]
        out = self.chain.lookup(d, h, suns=False).astype(np.float64)
        nrm = self._to_map(lv0, np.asarray(normals, dtype=np.float64))
        st = self.chain.sun_term(d, np.broadcast_to(h, d.shape[:-1]), normals=nrm)
        if sun_visible is not None:
            st *= np.asarray(sun_visible, dtype=np.float64)[:, None]
        out += st
        return self.scale * out[:, :3]

    def model_specular(
        self,
        model: str,
        normals: F64,
        views: F64,
        exponent: F64,
        sun_visible: F64 | None = None,
    ) -> F64 | None:
        """The IBL specular ``(m, 3)`` of the course ``model`` (``phong`` or
        ``blinn_phong``) at unit ``normals`` and ``views`` (toward the eye) ``(m, 3)``
        for material exponents ``h = exponent (m,)``, by :attr:`specular_integral`:
        the value that ``k_S C_S`` times the material's IBL factor multiplies (§5.3;
        normalised: ``S(h) (1/π) ∫_{N·ω>0} L lobe dω``).  None without a chain."""
        if self.chain is None:
            return None
        n = np.asarray(normals, dtype=np.float64)
        e = np.asarray(views, dtype=np.float64)
        h = np.broadcast_to(np.asarray(exponent, dtype=np.float64), n.shape[:-1])
        how = SPECULAR_INTEGRALS.get(self.specular_integral).models[
            SPECULAR_MODELS.canonical(model)
        ]
        return how(self, n, e, h, sun_visible)

    def residual_reader(self, lobe_exponent: float):
        """``L`` of the residual (levels' frame) at directions ``(k, 3)`` → ``(k, C)``
        float64, read bilinearly from a cube copy whose face-centre texels are at most
        a quarter of the Phong lobe's half width (``lobe_exponent``), or from the
        residual itself when that is not coarser (module doc of :mod:`lobe_quadrature`)."""
        from ..prefilter.lobes import phong_hwhm
        from ..sampling import sample

        em = self.residual if self.residual is not None else self.radiance
        face = face_for(float(phong_hwhm(lobe_exponent)))
        if face < equivalent_face(em):
            if face not in self._copies:
                self._copies[face] = em.to("cubemap", size=face, filter="area")
            em = self._copies[face]

        def read(d: F64) -> F64:
            return sample(em, d).astype(np.float64)

        return read

    @property
    def sun_in_chain(self) -> bool:
        """Whether the chain adds the sun's specular (then the sun light adds only its
        diffuse term; module doc)."""
        return self.chain is not None and bool(getattr(self.chain, "suns", ()))

    def background(self, dirs: F64) -> F64:
        """Radiance ``(m, 3)`` seen along ``dirs`` (0 without a map)."""
        if self.radiance is None:
            return np.zeros((len(dirs), 3))
        from ..sampling import sample

        em = self.radiance
        return self.scale * sample(em, self._to_map(em, dirs)).astype(float)[:, :3]

    def sun_light(self) -> DirectionalLight | None:
        return (
            None
            if self.sun is None
            else replace(self.sun, color=tuple(self.scale * c for c in self.sun.color))
        )


def _monomials(d: F64) -> F64:
    """``(1, x, y, z, x², y², z², xy, yz, zx)`` of directions ``(m, 3)`` → ``(m, 10)``."""
    x, y, z = d[:, 0], d[:, 1], d[:, 2]
    one = np.ones_like(x)
    return np.stack([one, x, y, z, x * x, y * y, z * z, x * y, y * z, z * x], axis=1)


def _quadratic(sh: Any) -> F64 | None:
    """For SH of order ≤ 2, ``Ē(N)`` is a polynomial of degree ≤ 2 in N (Ramamoorthi &
    Hanrahan 2001, eq. 12): fit its 10 monomial coefficients exactly from
    :func:`envmap.prefilter.sh_to_diffuse` at 64 directions (checked to 1e-10 of the
    largest value) and return them as ``Ē = Nᵀ A N + b·N + c``: the columns ``A[:, j]``
    ``(3, C)`` each, ``b (3, C)``, ``c (C,)`` — a few (m, 3) @ (3, C) products per
    shading call.  None for higher orders."""
    from ..prefilter import sh_to_diffuse

    if sh.order > 2:
        return None
    k = np.arange(64) + 0.5
    cz = 1.0 - 2.0 * k / 64
    ph = np.pi * (3.0 - np.sqrt(5.0)) * k
    rz = np.sqrt(1.0 - cz * cz)
    d = np.stack([rz * np.cos(ph), rz * np.sin(ph), cz], axis=1)
    vals = sh_to_diffuse(sh, d)
    a = _monomials(d)
    coef = np.linalg.lstsq(a, vals, rcond=None)[0]
    if np.max(np.abs(a @ coef - vals)) > 1e-10 * max(np.max(np.abs(vals)), 1e-300):
        return None
    # monomials (1, x, y, z, x², y², z², xy, yz, zx) → symmetric A (3, 3, C), b, c
    ch = coef.shape[1]
    qa = np.zeros((3, 3, ch))
    for (i, j), k in {(0, 0): 4, (1, 1): 5, (2, 2): 6}.items():
        qa[i, j] = coef[k]
    for (i, j), k in {(0, 1): 7, (1, 2): 8, (2, 0): 9}.items():
        qa[i, j] = qa[j, i] = coef[k] / 2.0
    cols = tuple(np.ascontiguousarray(qa[:, j]) for j in range(3))  # contiguous: fast @
    return cols, np.ascontiguousarray(coef[1:4]), coef[0]


def chain_exponent_for(chain: Any, lobe_exponent: F64) -> F64:
    """Material exponent of ``chain``'s lobe whose Phong exponent is ``n = lobe_exponent``
    (module doc)."""
    from ..prefilter import get_lobe

    lob = get_lobe(chain.lobe)
    b = float(lob.conv(np.float64(0.0)))
    a = float(lob.conv(np.float64(1.0))) - b
    if not a > 0:
        raise UsageError(f"a chain with lobe {chain.lobe!r} cannot give specular lighting")
    return (np.asarray(lobe_exponent, dtype=np.float64) - b) / a


def sun_to_light(sun: DirectionalLight) -> DirectionalLight:
    """An extracted sun (``C_L = radiance · Ω / π``, §5.3) as a shading light: its first
    three channels, shadowed."""
    return replace(sun, color=sun.color[:3], shadows=True)


def _less_chain_suns(em: EnvMap, residual: EnvMap, chain: Any, integral: str) -> EnvMap:
    """The map the exact integrals read: ``residual``, or — where it is still the whole
    map but a given chain carries suns (added analytically) — the map less its sun
    (:func:`envmap.prefilter.extract_sun`), so that the sun is not counted twice."""
    from ..prefilter import extract_sun

    suns = getattr(chain, "suns", ())
    if residual is em and suns and SPECULAR_INTEGRALS.get(integral).reads_residual:
        return extract_sun(em)[1]
    return residual


def _source_name(em: EnvMap) -> str:
    """The file a map was read from (message prefix), else ''."""
    src = em.meta.get("source")
    return str(src) if isinstance(src, str) else ""


def prepare_environment(
    em: EnvMap,
    *,
    sh_order: int = 2,
    chain: Any = None,
    chain_size: int = 64,
    chain_method: str = "auto",
    chain_levels: int | str | None = None,
    chain_tolerance: float | None = None,
    split_sun: bool = True,
    scale: float = 1.0,
    irradiance: EnvMap | None = None,
    negative: str = "clamp",
    specular_integral: str = "chain",
) -> Environment:
    """An :class:`Environment` from a radiance map.

    Parameters
    ----------
    em : EnvMap
        Distant radiance (any projection).
    sh_order : int
        Order of the SH used for diffuse lighting (2: Ramamoorthi–Hanrahan).
    chain : MipChain, optional
        A prebuilt specular chain; otherwise one is built from the (residual) map with
        :func:`envmap.prefilter.build_mipchain` (``phong`` lobe, cube faces of
        ``chain_size``, ``chain_method``) and, when a sun is split, carries it
        (:attr:`MipChain.suns`: the specular of the sun is the chain's cap integral).
    chain_levels, chain_tolerance : optional
        ``levels`` of the chain built (default the fixed chain down to 1 texel);
        ``"auto"`` builds the chain designed for ``chain_tolerance``
        (:mod:`envmap.prefilter.design`, face sizes set by each level's lobe;
        ``chain_size`` is not used then).
    split_sun : bool
        Split a compact bright source out as a directional light first
        (:func:`envmap.prefilter.extract_sun`; nothing happens when there is none).
    scale : float
        Multiplier of all environment lighting.
    irradiance : EnvMap, optional
        A map storing Ē (§4.2, e.g. ``envmap irradiance`` output) used for diffuse
        lighting instead of SH; it must hold the whole map's light, so no sun is split.
    negative : {'clamp', 'keep'}
        Value policy for negative texels of ``em`` (and ``irradiance``) before any
        lighting is derived (:data:`envmap.hdr.policy.NEGATIVE_POLICIES`): lossy EXR
        ringing below zero around a sun would otherwise shade glossy surfaces with
        negative radiance.  ``clamp`` (default) sets them to 0 with a warning giving
        their count and the flux removed.
    specular_integral : {'chain', 'exact'}
        How glossy surfaces integrate the environment (:data:`SPECULAR_INTEGRALS`,
        docs/shading.md): ``chain`` (default, §5.3) is the chain lookup alone, what an
        engine shows with the chain; ``exact`` stops the lobe at the surface's horizon
        (Phong: the chain less the below-horizon part) and integrates Blinn–Phong's
        view-dependent lobe exactly — within 1 % of
        :func:`probes_synth.reference_shading` for h = 1 … 2048 where the chain alone is
        off by up to 28 % (Phong, h = 1) and 88 % (Blinn–Phong), at 2× (Phong) to 14×
        (Blinn–Phong) the CPU time of a frame, which is why it is not the default.
    """
    from ..hdr.policy import check_values
    from ..prefilter import build_mipchain, extract_sun, sh_project
    from ..prefilter.mipchain import SUN_MIN_FLUX_SHARE, _to_level_frame
    from ..prefilter.sun import extract_suns

    opts: dict[str, Any] = {"levels": chain_levels, "size": chain_size}
    if chain_levels == "auto":  # sizes by the lobe; chain_size is the fixed chain's N_0
        opts.update(size=None, tolerance=chain_tolerance)
    if isinstance(em, EnvMap):
        em = check_values(em, nonfinite="keep", negative=negative, where=_source_name(em))
    if irradiance is not None:
        if not isinstance(irradiance, EnvMap):
            raise UsageError("irradiance must be an EnvMap storing Ē = E/π")
        irradiance = check_values(irradiance, nonfinite="keep", negative=negative,
                                  where=_source_name(irradiance))  # fmt: skip
        if chain is None:
            chain = build_mipchain(em, "phong", method=chain_method, **opts)
        residual = _less_chain_suns(em, em, chain, specular_integral)
        return Environment(em, None, irradiance, chain, None, float(scale), residual,
                           specular_integral)  # fmt: skip

    if not isinstance(em, EnvMap):
        raise UsageError(f"prepare_environment needs an EnvMap, got {type(em).__name__}")
    if chain is None and split_sun:
        # one sun (the environment's light), with build_mipchain's rules
        suns, residual = extract_suns(em, max_suns=1, min_flux_share=SUN_MIN_FLUX_SHARE,
                                      disk="peak")  # fmt: skip
        light = suns[0] if suns else None
        chain = build_mipchain(residual, "phong", method=chain_method, sun="off", **opts)
        if light is not None:
            chain = replace(chain, suns=(_to_level_frame(residual, light),))
    else:
        light, residual = extract_sun(em) if split_sun else (None, em)
        residual = _less_chain_suns(em, residual, chain, specular_integral)
        if chain is None:
            chain = build_mipchain(residual, "phong", method=chain_method, sun="off", **opts)
    sh = sh_project(residual, sh_order)
    sun = None if light is None else sun_to_light(light)
    return Environment(em, sh, None, chain, sun, float(scale), residual, specular_integral)
