"""Vector options with a leading minus (issue 16): ``--rotate -90,0,0`` and
``synth --position -1,0,0`` are values, as their ``--opt=-90,0,0`` spelling always was."""

from __future__ import annotations

import numpy as np
import pytest

import envmap
from envmap.cli import build_parser, main
from envmap.envmap import EnvMap


def test_convert_rotate_negative_matches_equals_form(tmp_path):
    d = envmap.projections.get("latlong").texel_dirs((8, 16))[0]
    src = tmp_path / "in.exr"
    envmap.save(EnvMap((2.0 + d).astype(np.float32), "latlong"), src)
    a, b = tmp_path / "a.exr", tmp_path / "b.exr"
    assert main(["convert", str(src), str(a), "--to", "latlong", "--rotate", "-90,0,0"]) == 0
    assert main(["convert", str(src), str(b), "--to", "latlong", "--rotate=-90,0,0"]) == 0
    pa, pb = envmap.load(a).pixels, envmap.load(b).pixels
    np.testing.assert_array_equal(pa, pb)
    # and the rotation happened (a yaw of −90° moves +X content): the test can fail
    assert np.abs(pa - envmap.load(src).pixels).max() > 0.5


@pytest.mark.parametrize(
    "argv, dest, value",
    [
        (["synth", "room", "o.exr", "--to", "latlong", "--position", "-1,0,0"], "position",
         (-1.0, 0.0, 0.0)),
        (["synth", "room", "o.exr", "--to", "latlong", "--position", "-1e-3,-2,-.5"],
         "position", (-0.001, -2.0, -0.5)),
        (["convert", "i.exr", "o.exr", "--to", "latlong", "--rotate", "-90,-5.5,0"], "rotate",
         "-90,-5.5,0"),
        (["shade", "--figure", "phong_grid", "--exposure", "-2"], "exposure", -2.0),
    ],
)  # fmt: skip
def test_negative_vectors_parse_as_values(argv, dest, value):
    assert getattr(build_parser().parse_args(argv), dest) == value


def test_an_option_is_still_an_option():
    # '-v' (an option) must not be swallowed as a value: argparse reports the missing value
    code = main(["convert", "i.exr", "o.exr", "--to", "latlong", "--rotate", "-v"])
    assert code == 2
