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
