"""Chrome-ball photographs → light probes: find the ball, crop it, unwrap it.

Image coordinates of a photo (and of :class:`Circle`) are measured in pixels from the
top-left **corner** of the image, x right and y down: pixel ``(i, j)`` covers
``[i, i+1) × [j, j+1)`` and its centre is ``(i + 0.5, j + 0.5)`` (docs/conventions.md §1.2
scaled to pixels).  OpenCV puts pixel centres at integers; the conversion is done here.

The crop is a :class:`~envmap.projections.disk.MirrorBall` image (docs/conventions.md §2.3): the
ball's silhouette is the unit disk, texels with ``r > r_max`` are invalid (the rim of a
real ball is smeared and ``dθ/dr → ∞`` there).  Unwrapping and merging several views is
in :mod:`envmap.capture.views`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..envmap import EnvMap
from ..errors import InputFileError, UsageError
from ..projections.disk import MirrorBall

__all__ = ["BallNotFoundError", "Circle", "crop_ball", "find_ball", "parse_circle"]

#: Hough detection runs on an image whose longer side is at most this (pixels)
DETECT_MAX_SIDE = 1024
#: :func:`find_ball` refuses a circle whose :func:`rim_support` is below this: the
#: rendered test balls (smeared rim, photographer) measure ≥ 0.908, clean ones 1.0; the
#: circles Hough finds in crops of the real probes of tests/data measure 0.06–0.52, one
#: around a diffuse sphere of the probes_synth room 0.65 (tests/test_ball_refusal.py)
MIN_RIM_SUPPORT = 0.7


class BallNotFoundError(InputFileError):
    """No circle was found in a photograph (the CLI adds the file name)."""


@dataclass(frozen=True)
class Circle:
    """The ball's silhouette in a photo: centre ``(cx, cy)`` and radius ``r`` in pixels
    (corner-origin coordinates, see the module docstring)."""

    cx: float
    cy: float
    r: float

    def __str__(self) -> str:
        return f"{self.cx:.3f},{self.cy:.3f},{self.r:.3f}"


def parse_circle(text: str) -> Circle:
    """``"CX,CY,R"`` (pixels) → :class:`Circle`; :class:`UsageError` on bad text."""
    try:
        cx, cy, r = (float(v) for v in text.split(","))
    except ValueError:
        raise UsageError(
            f"--circle {text!r}: expected CX,CY,R in pixels, e.g. 512,384,200"
        ) from None
    if not (math.isfinite(cx) and math.isfinite(cy) and math.isfinite(r)) or r <= 0:
        raise UsageError(f"--circle {text!r}: need finite numbers and a radius > 0")
    return Circle(cx, cy, r)


def _cv2():
    import cv2  # leaf dependency

    return cv2


def _log_grey(pixels: ArrayLike) -> NDArray[np.float32]:
    """Log luminance normalised to [0, 1] by robust percentiles (0.5 %, 99.5 %): edges
    of a bright sun and of a dark background both stay visible."""
    from ..metrics import luminance

    p = np.nan_to_num(np.asarray(pixels, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    y = np.maximum(luminance(p) if p.ndim == 3 else p, 0.0)
    pos = y[y > 0]
    eps = 1e-3 * (float(np.median(pos)) if pos.size else 1.0)
    g = np.log(y + eps)
    lo, hi = np.percentile(g, [0.5, 99.5])
    # at least one e-fold of range: noise in a flat image is not stretched into edges
    return np.clip((g - lo) / max(hi - lo, 1.0), 0.0, 1.0).astype(np.float32)


def _hough(grey: NDArray[np.float32], min_r: float, max_r: float) -> list[Circle]:
    """Circle candidates (strongest first) by OpenCV's gradient Hough transform."""
    cv2 = _cv2()
    h, w = grey.shape
    s = min(1.0, DETECT_MAX_SIDE / max(h, w))
    small = grey if s == 1.0 else cv2.resize(grey, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
    g8 = np.round(255.0 * cv2.GaussianBlur(small, (0, 0), 1.5)).astype(np.uint8)
    found = []
    # HOUGH_GRADIENT_ALT (Canny edges + circle completeness) first, the classic
    # accumulator as a fallback for low-contrast rims
    for method, p1, p2 in (
        (cv2.HOUGH_GRADIENT_ALT, 150, 0.8),
        (cv2.HOUGH_GRADIENT_ALT, 60, 0.6),
        (cv2.HOUGH_GRADIENT, 100, 40),
    ):
        c = cv2.HoughCircles(
            g8,
            method,
            dp=1.5,
            minDist=max(g8.shape) / 8.0,
            param1=p1,
            param2=p2,
            minRadius=max(int(min_r * s), 4),
            maxRadius=int(math.ceil(max_r * s)),
        )
        if c is not None and len(c[0]):
            found = [Circle((x + 0.5) / s, (y + 0.5) / s, r / s) for x, y, r in c[0][:, :3]]
            break
    return found


def _fit_circle(x: NDArray, y: NDArray) -> tuple[float, float, float]:
    """Algebraic least-squares circle (Kåsa 1976) through points ``(x, y)``."""
    a = np.stack([x, y, np.ones_like(x)], axis=-1)
    rhs = x * x + y * y
    (p, q, c), *_ = np.linalg.lstsq(a, rhs, rcond=None)
    cx, cy = p / 2.0, q / 2.0
    return float(cx), float(cy), float(np.sqrt(max(c + cx * cx + cy * cy, 0.0)))


def refine_circle(grey: NDArray[np.float32], c: Circle, band: float = 0.12) -> Circle:
    """Sub-pixel silhouette: the steepest log-luminance step along 360 radial profiles
    (``r ∈ [(1 − band) r, (1 + band) r]``, bilinear samples every ¼ pixel, parabolic
    peak), then a robust circle fit (points beyond 3 median absolute deviations are
    dropped, three rounds).  Returns ``c`` unchanged where too few edges are found."""
    cv2 = _cv2()
    g = cv2.GaussianBlur(grey, (0, 0), 1.0)
    phi = np.linspace(0.0, 2.0 * np.pi, 360, endpoint=False)
    for _ in range(2):
        rho = np.arange((1 - band) * c.r, (1 + band) * c.r, 0.25)
        xs = c.cx + np.cos(phi)[:, None] * rho[None, :]
        ys = c.cy + np.sin(phi)[:, None] * rho[None, :]
        prof = cv2.remap(
            g,
            (xs - 0.5).astype(np.float32),
            (ys - 0.5).astype(np.float32),
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        ).astype(np.float64)
        inside = (xs >= 0) & (xs <= g.shape[1]) & (ys >= 0) & (ys <= g.shape[0])
        d = np.abs(np.diff(prof, axis=1)) * (inside[:, 1:] & inside[:, :-1])
        # the silhouette is the outermost strong step of a ray: a smeared, darkened
        # rim gives a second step just inside it
        peak = np.zeros_like(d, dtype=bool)
        peak[:, 1:-1] = (d[:, 1:-1] >= d[:, :-2]) & (d[:, 1:-1] > d[:, 2:])
        top = np.max(np.where(peak, d, 0.0), axis=1, keepdims=True)
        peak &= d >= 0.35 * top
        strong = peak.any(axis=1)
        if strong.any():  # rays whose best step is weak (rim ≈ background) are dropped
            strong &= top[:, 0] >= 0.25 * np.median(top[strong, 0])
        last = d.shape[1] - 1 - np.argmax(peak[:, ::-1], axis=1)
        k = np.clip(last, 1, d.shape[1] - 2)
        rows = np.arange(d.shape[0])
        y0, y1, y2 = d[rows, k - 1], d[rows, k], d[rows, k + 1]
        den = y0 - 2 * y1 + y2
        off = np.where(den < 0, 0.5 * (y0 - y2) / np.where(den < 0, den, -1.0), 0.0)
        r_edge = rho[0] + 0.25 * (k + 0.5 + np.clip(off, -0.5, 0.5))
        px, py = c.cx + np.cos(phi) * r_edge, c.cy + np.sin(phi) * r_edge
        keep = strong.copy()
        fit = (c.cx, c.cy, c.r)
        for _ in range(3):
            if keep.sum() < 24:
                return c
            fit = _fit_circle(px[keep], py[keep])
            res = np.abs(np.hypot(px - fit[0], py - fit[1]) - fit[2])
            mad = float(np.median(res[keep])) + 1e-3
            keep = strong & (res <= 3.0 * 1.4826 * mad)
        c = Circle(*fit)
        band = 0.04
    return c


def rim_support(grey: NDArray[np.float32], c: Circle, tol: float = 0.02) -> float:
    """The share of 360 radial rays whose strongest log-luminance step within
    ``[0.85 r, 1.15 r]`` lies within ``max(1.5 px, tol · r)`` of the circle: near 1 for a
    ball's silhouette, about the tolerance band's share of the search band (≈ 0.13) for a
    circle through unrelated edges."""
    cv2 = _cv2()
    g = cv2.GaussianBlur(grey, (0, 0), 1.0)
    phi = np.linspace(0.0, 2.0 * np.pi, 360, endpoint=False)
    rho = np.arange(0.85 * c.r, 1.15 * c.r, 0.25)
    xs = c.cx + np.cos(phi)[:, None] * rho[None, :]
    ys = c.cy + np.sin(phi)[:, None] * rho[None, :]
    prof = cv2.remap(g, (xs - 0.5).astype(np.float32), (ys - 0.5).astype(np.float32),
                     cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)  # fmt: skip
    inside = (xs >= 0) & (xs <= g.shape[1]) & (ys >= 0) & (ys <= g.shape[0])
    d = np.abs(np.diff(prof.astype(np.float64), axis=1)) * (inside[:, 1:] & inside[:, :-1])
    seen = d.max(axis=1) > 0  # rays (partly) inside the photo with any step
    if not seen.any():
        return 0.0
    r_step = rho[0] + 0.25 * (np.argmax(d, axis=1) + 0.5)
    near = np.abs(r_step - c.r) <= max(1.5, tol * c.r)
    return float(np.mean(near[seen]))


def find_ball(
    pixels: ArrayLike,
    *,
    min_radius: float | None = None,
    max_radius: float | None = None,
    refine: bool = True,
) -> Circle:
    """Find the chrome ball in a photograph.

    Parameters
    ----------
    pixels : array_like, shape (H, W, C) or (H, W)
        Linear photo (any scale).
    min_radius, max_radius : float, optional
        Radius range in pixels (default 5 % and 50 % of the shorter side).
    refine : bool
        Sub-pixel refinement (:func:`refine_circle`) of the Hough circle.

    Returns
    -------
    Circle
        Corner-origin pixel coordinates.

    Raises
    ------
    BallNotFoundError
        No circle in the radius range, or the best one is not a ball's silhouette
        (its :func:`rim_support` is below :data:`MIN_RIM_SUPPORT`).
    """
    grey = _log_grey(pixels)
    h, w = grey.shape
    lo = 0.05 * min(h, w) if min_radius is None else float(min_radius)
    hi = 0.5 * min(h, w) if max_radius is None else float(max_radius)
    cands = _hough(grey, lo, hi)
    if not cands:
        raise BallNotFoundError(
            f"no ball (circle of radius {lo:.0f}–{hi:.0f} px) found; pass --circle CX,CY,R"
        )
    c = cands[0]
    fine = refine_circle(grey, c)
    score = rim_support(grey, fine)
    if score < MIN_RIM_SUPPORT:
        raise BallNotFoundError(
            f"no ball found: the best circle ({fine}) has a silhouette edge on only "
            f"{score:.0%} of its rim (a ball: ≥ {MIN_RIM_SUPPORT:.0%}); if the photo "
            "shows one, pass --circle CX,CY,R"
        )
    return fine if refine else c


def crop_ball(
    pixels: ArrayLike,
    circle: Circle,
    size: int | None = None,
    r_max: float = 0.95,
    meta: dict | None = None,
) -> EnvMap:
    """Resample the ball of a photo into a square mirror-ball image.

    Parameters
    ----------
    pixels : array_like, shape (H, W, C)
        Linear photo.
    circle : Circle
        The ball's silhouette (corner-origin pixels).
    size : int, optional
        Output size N (default: the ball's diameter ``round(2 r)``).
    r_max : float
        Usable radius in units of the ball radius, ``0 < r_max ≤ 1``: texels beyond it
        are invalid (0), docs/conventions.md §2.3.
    meta : dict, optional
        Metadata of the result.

    Returns
    -------
    EnvMap
        ``MirrorBall(r_max)`` projection, ``(N, N, C)``.  Each texel is the average of
        ``k × k`` bilinear samples, ``k = ceil(2 r / N)`` (antialiased when shrinking).

    Raises
    ------
    UsageError
        Bad ``r_max``/``size``, or the usable disk reaches outside the photo.
    """
    cv2 = _cv2()
    img = np.asarray(pixels, dtype=np.float32)
    if img.ndim == 2:
        img = img[..., None]
    if not 0.0 < r_max <= 1.0:
        raise UsageError(f"r_max must be in (0, 1], got {r_max}")
    n = int(round(2.0 * circle.r)) if size is None else int(size)
    if n < 2:
        raise UsageError(f"ball crop size must be ≥ 2, got {n}")
    h, w = img.shape[:2]
    reach = r_max * circle.r
    if (
        circle.cx - reach < -1.0
        or circle.cy - reach < -1.0
        or circle.cx + reach > w + 1.0
        or circle.cy + reach > h + 1.0
    ):
        raise UsageError(
            f"the ball {circle} (r_max {r_max}) reaches outside the {w}x{h} photo; "
            "use a smaller r_max or a photo with the whole ball"
        )
    k = max(1, math.ceil(2.0 * circle.r / n))
    m = n * k
    t = (np.arange(m, dtype=np.float64) + 0.5) / m  # sub-texel centres, u or v
    a = 2.0 * t - 1.0
    b = 1.0 - 2.0 * t
    mx = np.broadcast_to(circle.cx + a[None, :] * circle.r - 0.5, (m, m)).astype(np.float32)
    my = np.broadcast_to(circle.cy - b[:, None] * circle.r - 0.5, (m, m)).astype(np.float32)
    chans = [
        cv2.remap(img[..., c], mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        for c in range(img.shape[-1])
    ]
    out = np.stack(chans, axis=-1).astype(np.float64)
    out = out.reshape(n, k, n, k, -1).mean(axis=(1, 3))
    proj = MirrorBall(r_max=float(r_max))
    out[~proj.valid_mask((n, n))] = 0.0
    md = dict(meta or {})
    md["provenance"] = tuple(md.get("provenance", ())) + (
        f"ball crop circle={circle} r_max={r_max} size={n} samples={k}x{k}",
    )
    return EnvMap(out.astype(np.float32), proj, md)
