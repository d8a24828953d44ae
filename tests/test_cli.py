"""The ``envmap`` CLI: commands, outputs, exit codes and one-line errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import envmap
from envmap.cli import main


@pytest.fixture(scope="module")
def probe_file(tmp_path_factory):
    from conftest import rendered

    d = tmp_path_factory.mktemp("cli")
    path = d / "probe.exr"
    envmap.save(rendered("probe", "latlong", 64, 4), str(path))
    return path


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith("envmap: error: ")
    return lines[0]


def test_help_lists_registries(capsys):
    code, out, _ = run(["--help"], capsys)
    assert code == 0
    for name in envmap.projections.names() + envmap.FILTERS.names():
        assert name in out
    code, out, _ = run(["convert", "--help"], capsys)
    assert code == 0
    for name in envmap.projections.names() + envmap.FILTERS.names():
        assert name in out
    assert "hstrip" in out and "openexr" in out


@pytest.mark.parametrize("ext", ["exr", "png", "hdr", "tif"])
def test_layout_hstrip_writes_exactly_6n_by_n(probe_file, tmp_path, capsys, ext):
    out = tmp_path / f"cube.{ext}"
    code, stdout, err = run(
        ["convert", probe_file, out, "--to", "cubemap", "--size", 16, "--layout", "hstrip"], capsys
    )
    assert code == 0, err
    px, _ = envmap.hdr.io.read_image(str(out))
    assert px.shape[:2] == (16, 96)
    # texel-centre content equal to the API's conversion, face by face
    api = envmap.convert(envmap.load(str(probe_file)), "cubemap", size=16)
    # the strip shows the faces as seen from the centre: slots +X −X +Y −Y +Z −Z hold
    # faces −X +X +Y −Y +Z −Z flipped left↔right (docs/conventions.md §2.2.1)
    ref = np.concatenate([api.pixels[f, :, ::-1, :3] for f in (1, 0, 2, 3, 4, 5)], axis=1)
    # float formats exact; RGBE's shared exponent: ≤ 1 % of the pixel's largest channel;
    # 8-bit sRGB: ≤ 0.02 absolute on [0, 1] (half a code step is ≤ 0.0078 after decoding)
    tol = {"exr": 1e-6, "tif": 1e-6, "hdr": 0.01, "png": 0.02}[ext]
    scale = np.maximum(np.abs(ref).max(axis=-1, keepdims=True), 1.0 if ext == "png" else 1e-3)
    clipped = np.clip(ref, 0, 1) if ext == "png" else ref
    assert np.max(np.abs(px[..., :3] - clipped) / scale) <= tol


def test_convert_round_trip_and_info_json(probe_file, tmp_path, capsys):
    cube = tmp_path / "cube.exr"
    back = tmp_path / "back.exr"
    assert (
        run(["convert", probe_file, cube, "--to", "cubemap", "--layout", "hcross"], capsys)[0] == 0
    )
    assert run(["convert", cube, back, "--to", "latlong", "--size", 64], capsys)[0] == 0
    code, out, _ = run(["info", back, "--json"], capsys)
    assert code == 0
    info = json.loads(out)
    assert info["projection"] == "latlong" and info["shape"] == [64, 128]
    assert abs(info["solid_angle_sum_over_4pi"] - 1) < 1e-9
    src = envmap.load(str(probe_file))
    assert np.allclose(info["flux"], src.flux()[:3], rtol=0.005)  # flux kept within 0.5 %
    code, out, _ = run(["info", cube], capsys)
    assert code == 0 and "cubemap" in out and "hcross" in out and "stops" in out


def test_rotate_and_filter_options(probe_file, tmp_path, capsys):
    out = tmp_path / "rot.exr"
    code, _, err = run(
        [
            "convert",
            probe_file,
            out,
            "--to",
            "latlong",
            "--size",
            32,
            "--rotate",
            "90,0,0",
            "--filter",
            "nearest",
        ],
        capsys,
    )
    assert code == 0, err
    got = envmap.load(str(out))
    want = envmap.convert(
        envmap.load(str(probe_file)), "latlong", size=32, filter="nearest", rotation=(90, 0, 0)
    )
    assert np.array_equal(got.pixels, want.pixels)


def test_missing_input_is_exit_1(tmp_path, capsys):
    code, _, err = run(
        ["convert", tmp_path / "nope.exr", tmp_path / "o.exr", "--to", "cubemap"], capsys
    )
    assert code == 1
    assert "nope.exr" in one_line_error(err)
    assert not (tmp_path / "o.exr").exists()


@pytest.mark.parametrize("content", [b"", b"not an image at all", b"\x76\x2f\x31\x01garbage"])
def test_bad_files_are_exit_1(tmp_path, capsys, content):
    bad = tmp_path / "bad.exr"
    bad.write_bytes(content)
    code, _, err = run(["info", bad], capsys)
    assert code == 1
    assert "bad.exr" in one_line_error(err)


def test_truncated_file_is_exit_1(probe_file, tmp_path, capsys):
    data = probe_file.read_bytes()
    cut = tmp_path / "cut.exr"
    cut.write_bytes(data[: len(data) // 2])
    code, _, err = run(["convert", cut, tmp_path / "o.exr", "--to", "cubemap"], capsys)
    assert code == 1
    assert "cut.exr" in one_line_error(err)
    assert not (tmp_path / "o.exr").exists()


def test_unknown_projection_is_exit_2(probe_file, tmp_path, capsys):
    code, _, err = run(["convert", probe_file, tmp_path / "o.exr", "--to", "cubemp"], capsys)
    assert code == 2
    assert "did you mean 'cubemap'" in one_line_error(err)


def test_square_image_needs_from(tmp_path, capsys):
    sq = tmp_path / "square.exr"
    envmap.hdr.io.write_image(str(sq), np.ones((16, 16, 3), np.float32))
    code, _, err = run(["convert", sq, tmp_path / "o.exr", "--to", "latlong"], capsys)
    assert code == 2
    line = one_line_error(err)
    assert "--from" in line and "mirror_ball" in line and "square.exr" in line
    code, _, err = run(
        [
            "convert",
            sq,
            tmp_path / "o.exr",
            "--to",
            "latlong",
            "--from",
            "mirror_ball",
            "--size",
            8,
        ],
        capsys,
    )
    assert code == 0, err


def test_wrong_aspect_for_stated_projection_is_exit_1(probe_file, tmp_path, capsys):
    code, _, err = run(
        ["convert", probe_file, tmp_path / "o.exr", "--to", "latlong", "--from", "mirror_ball"],
        capsys,
    )
    assert code == 1
    assert "probe.exr" in one_line_error(err)


def test_existing_output_needs_force_and_input_is_never_overwritten(probe_file, tmp_path, capsys):
    out = tmp_path / "o.exr"
    out.write_bytes(b"keep me")
    code, _, err = run(["convert", probe_file, out, "--to", "cubemap", "--size", 8], capsys)
    assert code != 0 and "--force" in one_line_error(err)
    assert out.read_bytes() == b"keep me"
    assert (
        run(["convert", probe_file, out, "--to", "cubemap", "--size", 8, "--force"], capsys)[0] == 0
    )
    before = probe_file.read_bytes()
    code, _, err = run(["convert", probe_file, probe_file, "--to", "latlong", "--force"], capsys)
    assert code != 0 and "probe.exr" in one_line_error(err)
    assert probe_file.read_bytes() == before
    assert sorted(os.listdir(probe_file.parent)) == ["probe.exr"]  # no temp files left


def test_bad_size_is_exit_2(probe_file, tmp_path, capsys):
    code, _, err = run(
        ["convert", probe_file, tmp_path / "o.exr", "--to", "cubemap", "--size", "0"], capsys
    )
    assert code == 2
    one_line_error(err)


def test_console_entry_point(tmp_path):
    """``python -m envmap`` runs the same CLI (the console script calls it too)."""
    r = subprocess.run(
        [sys.executable, "-m", "envmap", "--help"], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 0 and "convert" in r.stdout
    r = subprocess.run(
        [sys.executable, "-m", "envmap", "info", str(tmp_path / "x.exr")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 1 and "Traceback" not in r.stderr and "x.exr" in r.stderr


@pytest.mark.slow  # the demo's fixed ray-traced figure: ~7 s whatever --size
def test_demo_writes_every_projection_and_a_contact_sheet(tmp_path, capsys):
    out = tmp_path / "demo"
    code, stdout, err = run(["demo", "--out", out, "--size", 32], capsys)
    assert code == 0, err
    names = sorted(os.listdir(out))
    assert "contact_sheet.png" in names
    for p in envmap.projections.names():
        assert f"probe_{p}.exr" in names
        em = envmap.load(str(out / f"probe_{p}.exr"))
        assert em.projection.name == p
    # rerunning the demo overwrites its own outputs (the analytic scene: no ray tracing,
    # the same file names)
    before = (out / "probe_latlong.exr").stat().st_mtime_ns
    assert run(["demo", "--out", out, "--size", 16, "--scene", "patches"], capsys)[0] == 0
    assert (out / "probe_latlong.exr").stat().st_mtime_ns > before
    assert envmap.load(str(out / "probe_latlong.exr")).shape[:2] == (16, 32)


def test_info_reports_the_stored_sample_type(tmp_path, capsys):
    from conftest import rendered

    path = tmp_path / "half.exr"
    envmap.save(rendered("probe", "latlong", 16, 2), str(path), dtype="half")
    code, out, _ = run(["info", path, "--json"], capsys)
    info = json.loads(out)
    assert code == 0 and info["dtype"] == "half" and info["channels"] == 3
    # half quantisation moves the flux by < 1e-3 relative
    assert np.allclose(info["flux"], rendered("probe", "latlong", 16, 2).flux(), rtol=1e-3)


def test_synth_writes_a_probe_with_metadata(tmp_path, capsys):
    out = tmp_path / "furnace.exr"
    code, stdout, err = run(
        ["synth", "furnace", out, "--to", "octahedral", "--size", 16, "--samples-per-axis", 1],
        capsys,
    )
    assert code == 0, err
    em = envmap.load(str(out))
    assert em.projection.name == "octahedral" and em.shape == (16, 16)
    assert np.allclose(em.pixels, 1.0)  # the furnace is L ≡ 1
    assert any("synth furnace" in p for p in em.meta["provenance"])
    # a scene file, and a probe point away from the origin
    (tmp_path / "s.json").write_text('{"sky": {"kind": "constant", "rgb": [0.5, 0.5, 0.5]}}')
    code, _, err = run(
        [
            "synth",
            tmp_path / "s.json",
            tmp_path / "s.exr",
            "--to",
            "latlong",
            "--size",
            8,
            "--position",
            "1,2,3",
        ],
        capsys,
    )
    assert code == 0, err
    assert np.allclose(envmap.load(str(tmp_path / "s.exr")).pixels, 0.5)


def test_synth_errors(tmp_path, capsys):
    code, _, err = run(["synth", "nosuchscene", tmp_path / "x.exr", "--to", "latlong"], capsys)
    assert code == 2 and "nosuchscene" in one_line_error(err)
    bad = tmp_path / "bad.json"
    bad.write_text('{"sky": {"kind": "bogus"}}')
    code, _, err = run(["synth", bad, tmp_path / "x.exr", "--to", "latlong"], capsys)
    assert code == 1 and "bad.json" in one_line_error(err)
    code, _, err = run(
        ["synth", "room", tmp_path / "x.exr", "--to", "latlong", "--position", "1,2"], capsys
    )
    assert code == 2 and "X,Y,Z" in one_line_error(err)
    assert not (tmp_path / "x.exr").exists()


def test_sh_and_irradiance_commands(tmp_path, capsys):
    """A constant map L = 2: L00 = 2·√(4π) (Y00 = 1/(2√π)), the other coefficients 0, and
    Ē ≡ 2 everywhere (docs/conventions.md §4.2–4.4)."""
    src = tmp_path / "const.exr"
    envmap.save(envmap.EnvMap(np.full((32, 64, 3), 2.0, np.float32), "latlong"), str(src))
    code, out, err = run(["sh", src, "--json"], capsys)
    assert code == 0, err
    data = json.loads(out)
    c = np.array(data["coefficients"])
    assert data["order"] == 2 and c.shape == (9, 3)
    assert np.allclose(c[0], 2 * np.sqrt(4 * np.pi), rtol=1e-9)
    # texel-centre quadrature of a 32×64 grid leaves Y20 (polar axis +Z, not the grid's
    # +Y) at 5.5e-3 ≈ 4e-4 of L00; the odd bands cancel by symmetry
    assert np.all(np.abs(c[1:]) <= 1e-3 * c[0])
    assert len(data["threejs"]) == 27
    irr, js = tmp_path / "irr.exr", tmp_path / "irr.json"
    code, _, err = run(["irradiance", src, irr, "--to", "octahedral", "--size", 8,
                        "--sh-json", js], capsys)
    assert code == 0, err
    em = envmap.load(str(irr))
    assert em.projection.name == "octahedral" and np.allclose(em.pixels, 2.0, rtol=1e-3)
    assert json.loads(js.read_text())["coefficients"] == data["coefficients"]
    code, _, err = run(["sh", src, "--order", "3", "--window", "nonnegative"], capsys)
    assert code == 2 and "order 2" in one_line_error(err)
