"""Running a batch on Dask distributed (``--dask ADDRESS`` or ``--dask local``).

The same jobs (:func:`envmap.batch.job.execute`) run as Dask tasks; the workers write
the outputs and the manifest records to the output folder themselves, so it must be a
path every worker sees (a shared file system) with the same name.  The client keeps the
lock of the output folder, applies the same memory budget to the tasks it has in flight
(:class:`~envmap.batch.runner.MemoryScheduler`, at most one task per worker thread) and
writes the report: same report, same resumability, byte-identical outputs as the process
pool.

Dask is an optional dependency (``dask[distributed]``), imported only here.
"""

from __future__ import annotations

import dataclasses
import logging
import os
from collections import deque
from collections.abc import Callable
from typing import Any

from ..errors import UsageError
from .job import Job, Result, execute

__all__ = ["run_dask"]


def _distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise UsageError(
            "--dask needs the optional dependency dask[distributed] "
            "(pip install 'dask[distributed]')"
        ) from None
    return distributed


def _connect(address: str, n_workers: int) -> tuple[Any, Any]:
    dist = _distributed()
    if address == "local":
        cluster = dist.LocalCluster(
            n_workers=max(1, n_workers),
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
        return dist.Client(cluster), cluster
    try:
        return dist.Client(address, timeout="20s"), None
    except (OSError, TimeoutError, ValueError) as e:
        msg = " ".join(str(e).split())
        raise UsageError(f"--dask {address}: cannot connect to the scheduler: {msg}") from None


def _crashed(job: Job, e: BaseException) -> Result:
    why = " ".join(str(e).split()) or type(e).__name__
    return Result(
        job.input,
        "failed",
        predicted_bytes=job.footprint,
        error=f"{job.input}: the Dask task failed ({type(e).__name__}: {why})",
    )


def run_dask(
    jobs: list[Job], sched: Any, address: str, n_workers: int, done: Callable[[Job, Result], None]
) -> None:
    """Run ``jobs`` on the cluster at ``address`` (``local``: a new LocalCluster of
    ``n_workers`` single-threaded processes); ``done(job, result)`` per finished job."""
    dist = _distributed()
    quiet = logging.getLogger("distributed")
    level = quiet.level
    quiet.setLevel(logging.ERROR)  # connection chatter is not news; failures are reported
    try:
        _run(dist, jobs, sched, address, n_workers, done)
    finally:
        quiet.setLevel(level)


def _run(
    dist: Any,
    jobs: list[Job],
    sched: Any,
    address: str,
    n_workers: int,
    done: Callable[[Job, Result], None],
) -> None:
    client, cluster = _connect(address, n_workers)
    pending = deque(jobs)
    running: dict[Any, Job] = {}
    try:
        threads = sum(client.nthreads().values()) or 1
        sched.max_jobs = max(1, threads)
        while pending or running:
            for job in sched.admit(pending):
                remote = dataclasses.replace(
                    job, input=os.path.abspath(job.input), output=os.path.abspath(job.output)
                )
                fut = client.submit(
                    execute,
                    remote,
                    pure=False,
                    key=f"envmap-batch-{job.index}-{os.getpid()}-{id(job):x}",
                )
                running[fut] = job
            finished = dist.wait(list(running), return_when="FIRST_COMPLETED").done
            for fut in finished:
                job = running.pop(fut)
                sched.release(job)
                try:
                    r = fut.result()
                    r.input = job.input
                except Exception as e:  # KilledWorker, lost connection …
                    r = _crashed(job, e)
                done(job, r)
    finally:
        for fut in running:
            fut.cancel()
        client.close()
        if cluster is not None:
            cluster.close()
