"""``envmap batch --dask``: the same batch on a Dask LocalCluster (2 single-threaded worker
processes, one cluster for the module) gives byte-identical outputs, the same report and
the same resumability as the process pool."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from test_batch import make_inputs

from envmap.batch import BatchSpec, run_batch
from envmap.errors import UsageError

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as c:
        yield c


def test_dask_matches_process_pool(tmp_path, cluster):
    ins = make_inputs(tmp_path / "in", 4)
    bad = tmp_path / "in" / "zz_bad.exr"
    bad.write_bytes(b"\x76\x2f\x31\x01" + b"\0" * 40)  # EXR magic, garbage header
    inputs = [*ins, str(bad)]
    opts = {"to": "cubemap", "size": 8}
    pool = run_batch(BatchSpec.create("convert", inputs, str(tmp_path / "pool"), opts, jobs=2))
    spec = BatchSpec.create(
        "convert", inputs, str(tmp_path / "dask"), opts, jobs=2, dask=cluster.scheduler_address
    )
    dask = run_batch(spec)
    assert dask.runner == "dask" and pool.runner == "pool"
    assert [r.status for r in dask.results] == [r.status for r in pool.results]
    assert [r.status for r in dask.results] == ["ok"] * 4 + ["failed"]
    assert dask.exit_code == pool.exit_code == 1
    assert str(bad) in dask.results[-1].error and "\n" not in dask.results[-1].error
    for r_pool, r_dask in zip(pool.results[:4], dask.results[:4], strict=True):
        (a,), (b,) = r_pool.outputs, r_dask.outputs
        assert Path(a).name == Path(b).name
        assert Path(a).read_bytes() == Path(b).read_bytes()
    rep = json.loads((tmp_path / "dask" / "envmap_batch_report.json").read_text())
    assert rep["runner"] == "dask" and rep["summary"]["ok"] == 4
    # resumable on the cluster too: a rerun skips every up-to-date output
    again = run_batch(spec)
    assert [r.status for r in again.results] == ["skipped"] * 4 + ["failed"]


def test_missing_dask_is_a_clear_usage_error(monkeypatch, tmp_path):
    from envmap.batch.dask_runner import _distributed

    monkeypatch.setitem(sys.modules, "distributed", None)  # import now raises ImportError
    with pytest.raises(UsageError, match=r"needs the optional dependency dask\[distributed\]"):
        _distributed()
