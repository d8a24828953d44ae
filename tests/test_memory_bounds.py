"""Every prefilter method bounds its memory (issue 18): the spatial method predicts the
size of its sparse kernel before building it, applies kernels too large to keep in
row blocks (the same numbers within float rounding), and refuses up front, in one line,
when even one block exceeds the memory budget (``ENVMAP_MEMORY_BUDGET``).

Ground truths: the kernel's real size (``nnz``, array bytes) for the prediction, the
cached whole-matrix product for the blocked one, and ``prefilter_brute`` (the direct
discrete integral) for both.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import envmap
from envmap.errors import UsageError
from envmap.memory import memory_budget
from envmap.prefilter import prefilter_brute
from envmap.prefilter import spatial as spm

ROOT = Path(__file__).resolve().parents[1]
PROBE = ROOT / "tests" / "data" / "probes" / "esplanade.exr"


@pytest.fixture(scope="module")
def cube():
    return envmap.load(PROBE).to("cubemap", size=16, filter="area")


@pytest.mark.parametrize("n", [2.0, 64.0])
def test_prediction_bounds_the_real_kernel(cube, n: float) -> None:
    spm.clear_cache()
    grids = spm._Grids(cube, n, cube.projection, (6, 8, 8), spm.DEFAULT_EPS)
    ker = spm.spatial_kernel(cube, n, "cubemap", 8, cache=False)
    real = ker.matrix.nnz
    predicted = grids.n_t * grids.per_row
    # an over-estimate (the cone widened by 20 % plus half a texel diagonal) that is
    # still the right size: measured 1.30× (n = 2, the hemisphere) and 1.18× (n = 64,
    # a 25° cone) the real entries; 2× leaves room for other grids' rounding
    assert real <= predicted <= 2.0 * real, (real, predicted)
    assert grids.matrix_bytes() >= 2 * spm._kernel_bytes(ker)  # blocks + stacked copy


def test_blocked_application_matches_the_matrix(cube, monkeypatch) -> None:
    n = 16.0
    spm.clear_cache()
    whole = spm.prefilter_spatial(cube, n, "cubemap", 8, source_size=16)
    spm.clear_cache()
    monkeypatch.setattr(spm, "MATRIX_BYTES", 0)  # every kernel too large to keep
    monkeypatch.setattr(spm, "_PAIRS_PER_BLOCK", 5000)  # many row blocks
    blocked = spm.prefilter_spatial(cube, n, "cubemap", 8, source_size=16)
    assert not spm._CACHE  # nothing kept
    assert "in row blocks" in blocked.meta["provenance"][-1]
    # the same sums scaled after instead of before the product: float64 rounding,
    # stored as float32 — at most ~2 float32 ulps (2.4e-7); measured 0 (bit-identical)
    ref = whole.pixels.astype(np.float64)
    rel = np.abs(blocked.pixels - ref) / np.maximum(np.abs(ref), 1e-30)
    assert rel.max() <= 2.4e-7
    # and the brute-force integral within the cut-off's bound (ε = 1e-4: the lobe mass
    # outside the cone, ε^{(n+1)/n} = 5.6e-5 relative to the peak; measured 6.8e-6)
    brute = prefilter_brute(cube, n, "cubemap", 8).pixels.astype(np.float64)
    assert np.abs(blocked.pixels - brute).max() / np.abs(brute).max() <= 1e-4 ** (17 / 16)


def test_budget_from_environment(monkeypatch) -> None:
    monkeypatch.setenv("ENVMAP_MEMORY_BUDGET", "3MiB")
    assert memory_budget() == 3 * 2**20
    monkeypatch.setenv("ENVMAP_MEMORY_BUDGET", "1.5GiB")
    assert memory_budget() == int(1.5 * 2**30)
    monkeypatch.setenv("ENVMAP_MEMORY_BUDGET", "lots")
    with pytest.raises(UsageError, match="ENVMAP_MEMORY_BUDGET"):
        memory_budget()


def test_spatial_kernel_refused_up_front(cube, monkeypatch) -> None:
    spm.clear_cache()
    monkeypatch.setenv("ENVMAP_MEMORY_BUDGET", "64KiB")
    with pytest.raises(UsageError, match=r"spatial kernel n=2 .* memory budget 0 MiB"):
        spm.spatial_kernel(cube, 2.0, "cubemap", 8, cache=False)


def test_cli_spatial_chain_refused_in_one_line(tmp_path: Path) -> None:
    out = tmp_path / "chain"
    env = {"ENVMAP_MEMORY_BUDGET": "1MiB", "PATH": "/usr/bin:/bin"}
    cmd = [sys.executable, "-m", "envmap", "prefilter", str(PROBE), str(out)]
    cmd += ["--method", "spatial", "--size", "8", "--levels", "2", "--negative", "keep"]
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT, timeout=120)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("envmap: error: "), res.stderr
    assert "memory budget 1 MiB" in lines[0] and "Traceback" not in res.stderr
    assert not out.exists()  # no partial output


@pytest.mark.parametrize("ext", ["exr", "hdr"])
def test_banded_read_returns_the_written_pixels(tmp_path: Path, monkeypatch, ext: str) -> None:
    # large scanline images are read in bands of rows (no whole-image OIIO copy); with a
    # tiny band size a small file takes the same path: it must give the written pixels
    import envmap.hdr.exr as exr

    rng = np.random.default_rng(3)
    px = rng.uniform(0.01, 50.0, size=(32, 64, 3)).astype(np.float32)
    path = tmp_path / f"p.{ext}"
    envmap.save(envmap.EnvMap(px, "latlong"), path)
    whole = envmap.load(path).pixels
    monkeypatch.setattr(exr, "_BAND_READ_BYTES", 1000)  # bands of 1 row (8·64·3 B > 1000)
    banded = envmap.load(path).pixels
    assert np.array_equal(banded, whole)  # the same decoder output, row by row
    # and the file's values (envmap writes float32 EXR: exact; RGBE keeps 8 mantissa bits
    # of the largest channel: ≤ 2^-8 of it, bound 2^-7)
    tol = 0.0 if ext == "exr" else 2.0**-7
    assert np.all(np.abs(banded - px) <= tol * px.max(axis=-1, keepdims=True))
