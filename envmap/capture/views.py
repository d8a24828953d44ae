"""Unwrap chrome-ball views and merge several into one probe.

View ``k`` is a mirror-ball crop taken by a camera whose position is turned by the yaw
``ψ_k`` about +Y (first view ``ψ = 0``; positive yaw: the photographer walked
counter-clockwise seen from above, i.e. to their right, docs/conventions.md §1.1).  Its ball
frame maps to the world by ``R_y(ψ_k)``, so its camera direction (the ball centre, where
the photographer is reflected) is ``c_k = R_y(ψ_k) F = (sin ψ_k, 0, cos ψ_k)`` and its rim
(stretched, smeared) looks at ``−c_k``.

Blend weights of a world direction ``d``, with ``θ_k = angle(d, c_k)`` and the smoothstep
``S(x; e0, e1) = t²(3 − 2t)``, ``t = clip((x − e0)/(e1 − e0), 0, 1)``::

    rim_k = S(π − θ_k; ρ0, ρ1)                 (0 near the rim direction −c_k)
    w_k   = S(θ_k; c0, c1) · rim_k             (and 0 near the camera direction c_k)
    f_k   = rim_k + ε h_k,   h_k = max(θ_max − θ_k, 0)/θ_max      (fallback)
    W = Σ w_k,  α = S(W; 0, τ)
    ŵ_k = α w_k / W + (1 − α) f_k / Σ f_k,    L(d) = Σ ŵ_k L_k(d)

``τ = 0.05``, ``ε = 1e-3``.  Wherever some view sees ``d`` away from its photographer and
its rim (``W ≥ τ``) the weights are exactly the normalised ``w_k``: zero in every camera
cone and rim cone.  Only where all ``w_k`` (nearly) vanish — a direction inside one
view's camera cone and every other view's rim cone, e.g. views 180° apart — the fallback
takes over: the photographer rather than the rim smear, and where even that is outside
every crop the least-stretched view.  The weights are continuous everywhere and sum to
1 wherever any view covers ``d``.  ``θ_max = 2 asin(r_max)`` is the crop's support;
``ρ0`` is raised to at least ``π − θ_max`` so no weight reaches past it.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..envmap import EnvMap
from ..errors import UsageError
from ..geometry import rot_y

log = logging.getLogger(__name__)

__all__ = ["BlendWeights", "camera_direction", "merge_views", "unwrap_view", "view_weights"]

#: total main weight above which the fallback has no say
TAU = 0.05
#: weight of the "least stretched" term inside the fallback
EPS_STRETCH = 1e-3


@dataclass(frozen=True)
class BlendWeights:
    """Cone edges of the blend weights, in degrees.

    Attributes
    ----------
    camera_cone : (c0, c1)
        Weight 0 within ``c0`` of the camera direction (the photographer), 1 beyond
        ``c1``.
    rim_cone : (ρ0, ρ1)
        Weight 0 within ``ρ0`` of the rim direction ``−c_k``, 1 beyond ``ρ1``.
    """

    camera_cone: tuple[float, float] = (20.0, 35.0)
    rim_cone: tuple[float, float] = (40.0, 60.0)

    def __post_init__(self) -> None:
        for name in ("camera_cone", "rim_cone"):
            e0, e1 = getattr(self, name)
            if not 0.0 <= e0 < e1 <= 180.0:
                raise UsageError(f"{name} must satisfy 0 ≤ start < end ≤ 180°, got {e0}, {e1}")


def smoothstep(x: ArrayLike, e0: float, e1: float) -> NDArray[np.float64]:
    """``t²(3 − 2t)``, ``t = clip((x − e0)/(e1 − e0), 0, 1)``."""
    t = np.clip((np.asarray(x, dtype=np.float64) - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def camera_direction(yaw_deg: float) -> NDArray[np.float64]:
    """World direction toward view ``yaw_deg``'s camera, ``R_y(ψ) F``, shape (3,)."""
    return rot_y(math.radians(yaw_deg)) @ np.array([0.0, 0.0, 1.0])


def view_weights(
    dirs: ArrayLike,
    yaws_deg: Sequence[float],
    r_max: Sequence[float],
    blend: BlendWeights = BlendWeights(),
) -> NDArray[np.float64]:
    """Normalised blend weights ``w'_k / Σ w'`` of each view (module docstring).

    Parameters
    ----------
    dirs : array_like (..., 3)
        Unit world directions.
    yaws_deg : sequence of float (K,)
        Camera yaw of each view, degrees.
    r_max : sequence of float (K,)
        Usable crop radius of each view.
    blend : BlendWeights

    Returns
    -------
    ndarray (K, ...) float64
        Sums to 1 where any view covers ``d`` (0 elsewhere).
    """
    from ..geometry import angle_between

    d = np.asarray(dirs, dtype=np.float64)
    c0, c1 = np.radians(blend.camera_cone)
    main, fall = [], []
    for yaw, rm in zip(yaws_deg, r_max, strict=True):
        theta = angle_between(d, camera_direction(yaw))
        theta_max = 2.0 * math.asin(min(float(rm), 1.0))
        r0, r1 = np.radians(blend.rim_cone)
        r0 = max(r0, math.pi - theta_max)
        r1 = max(r1, r0 + 1e-6)
        rim = smoothstep(math.pi - theta, r0, r1)
        main.append(smoothstep(theta, c0, c1) * rim)
        fall.append(rim + EPS_STRETCH * np.maximum(theta_max - theta, 0.0) / theta_max)
    w, f = np.stack(main), np.stack(fall)
    big_w, big_f = w.sum(axis=0), f.sum(axis=0)
    alpha = smoothstep(big_w, 0.0, TAU)
    with np.errstate(invalid="ignore", divide="ignore"):
        wn = np.where(big_w > 0, w / np.where(big_w > 0, big_w, 1.0), 0.0)
        fn = np.where(big_f > 0, f / np.where(big_f > 0, big_f, 1.0), 0.0)
    return alpha * wn + (1.0 - alpha) * fn


def unwrap_view(
    ball: EnvMap, to: str, size: int | None = None, yaw_deg: float = 0.0, filter: str = "bilinear"
) -> EnvMap:  # noqa: A002 - same name as envmap.convert
    """One mirror-ball view → projection ``to`` in the world frame (``envmap.convert``
    with the rotation ``R_y(ψ)``)."""
    from ..sampling import convert

    rot = None if yaw_deg == 0 else rot_y(math.radians(yaw_deg))
    return convert(ball, to, size=size, filter=filter, rotation=rot)


def merge_views(
    balls: Sequence[EnvMap],
    yaws_deg: Sequence[float],
    to: str,
    size: int | None = None,
    *,
    filter: str = "bilinear",  # noqa: A002
    blend: BlendWeights = BlendWeights(),
    progress_bar: bool | None = None,
) -> EnvMap:
    """Merge mirror-ball views taken from different yaws into one probe.

    Parameters
    ----------
    balls : sequence of EnvMap
        Mirror-ball crops (:func:`envmap.capture.ball.crop_ball`), same channel count.
    yaws_deg : sequence of float
        Camera yaw of each view about +Y, degrees (first view usually 0).
    to : str
        Target projection.
    size : int, optional
        Target size (default: :func:`envmap.convert`'s choice for the first view).
    filter : str
        Resampling filter of the unwrap.
    blend : BlendWeights
        Cone edges of the weights (module docstring).

    Returns
    -------
    EnvMap
        ``Σ w'_k L_k / Σ w'_k`` over the views; a single view is just unwrapped.
    """
    from ..progress import progress

    if len(balls) != len(yaws_deg) or not balls:
        raise UsageError(f"{len(balls)} ball views but {len(yaws_deg)} yaws")
    if len({b.channels for b in balls}) != 1:
        raise UsageError("ball views have different channel counts")
    views = []
    for ball, yaw in progress(
        list(zip(balls, yaws_deg, strict=True)), desc="unwrap", unit="view", enabled=progress_bar
    ):
        views.append(unwrap_view(ball, to, size, yaw, filter))
        size = views[0].size
    if len(views) == 1:
        return views[0]
    first = views[0]
    r_max = [float(getattr(b.projection, "rmax", 1.0)) for b in balls]
    w = view_weights(first.directions(), yaws_deg, r_max, blend)
    acc = np.zeros(first.pixels.shape, dtype=np.float64)
    for wk, v in zip(w, views, strict=True):
        acc += wk[..., None] * v.pixels
    uncovered = float(np.mean((w.sum(axis=0) == 0) & first.valid))
    if uncovered > 0:
        log.warning("ball: %.1f%% of the target is seen by no view (left 0)", 100 * uncovered)
    step = (
        f"ball merge of {len(views)} views yaw={list(map(float, yaws_deg))} "
        f"camera_cone={blend.camera_cone} rim_cone={blend.rim_cone}"
    )
    md = dict(first.meta)
    md["provenance"] = tuple(md.get("provenance", ())) + (step,)
    return EnvMap(acc.astype(np.float32), first.projection, md)
