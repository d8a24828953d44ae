"""The benchmark suite keeps working (``envmap bench --tiny``: every section, every
output) and its numeric helpers are right.  Timings are never asserted."""

from __future__ import annotations

import csv
import itertools
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from envmap.bench import ORDER, SECTIONS, pareto_front, power_law
from envmap.bench.core import md_table
from envmap.cli import main

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    # charts are drawn in test_charts (matplotlib costs ~0.4 s a chart)
    assert main(["bench", "--tiny", "--no-charts", "--out", str(out)]) == 0
    return out, json.loads((out / "bench.json").read_text())


def test_sections_registered_in_order():
    assert SECTIONS.names() == list(ORDER)
    assert set(ORDER) == {
        "conversions",
        "prefilter",
        "irradiance",
        "shading",
        "planner",
        "scaling",
        "stability",
    }


@pytest.mark.slow  # the whole tiny suite: ~30-40 s, every section
def test_tiny_run_writes_every_output(tiny):
    out, rec = tiny
    assert list(rec["sections"]) == list(ORDER)
    assert rec["command_line"] == f"envmap bench --tiny --out {out}"  # --no-charts not recorded
    m = rec["machine"]
    assert m["cpu_model"] and m["cpu_count"] >= 1 and m["numpy_blas"]["source"]
    assert m["libraries"]["numpy"] == np.__version__
    for sec in rec["sections"].values():
        assert sec["rows"], sec
        assert sec["charts"]  # every section declares its charts
    assert not list(out.glob("*.png"))
    rows = list(csv.DictReader((out / "bench.csv").open(encoding="utf-8")))
    assert len(rows) == sum(len(s["rows"]) for s in rec["sections"].values())
    md = (out / "bench.md").read_text(encoding="utf-8")
    assert all(f"## {name}" in md for name in ORDER)
    assert not list(out.glob(".*tmp*"))  # no temporary files left behind


def test_charts(tmp_path):
    # one section (the cheapest, 1.5 s): the chart path is the same for every section
    assert main(["bench", "--tiny", "--sections", "planner", "--out", str(tmp_path)]) == 0
    rec = json.loads((tmp_path / "bench.json").read_text())
    names = [c for s in rec["sections"].values() for c in s["charts"]]
    assert names == ["planner_tolerance"]
    for name in names:
        assert (tmp_path / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# where the baseline is itself a measured row of the same run: section → (key of the
# rows that share a baseline, predicate picking the baseline row among them)
BASELINE_ROWS = {
    "prefilter": (lambda r: r["level"], lambda r: r["method"] == "brute"),
    "shading": (lambda r: (r["h"], r["baseline"]),
                lambda r: r["method"] == ("brute" if "brute" in r["baseline"] else "auto N0=4")),
    "planner": (lambda r: 0, lambda r: r["method"] == "brute (full source)"),
    "scaling": (lambda r: r["case"], lambda r: r["baseline"] == f"same case at N={r['N']}"),
}  # fmt: skip


@pytest.mark.slow  # the whole tiny suite: ~30-40 s, every section
def test_every_timing_has_a_same_run_baseline(tiny):
    """Every timed row names a baseline with a positive time; where the baseline is a
    row of the same run (brute of the same level, same h, the full-source brute chain,
    the smallest N of the case), ``baseline_s`` is that row's own ``time_s`` and the
    ratio is taken to it — checked against that row, not against the row's own fields.
    Elsewhere (cv2.remap, brute Ē: timed beside the rows, not rows themselves) the rows
    of one job share one baseline measurement."""
    _, rec = tiny
    for name in ("conversions", "prefilter", "irradiance", "shading", "planner", "scaling"):
        rows = [r for r in rec["sections"][name]["rows"]
                if "time_s" in r and not r.get("method", "").startswith("py360")]  # fmt: skip
        assert rows, name
        for r in rows:
            assert r["time_s"] > 0 and r["baseline_s"] > 0 and r["baseline"], (name, r)
        if name in BASELINE_ROWS:
            key, is_base = BASELINE_ROWS[name]
            groups: dict = {}
            for r in rows:
                groups.setdefault(key(r), []).append(r)
            for k, grp in groups.items():
                base = [r for r in grp if is_base(r)]
                assert len(base) == 1, (name, k, len(base))
                for r in grp:
                    assert r["baseline_s"] == base[0]["time_s"], (name, r)
                    assert r["ratio"] == pytest.approx(r["time_s"] / base[0]["time_s"])
        else:
            job = (lambda r: (r["pair"], r["size"])) if name == "conversions" else (
                lambda r: r["scene"])  # fmt: skip
            shared: dict = {}
            for r in rows:
                assert shared.setdefault(job(r), r["baseline_s"]) == r["baseline_s"], (name, r)


@pytest.mark.slow  # the whole tiny suite: ~30-40 s, every section
def test_errors_are_against_ground_truth(tiny):
    _, rec = tiny
    s = rec["sections"]
    # the bilinear conversion is the same work as the cv2.remap baseline and its error
    # against the analytic texel averages is bounded even at 1/8 size (hard-edged sun)
    bil = [r for r in s["conversions"]["rows"] if r.get("method") == "bilinear"]
    assert bil and all(0 < r["error"] < 1.0 for r in bil)
    # brute on the input itself is the reference: error exactly 0 at level 0
    lv0 = next(r for r in s["prefilter"]["rows"] if r["level"] == 0 and r["method"] == "brute")
    assert lv0["source_size"] == 8 and lv0["error"] == 0.0
    # exactly one planner choice per level
    levels = {r["level"] for r in s["prefilter"]["rows"]}
    for lv in levels:
        assert sum(r["chosen"] for r in s["prefilter"]["rows"] if r["level"] == lv) == 1


def test_irradiance_section_runs_on_the_checkouts_real_probes(tiny):
    """From a checkout the irradiance section's default real probes are the shipped
    tests/data/probes (quick and tiny modes keep the first one)."""
    from envmap.bench.irradiance import default_probe_paths

    names = [Path(p).name for p in default_probe_paths()]
    assert names == ["apartment.exr", "dawn.exr", "esplanade.exr"]
    assert all(Path(p).parent == ROOT / "tests" / "data" / "probes" for p in default_probe_paths())
    _, rec = tiny
    scenes = {r["scene"] for r in rec["sections"]["irradiance"]["rows"]}
    assert "apartment" in scenes and "dawn" not in scenes, scenes


def test_pareto_front_against_brute_force():
    rng = np.random.default_rng(0)
    pts = [tuple(p) for p in rng.uniform(0.01, 1.0, (40, 2))]
    front = pareto_front(pts)
    dominated = {
        p for p, q in itertools.permutations(pts, 2) if q[0] <= p[0] and q[1] <= p[1] and q != p
    }
    assert sorted(front) == sorted(p for p in pts if p not in dominated)
    assert pareto_front([(1.0, float("nan")), (0.0, 1.0), (2.0, 3.0)]) == [(2.0, 3.0)]


def test_power_law_recovers_the_exponent():
    n = [10.0, 100.0, 1000.0]
    assert power_law(n, [3.0 * x**1.5 for x in n]) == pytest.approx(1.5)


def test_md_table():
    t = md_table(["a", "b"], [[1, 0.123456], ["x", float("nan")]])
    assert t.splitlines() == ["| a | b |", "|---|---|", "| 1 | 0.123 |", "| x | — |"]


def test_bad_usage_exits_2(tmp_path):
    assert main(["bench", "--tiny", "--sections", "nope", "--out", str(tmp_path)]) == 2
    assert main(["bench", "--tiny", "--repeats", "0", "--out", str(tmp_path)]) == 2
    missing = str(tmp_path / "none.exr")
    assert main(["bench", "--tiny", "--probe", missing, "--out", str(tmp_path)]) == 1
    assert not list(tmp_path.iterdir())  # nothing written


@pytest.mark.slow  # two interpreters and two tiny benchmark runs: ~10 s
def test_scripts_run(tmp_path):
    for script, extra, made in (
        ("bench_suite.py", ["--sections", "planner", "--no-charts"], "bench.json"),
        ("bench_prefilter.py", [], "bench_prefilter.json"),
    ):
        r = subprocess.run(
            [
                sys.executable,
                str(ROOT / "benchmarks" / script),
                "--tiny",
                "--out",
                str(tmp_path),
                *extra,
            ],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=ROOT,
        )
        assert r.returncode == 0, r.stderr
        assert json.loads((tmp_path / made).read_text())["machine"]["cpu_count"] >= 1
    assert (tmp_path / "bench_prefilter.png").read_bytes()[:4] == b"\x89PNG"
