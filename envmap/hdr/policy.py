"""What to do with non-finite and negative pixel values: :func:`check_values`.

Two independent policies, each a registry of named entries (:data:`NONFINITE_POLICIES`,
:data:`NEGATIVE_POLICIES`), selectable per call (``envmap.load(..., nonfinite=, negative=)``) and
on the command line (``--nonfinite``, ``--negative``):

==============  =========================================================================
``nonfinite``
``error``       (default) NaN or ±Inf in a valid texel raises
                :class:`~envmap.errors.InputFileError` with the count, the kinds and the
                first positions (``(y=, x=)``; cube maps ``(face=, y=, x=)``)
``repair``      every non-finite value is replaced, per channel, by the solid-angle
                weighted mean ``Σ Ω_n L_n / Σ Ω_n`` of its finite 8-neighbours; holes
                larger than one texel are filled by repeating this (a dilation, one ring
                per pass).  Neighbours follow the projection's wrap rule (its sampling
                atlas, :meth:`~envmap.projections.base.Projection.atlas_index`), so the
                lat-long seam ``u = 0 ≡ 1`` and cube-face edges are crossed
``keep``        non-finite values are left as they are (opt-in, for bit-exact reads of
                files that store them on purpose)
``negative``
``keep``        (default) negative values are left as they are
``clamp``       negative values become 0; a logging warning gives their count and the
                solid-angle weighted flux ``Σ Ω L`` (per channel) they carried
==============  =========================================================================

Texels outside a projection's domain (the corners of a mirror ball image) carry no
radiance: non-finite values there are set to 0 (``error``, ``repair``) and never reported.
A repair or a clamp adds a provenance step.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..envmap import EnvMap
from ..errors import InputFileError
from ..registry import Registry

log = logging.getLogger("envmap")

#: positions named in the error message
FIRST_POSITIONS = 3

#: 8-neighbourhood offsets (dy, dx) in the sampling atlas
_OFFSETS = tuple((dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx)


@dataclass(frozen=True)
class ValuePolicy:
    """A named policy: ``apply(em, where) -> EnvMap`` (returns ``em`` when unchanged)."""

    name: str
    description: str
    apply: Callable[[EnvMap, str], EnvMap]


NONFINITE_POLICIES: Registry[ValuePolicy] = Registry("non-finite policy")
NEGATIVE_POLICIES: Registry[ValuePolicy] = Registry("negative policy")


def _prefix(where: str) -> str:
    return f"{where}: " if where else ""


def _position(shape: tuple[int, ...], flat: int) -> str:
    idx = np.unravel_index(flat, shape)
    names = ("y", "x") if len(shape) == 2 else ("face", "y", "x")
    return "(" + ", ".join(f"{n}={int(i)}" for n, i in zip(names, idx, strict=True)) + ")"


def _valid(em: EnvMap) -> NDArray[np.bool_] | None:
    """Texels inside the projection's domain (``None``: all of them)."""
    return em.valid if em.projection.has_invalid_texels else None


def _zero_outside(em: EnvMap, px: NDArray) -> NDArray:
    """``px`` with the non-finite values of texels outside the domain set to 0."""
    valid = _valid(em)
    if valid is None or valid.all():
        return px
    bad_out = ~np.isfinite(px) & ~valid[..., None]
    if bad_out.any():
        px = np.where(bad_out, np.float32(0.0), px)
    return px


def _nonfinite_error(em: EnvMap, where: str) -> EnvMap:
    px = em.pixels
    bad = ~np.isfinite(px)
    if not bad.any():
        return em
    valid = _valid(em)
    bad_px = bad.any(axis=-1) if valid is None else bad.any(axis=-1) & valid
    n = int(bad_px.sum())
    if n == 0:
        return em.with_pixels(_zero_outside(em, px))
    nan = np.isnan(px).any(axis=-1) & bad_px
    pinf = (px == np.inf).any(axis=-1) & bad_px & ~nan
    ninf = bad_px & ~nan & ~pinf
    kinds = [(k, int(m.sum())) for k, m in (("NaN", nan), ("+Inf", pinf), ("-Inf", ninf))]
    kinds_s = ", ".join(f"{k} {c}" for k, c in kinds if c)
    first = np.flatnonzero(bad_px.ravel())[:FIRST_POSITIONS]
    pos = ", ".join(_position(em.shape, int(i)) for i in first)
    more = ", …" if n > FIRST_POSITIONS else ""
    raise InputFileError(
        f"{_prefix(where)}{n} non-finite pixel{'s' if n != 1 else ''} ({kinds_s}), first at "
        f"{pos}{more}; pass --nonfinite repair (nonfinite='repair') to fill them"
    )


def _neighbours(em: EnvMap, texels: NDArray[np.int64]) -> NDArray[np.int64]:
    """Flat indices ``(k, 8)`` of the 8 neighbours of the flat ``texels`` under the wrap
    rule (−1: none, and for a repeated or self neighbour).

    The projection's sampling atlas with one texel of padding gives the neighbours:
    inside a block the texel itself, in the padding the heaviest tap of the wrap rule
    (as :meth:`~envmap.projections.base.Projection.atlas_index`, built here from the
    padding ring only).
    """
    proj, shape = em.projection, em.shape
    pad = 1
    ha, wa = proj.atlas_shape(shape, pad)
    src = np.arange(int(np.prod(shape)), dtype=np.int64).reshape(shape)
    pos = np.arange(ha * wa, dtype=np.int64).reshape(ha, wa)
    source_of = np.full(ha * wa, -1, dtype=np.int64)  # atlas position → source texel
    atlas_of = np.empty(src.size, dtype=np.int64)  # source texel → atlas position
    for src_sl, dst_sl in proj.atlas_blocks(shape, pad):
        source_of[pos[dst_sl].ravel()] = src[src_sl].ravel()
        atlas_of[src[src_sl].ravel()] = pos[dst_sl].ravel()
    dst, idx, wt = proj.atlas_fixups(shape, pad)
    if len(dst):
        heavy = np.argmax(wt.reshape(len(dst), -1), axis=1)
        source_of[dst] = idx.reshape(len(dst), -1)[np.arange(len(dst)), heavy]
    at = atlas_of[texels]
    nb = np.stack([source_of[at + dy * wa + dx] for dy, dx in _OFFSETS], axis=1)
    nb[nb == texels[:, None]] = -1  # a clamped edge may name the texel itself
    nb.sort(axis=1)
    nb[:, 1:][nb[:, 1:] == nb[:, :-1]] = -1  # … or one neighbour twice: count it once
    return nb


def repair_nonfinite(em: EnvMap) -> tuple[EnvMap, int]:
    """``em`` with every non-finite value (of a valid texel) filled by the
    solid-angle weighted mean of its finite neighbours, repeated until none is left.

    Returns
    -------
    (EnvMap, int)
        The repaired map and the number of texels that had a non-finite value.

    Raises
    ------
    InputFileError
        If a channel has no finite value at all (nothing to fill from).
    """
    px = _zero_outside(em, em.pixels)
    c = px.shape[-1]
    flat = np.array(px.reshape(-1, c), dtype=np.float32)  # a copy; fills in float64
    bad = ~np.isfinite(flat)
    n_texels = int(bad.any(axis=1).sum())
    if n_texels == 0:
        return (em if px is em.pixels else em.with_pixels(px)), 0
    valid = _valid(em)
    omega = em.solid_angle.ravel() * (1.0 if valid is None else valid.ravel())
    holes = np.flatnonzero(bad.any(axis=1))
    nb = _neighbours(em, holes)  # rows in the order of ``holes``
    for ch in range(c):
        todo = np.flatnonzero(bad[:, ch])
        while todo.size:
            idx = nb[np.searchsorted(holes, todo)]  # (k, 8); holes is sorted
            ok = idx >= 0
            safe = np.where(ok, idx, 0)
            good = ok & ~bad[safe, ch]
            w = np.where(good, omega[safe], 0.0)
            v = np.where(good, flat[safe, ch].astype(np.float64), 0.0)
            wsum = w.sum(axis=1)
            fill = wsum > 0
            if not fill.any():
                raise InputFileError(
                    f"channel {ch} has no finite value to repair {todo.size} texels from"
                )
            done = todo[fill]
            flat[done, ch] = (w[fill] * v[fill]).sum(axis=1) / wsum[fill]  # one ring per pass
            bad[done, ch] = False
            todo = todo[~fill]
    out = em.with_pixels(flat.reshape(px.shape))
    return out, n_texels


def _nonfinite_repair(em: EnvMap, where: str) -> EnvMap:
    try:
        out, n = repair_nonfinite(em)
    except InputFileError as e:
        raise InputFileError(f"{_prefix(where)}cannot repair non-finite values: {e}") from None
    if n == 0:
        return out
    log.info("%s%d non-finite pixels repaired", _prefix(where), n)
    return out.add_provenance(
        f"nonfinite repair: {n} texel(s) filled with the solid-angle weighted mean of "
        "their finite neighbours"
    )


def _negative_keep(em: EnvMap, where: str) -> EnvMap:
    return em  # also the non-finite "keep" policy


#: texels per band of :func:`_negative_clamp` (its float64 temporaries: ~50 MB)
_CLAMP_BAND = 1 << 21


def _negative_clamp(em: EnvMap, where: str) -> EnvMap:
    # in bands of image rows: the flux of the negative values (float64, per channel) and
    # the clamped copy, with no image-sized temporaries (an 8192×4096 input took 1.6 GB
    # beyond its pixels here: a float64 copy, a float32 copy and the output's copy)
    px = em.pixels
    c = px.shape[-1]
    w = px.shape[-2]
    rows = px.reshape(-1, w, c)  # (a view: C-contiguous)
    valid = _valid(em)
    omega = em.solid_angle  # (lat-long: a broadcast row table; no image-sized product)
    omega = omega.reshape(-1, w)
    valid_r = None if valid is None else valid.reshape(-1, w)
    band = max(1, _CLAMP_BAND // max(1, w))
    carried = np.zeros(c, dtype=np.float64)
    n_val = n_px = 0
    out = None
    for r0 in range(0, rows.shape[0], band):
        blk = rows[r0 : r0 + band]
        neg = blk < 0  # NaN compares False: never touched here
        if not neg.any():
            if out is not None:
                out[r0 : r0 + band] = blk
            continue
        if out is None:
            out = np.empty_like(rows)
            out[:r0] = rows[:r0]
        om = omega[r0 : r0 + band]
        if valid_r is not None:
            om = om * valid_r[r0 : r0 + band]
        vals = np.where(neg, blk, np.float32(0.0)).astype(np.float64)
        carried += np.tensordot(om, vals, axes=2)
        n_val += int(neg.sum())
        n_px += int(neg.any(axis=-1).sum())
        o = out[r0 : r0 + band]
        o[...] = blk
        o[neg] = 0.0
    if out is None:
        return em
    flux_s = ", ".join(f"{x:.6g}" for x in carried)
    log.warning(
        "%sclamped %d negative values in %d pixels to 0 (solid-angle weighted flux they "
        "carried per channel: %s)",
        _prefix(where),
        n_val,
        n_px,
        flux_s,
    )
    out = out.reshape(px.shape)
    out.setflags(write=False)  # (EnvMap shares a frozen float32 array: no copy)
    return em.with_pixels(out).add_provenance(
        f"negative clamp: {n_val} values set to 0 (flux {flux_s})"
    )


NONFINITE_POLICIES.add(
    "error",
    ValuePolicy(
        "error", "NaN/Inf raise InputFileError (count, kinds, positions)", _nonfinite_error
    ),
    "raise",
)
NONFINITE_POLICIES.add(
    "repair",
    ValuePolicy(
        "repair",
        "NaN/Inf replaced by the solid-angle weighted mean of finite neighbours (dilated)",
        _nonfinite_repair,
    ),
    "fill",
)
NONFINITE_POLICIES.add(
    "keep",
    ValuePolicy("keep", "NaN/Inf are left as they are (bit-exact reads)", _negative_keep),
)
NEGATIVE_POLICIES.add(
    "keep", ValuePolicy("keep", "negative values are left as they are", _negative_keep)
)
NEGATIVE_POLICIES.add(
    "clamp",
    ValuePolicy("clamp", "negative values become 0 (warning: count, flux)", _negative_clamp),
    "zero",
)


def check_values(
    em: EnvMap, *, nonfinite: str = "error", negative: str = "keep", where: str = ""
) -> EnvMap:
    """Apply the non-finite and negative value policies to a map.

    Parameters
    ----------
    em : EnvMap
    nonfinite : {'error', 'repair', 'keep'}
        See the module docstring (:data:`NONFINITE_POLICIES`).
    negative : {'keep', 'clamp'}
        See the module docstring (:data:`NEGATIVE_POLICIES`); applied after ``nonfinite``.
    where : str
        Prefix of messages (the file name).

    Returns
    -------
    EnvMap
        ``em`` itself when nothing changed, else a new map with a provenance step.

    Raises
    ------
    InputFileError
        Non-finite values under ``error``; a channel with no finite value under
        ``repair``.
    UsageError
        An unknown policy name.
    """
    nf, ng = NONFINITE_POLICIES.get(nonfinite), NEGATIVE_POLICIES.get(negative)
    return ng.apply(nf.apply(em, where), where)


__all__ = [
    "NEGATIVE_POLICIES",
    "NONFINITE_POLICIES",
    "ValuePolicy",
    "check_values",
    "repair_nonfinite",
]
