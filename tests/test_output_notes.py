"""Notes on outputs that would otherwise lose content silently (issue 16): a level count
past 1×1 is capped with a warning, and values above 1 written to an 8-bit file warn
with the clipped share."""

from __future__ import annotations

import json
import logging

import numpy as np

import envmap
from envmap.cli import main
from envmap.envmap import EnvMap
from envmap.hdr.formats import write_image


def test_prefilter_levels_past_one_texel_are_capped_with_a_warning(tmp_path, caplog):
    src = tmp_path / "in.exr"
    envmap.save(EnvMap(np.ones((16, 32, 3), np.float32), "latlong"), src)
    out = tmp_path / "chain"
    argv = ["prefilter", str(src), str(out), "--size", "4", "--levels", "9"]
    with caplog.at_level(logging.WARNING, logger="envmap"):
        assert main(argv) == 0
    # size 4: levels 4, 2, 1 (log2 4 + 1 = 3); the 6 more would repeat the 1×1 level
    manifest = json.loads((out / "manifest.json").read_text())
    assert len(manifest["levels"]) == 3
    assert "--levels 9" in caplog.text and "writing 3 levels" in caplog.text


def test_png_write_warns_with_the_clipped_share(tmp_path, caplog):
    px = np.zeros((4, 5, 4), np.float32)
    px[:2, :, :3] = 0.5
    px[2:, :, :3] = 3.0  # 2 of 4 rows above 1: 30 of 60 colour values
    px[..., 3] = 1.0  # alpha is not colour: never counted
    with caplog.at_level(logging.WARNING, logger="envmap"):
        write_image(tmp_path / "a.png", px)
    assert "30 of 60 colour values (50.00%)" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="envmap"):
        write_image(tmp_path / "b.png", np.clip(px, 0, 1))
    assert "clip" not in caplog.text
