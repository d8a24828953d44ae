"""``--threads`` (issue 18): the CLI sets BLAS (threadpoolctl), OpenCV and envmap's own
pools to one count, by default the free cores, and puts the caller's settings back.

The counts are read back through the libraries' own readers (threadpoolctl's
``threadpool_info`` for OpenBLAS, ``cv2.getNumThreads``), in a fresh interpreter so the
test process's settings are untouched.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from envmap.threads import free_cores, usable_cores

ROOT = Path(__file__).resolve().parents[1]
PROBE = ROOT / "tests" / "data" / "probes" / "apartment.exr"


def test_free_cores_subtracts_the_rounded_load() -> None:
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert usable_cores() == n
    assert free_cores(0.0) == n
    assert free_cores(0.4) == n  # rounds to 0 busy cores
    assert free_cores(0.6) == max(1, n - 1)
    assert free_cores(n + 3.0) == 1  # never below one
    assert free_cores(float("nan")) == n


_SCRIPT = """
import json, sys
import numpy  # the caller has numpy (and its OpenBLAS) loaded; envmap.cli does not
from threadpoolctl import threadpool_info
from envmap.cli import main
def blas():
    return sorted({d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas"})
before = blas()
seen = {}
import envmap.cli.info as info
real = info.run
def spy(args):
    import cv2  # loaded inside the command, as the commands do (its own OpenBLAS)
    import scipy.linalg  # scipy's OpenBLAS
    seen["blas"] = blas()
    seen["opencv"] = cv2.getNumThreads()
    return real(args)
info.run = spy
import contextlib, io
with contextlib.redirect_stdout(io.StringIO()):
    rc = main(sys.argv[1:])
import cv2
print(json.dumps({"rc": rc, "before": before, "seen": seen, "after": blas(),
                  "opencv_after": cv2.getNumThreads()}))
"""


@pytest.mark.skipif(not PROBE.exists(), reason="test probe missing")
@pytest.mark.parametrize("where", ["before", "after"])
def test_threads_option_sets_blas_and_opencv_then_restores(where: str) -> None:
    argv = ["--threads", "1", "info", str(PROBE)]
    if where == "after":
        argv = ["info", str(PROBE), "--threads", "1"]
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    env.pop("OPENCV_FOR_THREADS_NUM", None)
    out = subprocess.run(
        [sys.executable, "-c", _SCRIPT, *argv],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["rc"] == 0
    assert r["seen"] == {"blas": [1], "opencv": 1}
    # the caller's BLAS limit is back; OpenCV (loaded inside) is back to its default
    assert r["after"] == r["before"]
    assert r["opencv_after"] == usable_cores()


_IMPORT_SPY = """
import json, os, sys
seen = {}
class Spy:  # records the load-time variable when numpy is first imported
    def find_spec(self, name, path=None, target=None):
        if name == "numpy" and "numpy" not in seen:
            seen["numpy"] = os.environ.get("OPENBLAS_NUM_THREADS")
        return None
sys.meta_path.insert(0, Spy())
import contextlib, io
from envmap.cli import main
with contextlib.redirect_stdout(io.StringIO()):
    rc = main(sys.argv[1:])
print(json.dumps({"rc": rc, "seen": seen.get("numpy"),
                  "after": os.environ.get("OPENBLAS_NUM_THREADS")}))
"""


@pytest.mark.skipif(not PROBE.exists(), reason="test probe missing")
@pytest.mark.parametrize(
    "argv",
    [
        ["--threads", "1", "sh", str(PROBE), "--json"],
        ["sh", str(PROBE), "--threads=1"],
        ["sh", str(PROBE), "--json"],  # sh's own default (THREADS = 1), not the free cores
    ],
)
def test_numpy_loads_with_the_threads_option_in_force(argv: list[str]) -> None:
    """numpy is imported while `envmap sh`'s options are parsed (a registry's values):
    its OpenBLAS must already see --threads then (it starts its threads when it loads:
    2 threads spinning cost ~0.1 s CPU of a 0.3 s command), and the variable is gone
    again after main returns.  Fails if the count is applied only after parsing."""
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", _IMPORT_SPY, *argv], capture_output=True,
                         text=True, cwd=ROOT, env=env, timeout=120)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r == {"rc": 0, "seen": "1", "after": None}
