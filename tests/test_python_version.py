"""The lowest supported Python is the one CI runs: ``requires-python``'s lower bound
(pyproject.toml), ``.python-version`` (what ``uv run`` uses, so what ``.ci/run`` tests
on), ruff's ``target-version`` and uv.lock's ``requires-python`` name the same minor
version, so they cannot drift apart."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _lower_bound(spec: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*>=\s*(\d+)\.(\d+)\s*", spec)
    assert m, f"requires-python should be a plain lower bound '>=X.Y', got {spec!r}"
    return int(m.group(1)), int(m.group(2))


def test_lowest_supported_python_is_the_one_ci_runs():
    py = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    low = _lower_bound(py["project"]["requires-python"])
    pinned = (ROOT / ".python-version").read_text(encoding="utf-8").split()[0]
    assert tuple(int(x) for x in pinned.split(".")[:2]) == low, (pinned, low)
    assert py["tool"]["ruff"]["target-version"] == f"py{low[0]}{low[1]}"
    lock = tomllib.loads((ROOT / "uv.lock").read_text(encoding="utf-8"))
    assert _lower_bound(lock["requires-python"]) == low  # `uv lock` was rerun
    assert low == (3, 11)  # the decision: tomllib (3.11+) without a tomli fallback
