"""``envmap preview`` and :func:`envmap.hdr.tonemap.write_preview`; ``envmap info``'s
statistics."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from PIL import Image

import envmap
import probes_synth as ps
from envmap import EnvMap
from envmap.cli import main
from envmap.errors import OutputFileError, UsageError
from envmap.hdr.tonemap import to_srgb8, tonemap, write_preview


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _codes(path) -> np.ndarray:
    """Pixel codes as stored, read by Pillow (independent of envmap's readers)."""
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


@pytest.fixture(scope="module")
def latlong_exr(tmp_path_factory):
    em = ps.render(ps.DEFAULT_PROBE, "latlong", 32, samples_per_axis=2)
    path = tmp_path_factory.mktemp("preview") / "probe.exr"
    envmap.save(em, path)
    return path, envmap.load(path)


def test_preview_latlong_png(latlong_exr, tmp_path, capsys):
    path, em = latlong_exr
    out = tmp_path / "p.png"
    code, stdout, _ = run(
        ["preview", path, out, "--exposure", "-1", "--tonemap", "reinhard"], capsys
    )
    assert code == 0 and "p.png" in stdout
    codes = _codes(out)
    assert codes.shape == (32, 64, 3)  # the lat-long as it is
    # exactly the tone-mapped, sRGB-encoded pixels
    expect = to_srgb8(tonemap(em, "reinhard", exposure=-1.0))
    np.testing.assert_array_equal(codes, expect)
    assert not os.path.exists(str(out) + ".envmap.json")  # a preview has no sidecar


def test_preview_cube_is_a_cross(tmp_path, capsys):
    n = 8
    faces = np.zeros((6, n, n, 3))
    for f in range(6):
        faces[f] = 0.1 * (f + 1)  # each face its own grey
    path = tmp_path / "cube.exr"
    envmap.save(EnvMap(faces, "cubemap"), path)  # written as hstrip
    out = tmp_path / "cube.png"
    assert run(["preview", path, out, "--tonemap", "clamp"], capsys)[0] == 0
    codes = _codes(out)
    assert codes.shape == (3 * n, 4 * n, 3)  # hcross 4N × 3N
    # hcross seen from the centre (docs/conventions.md §2.2.1), cells (column, row):
    # +Y (1,0); +X (0,1) +Z (1,1) −X (2,1) −Z (3,1); −Y (1,2) — −X right of +Z
    cells = {2: (1, 0), 0: (0, 1), 4: (1, 1), 1: (2, 1), 5: (3, 1), 3: (1, 2)}
    for f, (c, r) in cells.items():
        block = codes[r * n : (r + 1) * n, c * n : (c + 1) * n]
        assert np.all(block == to_srgb8(0.1 * (f + 1))), f
    assert np.all(codes[0:n, 0:n] == 0)  # unused cell: black


def test_write_preview_jpeg_and_layout(tmp_path):
    em = ps.render(ps.DEFAULT_PROBE, "cubemap", 8, samples_per_axis=1)
    out = write_preview(em, tmp_path / "c.jpg", layout="vstrip")
    with Image.open(out) as im:
        assert im.size == (8, 48) and im.format == "JPEG"
    with pytest.raises(UsageError, match="PNG or JPEG"):
        write_preview(em, tmp_path / "c.exr")
    with pytest.raises(UsageError, match="layout applies to cube maps"):
        write_preview(
            ps.render(ps.DEFAULT_PROBE, "latlong", 8, samples_per_axis=1),
            tmp_path / "l.png",
            layout="hcross",
        )


def test_preview_exposure_equals_scaled_map(latlong_exr, tmp_path, capsys):
    path, em = latlong_exr
    brighter = tmp_path / "x2.exr"
    envmap.save(em.with_pixels(em.pixels * 2.0), brighter)
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    assert run(["preview", path, a, "--exposure", "1"], capsys)[0] == 0
    assert run(["preview", brighter, b], capsys)[0] == 0
    np.testing.assert_array_equal(_codes(a), _codes(b))


def test_preview_unknown_tonemap_is_usage_error(latlong_exr, tmp_path, capsys):
    path, _ = latlong_exr
    out = tmp_path / "p.png"
    code, _, err = run(["preview", path, out, "--tonemap", "reinhart"], capsys)
    assert code == 2 and "did you mean 'reinhard'" in err
    assert not out.exists()
    code, _, err = run(["preview", path, tmp_path / "p.exr"], capsys)
    assert code == 2 and "PNG or JPEG" in err


def test_preview_bad_input_leaves_nothing(tmp_path, capsys):
    bad = tmp_path / "bad.exr"
    bad.write_bytes(b"not an exr at all" * 10)
    out = tmp_path / "p.png"
    code, _, err = run(["preview", bad, out], capsys)
    assert code == 1 and "bad.exr" in err and "Traceback" not in err
    assert sorted(os.listdir(tmp_path)) == ["bad.exr"]  # no output, no temporary file


def test_preview_refuses_to_overwrite(latlong_exr, tmp_path, capsys):
    path, em = latlong_exr
    out = tmp_path / "p.png"
    out.write_bytes(b"keep me")
    code, _, err = run(["preview", path, out], capsys)
    assert code == 1 and "--force" in err
    assert out.read_bytes() == b"keep me"
    assert run(["preview", path, out, "--force"], capsys)[0] == 0
    assert _codes(out).shape == (32, 64, 3)
    with pytest.raises(OutputFileError, match="input"):  # never the map's own file
        write_preview(envmap.load(path).with_meta(source=str(out)), out, force=True)


def test_info_reports_statistics_and_sun(tmp_path, capsys):
    scene = ps.get_scene("sky_sun")
    em = ps.render_probe(scene, "latlong", 64, samples_per_axis=1)
    path = tmp_path / "sky.exr"
    envmap.save(em, path)
    code, out, _ = run(["info", path, "--json"], capsys)
    assert code == 0
    info = json.loads(out)
    for key in ("channel_mean", "channel_min", "channel_max", "flux_luminance", "dynamic_range"):
        assert key in info
    assert set(info["luminance"]["percentiles"]) == {"p1", "p50", "p99", "p99.9"}
    sun = info["sun"]
    cos = float(np.dot(sun["direction"], scene.sun.direction))
    # measured 0.97° off (half a texel is 1.41°); bound 1.2°
    assert np.degrees(np.arccos(min(cos, 1.0))) < 1.2
    # analytic 0.430 (sun L Ω over sun + sky, see test_stats); measured 0.4302
    assert abs(sun["flux_share"] - 0.430) < 0.003
    code, out, _ = run(["info", path, "--no-sun", "--json"], capsys)
    assert json.loads(out)["sun"] is None
    code, out, _ = run(["info", path], capsys)
    assert code == 0 and "sun          direction" in out and "percentiles" in out
