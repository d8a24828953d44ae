"""``envmap shade``: the documented example scene, layers, figures, one-line errors."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import envmap
from envmap.cli import main

DOC = Path(__file__).resolve().parents[1] / "docs" / "shading.md"


def _example() -> str:
    return re.search(r"```toml\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S).group(1)


@pytest.fixture(scope="module")
def probe(tmp_path_factory):
    import probes_synth as ps

    path = tmp_path_factory.mktemp("probe") / "probe.exr"
    envmap.save(
        ps.render_probe(ps.get_scene("sky_sun"), "latlong", 32, samples_per_axis=1), str(path)
    )
    return path


def test_documented_example_renders_with_layers(tmp_path, probe, capsys):
    scene = tmp_path / "scene.toml"
    scene.write_text(_example())
    (tmp_path / "probe.exr").write_bytes(probe.read_bytes())
    out, prev = tmp_path / "out.exr", tmp_path / "out.png"
    assert main(["shade", str(scene), "-o", str(out), "--preview", str(prev)]) == 0
    img = envmap.hdr.io.read_image(str(out))[0]
    assert img.shape == (64, 96, 3) and prev.exists()
    total = sum(envmap.hdr.io.read_image(str(tmp_path / f"out.{k}.exr"))[0]
                for k in ("ambient", "diffuse", "specular", "ibl_diffuse", "ibl_specular",
                          "background"))  # fmt: skip
    np.testing.assert_allclose(total, img, rtol=1e-5, atol=1e-6)  # the layers sum up
    for k in ("diffuse", "ibl_specular", "background"):
        assert envmap.hdr.io.read_image(str(tmp_path / f"out.{k}.exr"))[0].max() > 0
    # existing outputs are kept without --force
    assert main(["shade", str(scene), "-o", str(out)]) == 1
    assert "exists" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (lambda t: t.replace('material = "gold"', 'material = "gld"'),
         "objects[0].material: unknown material 'gld'"),
        (lambda t: t.replace('kind = "point"', 'kind = "pointy"'), "lights[0].kind"),
        (lambda t: t.replace("radius = 1.0", "radius = 1.0\nradios = 2"), "objects[0]"),
        (lambda t: t.replace("exponent = 100", "exponent = 0.5"), "materials.gold"),
        (lambda t: t.replace("[camera]", "[camera]\nfov = 3"), "camera"),
        (lambda t: t + "\n[[objects]\n", "not a valid scene file"),
    ],
)  # fmt: skip
def test_bad_scene_entries_are_one_line_errors(tmp_path, probe, capsys, edit, needle):
    scene = tmp_path / "scene.toml"
    scene.write_text(edit(_example()))
    out = tmp_path / "o.exr"
    code = main(["shade", str(scene), "-o", str(out), "--env", str(probe)])
    err = capsys.readouterr().err
    assert code == 1
    assert needle in err and "scene.toml" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_figure_and_usage_errors(tmp_path, capsys):
    out = tmp_path / "grid.exr"
    assert main(["shade", "--figure", "phong-grid", "--size", "16", "-o", str(out)]) == 0
    img = envmap.hdr.io.read_image(str(out))[0]
    assert img.shape == (48, 48, 3)
    # the k_D = k_S = 0 sphere (top left) shows only the ambient C_A k_A C_D
    from envmap.shading.figures import C_D

    np.testing.assert_allclose(img[8, 8], 0.2 * 0.5 * np.array(C_D), rtol=1e-5)
    assert main(["shade", "--figure", "phong-grd", "-o", str(out)]) == 2
    assert "did you mean" in capsys.readouterr().err
    assert main(["shade", "-o", str(out)]) == 2


def test_chain_option_and_mesh_object(tmp_path, probe, capsys):
    """--chain reuses a saved chain (same image as prefiltering that map in-process,
    sun not split); a mesh object loads from an OBJ next to the scene file."""
    trimesh = pytest.importorskip("trimesh")
    from envmap.prefilter import build_mipchain, save_mipchain

    em = envmap.load(str(probe))
    chain = build_mipchain(em, "phong", size=16)
    save_mipchain(chain, tmp_path / "chain")
    trimesh.creation.icosphere(2, radius=0.5).export(tmp_path / "ball.obj")
    text = _example().replace(
        "[[lights]]",
        '[[objects]]\nshape = "mesh"\npath = "ball.obj"\ntranslate = [1.6, -0.5, 0.5]\n'
        'material = "gold"\n\n[[lights]]',
        1,
    )
    scene = tmp_path / "scene.toml"
    scene.write_text(text)
    out = tmp_path / "c.exr"
    args = ["shade", str(scene), "-o", str(out), "--env", str(probe), "--no-layers"]
    assert main([*args, "--chain", str(tmp_path / "chain")]) == 0, capsys.readouterr().err
    a = envmap.hdr.io.read_image(str(out))[0]
    assert not (tmp_path / "c.ibl_specular.exr").exists()
    from envmap.shading import load_shading_scene, render

    sc, opts = load_shading_scene(scene, env=em, chain=chain)
    b = render(sc, terms=opts["terms"]).image
    np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7)
    assert sc.environment.sun is None and len(sc.shapes) == 3


def test_image_texture_and_bump_paths_are_relative_to_the_scene(tmp_path, capsys):
    from envmap.hdr.io import write_image

    tex = np.zeros((8, 8, 3), np.float32)
    tex[..., 1] = 1.0  # pure green
    write_image(str(tmp_path / "green.png"), tex)
    write_image(str(tmp_path / "h.png"), np.random.default_rng(0).random((8, 8, 1)))
    text = _example().replace(
        'texture = { kind = "checker", scale = 0.5, colors = [[0.8, 0.8, 0.8], [0.2, 0.2, 0.2]] }',
        'texture = { kind = "image", path = "green.png" }\nbump = { path = "h.png", scale = 0.01 }',
    )
    text = text[: text.index("[environment]")] + text[text.index("[render]") :]
    scene = tmp_path / "scene.toml"
    scene.write_text(text)
    out = tmp_path / "t.exr"
    assert main(["shade", str(scene), "-o", str(out)]) == 0, capsys.readouterr().err
    floor = envmap.hdr.io.read_image(str(tmp_path / "t.diffuse.exr"))[0][-4:]  # bottom rows
    assert floor[..., 1].mean() > 0 and floor[..., 0].max() == 0 and floor[..., 2].max() == 0
    bad = text.replace("green.png", "missing.png")
    scene.write_text(bad)
    assert main(["shade", str(scene), "-o", str(tmp_path / "u.exr")]) == 1
    err = capsys.readouterr().err
    assert "materials.floor.texture" in err and "missing.png" in err


def test_specular_integral_option_reaches_the_renderer(tmp_path, probe, capsys):
    """--specular-integral exact overrides the scene file's environment (same IBL
    specular layer as the API with specular_integral="exact", and not the chain's);
    a bad name is a one-line usage error (exit 2)."""
    from envmap.shading import load_shading_scene, render

    scene = tmp_path / "scene.toml"
    scene.write_text(_example().replace("exponent = 100", "exponent = 4"))  # a wide lobe
    (tmp_path / "probe.exr").write_bytes(probe.read_bytes())
    out = tmp_path / "x.exr"
    assert main(["shade", str(scene), "-o", str(out), "--specular-integral", "exact"]) == 0
    got = envmap.hdr.io.read_image(str(tmp_path / "x.ibl_specular.exr"))[0]
    layer = {}
    for how in ("exact", "chain"):
        sc, opts = load_shading_scene(scene, specular_integral=how)
        assert sc.environment.specular_integral == how
        layer[how] = render(sc, terms=opts["terms"]).layers["ibl_specular"]
    # the same computation written to a float32 EXR: equal to float32 rounding
    np.testing.assert_allclose(got, layer["exact"], rtol=1e-6, atol=1e-7)
    # and the option matters: the h = 4 lobes cross the sphere's horizon, where the
    # chain adds light from below it (measured: the layers differ by up to 5.0e-2 of the
    # chain layer's peak; 2.2e-3 at the example's h = 100); bound 1e-2
    assert np.abs(layer["exact"] - layer["chain"]).max() > 1e-2 * layer["chain"].max()
    capsys.readouterr()
    assert main(["shade", str(scene), "-o", str(out), "--specular-integral", "exakt"]) == 2
    err = capsys.readouterr().err
    assert "did you mean" in err and "exact" in err
