"""A photo is not read silently as a cross or a lat-long (issue 16).

Ground truth: crops of the real probes of tests/data (4:3 and 2:1 windows of the scene:
a photo's content, no cube faces, no wrap, no poles) must warn; the probes themselves,
their crosses as envmap writes them (unused cells 0) and a lat-long read with an
explicit projection must not.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

import envmap
from envmap.hdr.formats import write_image
from envmap.layouts import faces_to_image

DATA = Path(__file__).parent / "data" / "probes"
NAMES = ("apartment", "dawn", "esplanade")


@pytest.fixture(scope="module")
def probes():
    return {n: envmap.load(DATA / f"{n}.exr") for n in NAMES}


def _load(path, caplog, **kw):
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="envmap"):
        em = envmap.load(path, **kw)
    return em, caplog.text


@pytest.mark.parametrize("name", NAMES)
def test_photo_crops_warn(name, probes, tmp_path, caplog):
    px = probes[name].pixels
    four3, two1 = tmp_path / "p43.exr", tmp_path / "p21.exr"
    write_image(four3, np.ascontiguousarray(px[40:232, 0:256]))  # 256×192
    write_image(two1, np.ascontiguousarray(px[40:168, 0:256]))  # 256×128
    em, log = _load(four3, caplog)
    # measured share 0.26 (apartment) … 0.64 (esplanade), warned above 0.1
    assert em.projection.name == "cubemap" and "unused cells are not empty" in log
    em, log = _load(two1, caplog)
    # measured seam 3.0 … 14.9 × the neighbouring-column step, pole 0.46 … 0.76
    assert em.projection.name == "latlong" and "does not wrap" in log
    _, log = _load(two1, caplog, projection="latlong")  # the user said so: no warning
    assert log == ""


@pytest.mark.parametrize("name", NAMES)
def test_probes_and_their_crosses_do_not_warn(name, probes, tmp_path, caplog):
    _, log = _load(DATA / f"{name}.exr", caplog)  # by shape; seam ≤ 1.6, pole ≤ 0.19
    assert "wrap" not in log
    faces = envmap.convert(probes[name], "cubemap", size=32).pixels
    for lay in ("hcross", "vcross"):
        f = tmp_path / f"{lay}.exr"
        write_image(f, faces_to_image(faces, lay))  # no metadata: read by its shape
        em, log = _load(f, caplog)
        assert em.projection.name == "cubemap" and "unused cells" not in log
