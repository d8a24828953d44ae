"""Capture: bracketed exposures → HDR, chrome-ball photos → light probes.

* :mod:`envmap.capture.merge` — read 8-bit brackets (:func:`read_bracket`), recover the
  camera response and merge (:func:`merge_brackets`, methods in :data:`MERGE_METHODS`),
  optional MTB alignment.
* :mod:`envmap.capture.ball` — find the ball (:func:`find_ball`), crop it to a
  mirror-ball image with ``r_max`` support (:func:`crop_ball`).
* :mod:`envmap.capture.views` — unwrap one view (:func:`unwrap_view`) or blend several
  taken from different yaws (:func:`merge_views`, :class:`BlendWeights`).

OpenCV is imported lazily inside the functions.  See ``docs/capture.md``.
"""

from __future__ import annotations

from .ball import BallNotFoundError, Circle, crop_ball, find_ball, parse_circle, refine_circle
from .merge import MERGE_METHODS, Bracket, MergeResult, align_brackets, merge_brackets, read_bracket
from .views import BlendWeights, camera_direction, merge_views, unwrap_view, view_weights

__all__ = [
    "MERGE_METHODS",
    "BallNotFoundError",
    "BlendWeights",
    "Bracket",
    "Circle",
    "MergeResult",
    "align_brackets",
    "camera_direction",
    "crop_ball",
    "find_ball",
    "merge_brackets",
    "merge_views",
    "parse_circle",
    "read_bracket",
    "refine_circle",
    "unwrap_view",
    "view_weights",
]
