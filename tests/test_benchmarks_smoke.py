"""The benchmark script keeps working (a smoke test; timings are not asserted —
performance lives in benchmarks/, recorded in BENCHMARKS.md)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow  # a subprocess rendering 3 jobs' sources and references: ~8 s
def test_bench_convert_quick(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "bench_convert.py"),
            "--quick",
            "--repeats",
            "1",
            "--filters",
            "bilinear,area",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr
    data = json.loads((tmp_path / "bench_convert.json").read_text())
    rows = data["results"]
    assert len(rows) == 6  # 3 jobs × 2 filters
    assert data["machine"] and data["command_line"]
    for row in rows:
        assert row["ratio_second_remap"] > 0 and row["ratio_first_remap"] > 0
        # the error against the analytic probe (2² / 3² samples per texel, hard sun edge) is
        # finite and small even at quick sizes: measured 0.086 … 0.176; bound 0.22
        assert 0 < row["e_rel_luminance"] < 0.22
        if row["filter"] == "bilinear":
            assert row["remap_matches_convert"]  # the baseline is the same computation


#: every other benchmark script at its ``--quick`` size (measured 3–9 s each here;
#: bench_export 3 s CPU, 10–12 s wall at load 10);
#: ``bench_sh.py --quick`` (~40 s: it times 2048×1024 projections) is covered by the same
#: code paths in tests/test_sh.py and is left to the benchmark run itself
QUICK_SCRIPTS = ("bench_chain", "bench_shade", "bench_synth", "bench_flux", "bench_spatial",
                 "bench_export")  # fmt: skip


@pytest.mark.slow  # one interpreter and one quick benchmark run each: 3–9 s
@pytest.mark.parametrize("script", QUICK_SCRIPTS)
def test_benchmark_script_quick_runs(tmp_path, script):
    """A renamed API, a moved probe or a broken import fails here, not in the next
    benchmark session: the script exits 0 and writes its JSON with machine info and at
    least one result row."""
    r = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / f"{script}.py"), "--quick", "--out",
         str(tmp_path)],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    data = json.loads((tmp_path / f"{script}.json").read_text())
    assert data["machine"]
    assert len(data["results"]) >= 1
