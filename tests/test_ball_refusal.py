"""``find_ball`` / ``envmap ball`` refuse a photo with no chrome ball (issue 16): the
Hough transform finds some circle in almost any photo, so the circle must also be a
silhouette — a strongest radial step on most of its rim (``rim_support``).

Ground truth: crops of the real probes of tests/data (an apartment interior and a
city square: no ball in them) must be refused with a ``--circle`` hint; a rendered ball
(tests/test_ball.py's photo, smeared rim and photographer included) is still found.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import envmap
from envmap.capture.ball import MIN_RIM_SUPPORT, BallNotFoundError, find_ball
from envmap.cli import main

DATA = Path(__file__).parent / "data" / "probes"


def _crop(name: str, x0: int) -> np.ndarray:
    # a 256×192 (4:3) crop of the lat-long between the horizon bands: a plain photo
    return np.ascontiguousarray(envmap.load(DATA / f"{name}.exr").pixels[40:232, x0 : x0 + 256])


@pytest.mark.parametrize("name, x0", [("apartment", 0), ("apartment", 256), ("esplanade", 0)])
def test_photo_without_a_ball_is_refused(name, x0):
    # rim support measured 0.21, 0.52, 0.09 for these crops; refused below 0.7
    with pytest.raises(BallNotFoundError, match="--circle"):
        find_ball(_crop(name, x0))


def test_a_rendered_ball_is_still_found():
    sys.path.insert(0, str(Path(__file__).parent))
    from test_ball import R_BALL, VIEWS, photo

    yaw, cx, cy = VIEWS[0]
    c = find_ball(photo(yaw, cx, cy))  # rim support measured 0.94
    assert abs(c.cx - cx) < 0.08 and abs(c.r - R_BALL) < 0.08
    assert MIN_RIM_SUPPORT <= 0.9


def test_cli_ball_exits_1_with_the_circle_hint(tmp_path, capsys):
    src = tmp_path / "photo.exr"
    envmap.hdr.io.write_image(src, _crop("apartment", 0))
    out = tmp_path / "probe.exr"
    assert main(["ball", str(src), "-o", str(out), "--to", "latlong"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("envmap: error: ") and str(src) in err and "--circle" in err
    assert err.count("\n") == 1 and not out.exists()
