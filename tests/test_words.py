"""Words the user sees (issue 16): readable ``help``/``repr`` for the package callable
and the registries, and subcommand ``--help`` lists only where the options take them."""

from __future__ import annotations

import inspect
import pydoc

import pytest

import envmap
from envmap.cli import build_parser


def _subparsers():
    p = build_parser()
    return next(a for a in p._actions if a.dest == "command").choices


def test_prefilter_help_shows_the_call_signature():
    sig = inspect.signature(envmap.prefilter)
    # the parameters a user passes, in build_mipchain's order, plus the value policy
    assert list(sig.parameters)[:3] == ["em", "lobe", "levels"]
    assert sig.parameters["negative"].default == "clamp"
    text = pydoc.render_doc(envmap.prefilter, renderer=pydoc.plaintext)
    head = text[: text.index("Package contents")]
    assert "envmap.prefilter(em" in head and "negative" in head


def test_registry_repr_names_its_entries():
    r = repr(envmap.FILTERS)
    assert "object at" not in r
    for name in ("nearest", "bilinear", "bicubic", "area"):
        assert name in r


@pytest.mark.parametrize(
    "cmd, projections, filters",
    [("convert", True, True), ("bench", False, False), ("merge", False, False)],
)
def test_epilog_lists_only_what_the_command_takes(cmd, projections, filters):
    epilog = _subparsers()[cmd].epilog or ""
    assert ("projections:" in epilog) is projections
    assert ("filters:" in epilog) is filters


def _err(argv, capsys) -> tuple[int, str]:
    from envmap.cli import main

    rc = main(argv)
    return rc, capsys.readouterr().err


def test_cli_errors_name_options_not_keyword_arguments(tmp_path, capsys):
    import numpy as np

    from envmap.hdr.formats import write_image

    sq = tmp_path / "sq.exr"
    write_image(sq, np.ones((8, 8, 3), np.float32))
    rc, err = _err(["convert", str(sq), str(tmp_path / "o.exr"), "--to", "latlong"], capsys)
    assert rc == 2 and "--from mirror_ball" in err and "projection=" not in err
    ll = tmp_path / "ll.exr"
    write_image(ll, np.ones((8, 16, 3), np.float32))
    out = tmp_path / "exists.exr"
    out.write_bytes(b"x")
    rc, err = _err(["convert", str(ll), str(out), "--to", "octahedral"], capsys)
    assert rc == 1 and "use --force" in err and "force=True" not in err
    # the library keeps its own words
    with pytest.raises(envmap.errors.OutputFileError, match="force=True"):
        envmap.save(envmap.load(ll), out)


@pytest.mark.parametrize(
    "argv, hint",
    [(["convrt", "a", "b"], "did you mean 'convert'?"),
     (["synth", "rom", "o.exr", "--to", "latlong"], "did you mean 'room'?")],
)  # fmt: skip
def test_did_you_mean_for_subcommands_and_scenes(argv, hint, capsys):
    rc, err = _err(argv, capsys)
    assert rc == 2 and hint in err and err.count("\n") == 1
