"""Running a batch: planning, the memory-bounded scheduler and the process pool.

:func:`run_batch` turns a :class:`~envmap.batch.spec.BatchSpec` into jobs (deterministic
output names, predicted footprints), takes the output folder's lock, removes temporary
files an interrupted run left, runs the jobs (a process pool, this process, or Dask:
:mod:`envmap.batch.dask_runner`) and writes the JSON report atomically.

Memory budget: :class:`MemoryScheduler` starts jobs in input order while fewer than
``jobs`` run and the predicted footprints plus one :data:`~envmap.batch.footprint.
WORKER_OVERHEAD` per running job fit in ``max_memory``; the next job waits for running
ones to finish (strict FIFO, so a large job is never starved by small ones).  A job whose
predicted footprint plus one overhead alone exceeds the budget is **refused** (reported
as failed with the numbers, before any pixel is read): running it alone could still take
the machine down, and the budget is what the machine can afford.

A worker that dies (a crashing decoder, the OOM killer) breaks the pool: the jobs that
were in flight are retried one at a time in a fresh pool, and the one that kills its
worker again is reported as failed; the others continue.
"""

from __future__ import annotations

import os
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from ..errors import UsageError
from .footprint import WORKER_OVERHEAD, predict, read_header
from .job import Job, Result, execute
from .report import Report
from .spec import BatchSpec

__all__ = ["MemoryScheduler", "plan_jobs", "run_batch"]


def _gib(n: float) -> str:
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30)):
        if n >= scale / 4:
            return f"{n / scale:.3g} {unit}"
    return f"{n / 2**20:.3g} MiB"


class MemoryScheduler:
    """Which jobs may start now, given the running ones (pure bookkeeping).

    Parameters
    ----------
    budget : int
        Bytes for all running jobs (footprint + ``overhead`` each).
    max_jobs : int
        At most this many run at once.
    overhead : int
        Fixed bytes per running job (its worker's interpreter and libraries).
    """

    def __init__(self, budget: int, max_jobs: int, overhead: int = WORKER_OVERHEAD) -> None:
        if max_jobs < 1:
            raise UsageError(f"max_jobs must be ≥ 1, got {max_jobs}")
        self.budget, self.max_jobs, self.overhead = int(budget), int(max_jobs), int(overhead)
        self.running: dict[int, int] = {}  # job index → cost
        self.exclusive = False

    def cost(self, footprint: int) -> int:
        return int(footprint) + self.overhead

    def refuses(self, footprint: int) -> bool:
        """True when the job alone would exceed the budget."""
        return self.cost(footprint) > self.budget

    @property
    def used(self) -> int:
        return sum(self.running.values())

    def admit(
        self, pending: deque[Job], alone: Callable[[Job], bool] = lambda j: False
    ) -> list[Job]:
        """Pop from the front of ``pending`` every job that may start now.

        ``alone(job)`` true: the job runs only with nothing else running, and nothing
        starts beside it.
        """
        started: list[Job] = []
        while pending and not self.exclusive and len(self.running) < self.max_jobs:
            job = pending[0]
            c = self.cost(job.footprint)
            if alone(job):
                if self.running:
                    break
                self.exclusive = True
            elif self.running and self.used + c > self.budget:
                break
            pending.popleft()
            self.running[job.index] = c
            started.append(job)
        return started

    def release(self, job: Job) -> None:
        self.running.pop(job.index, None)
        if not self.running:
            self.exclusive = False


# -------------------------------------------------------------------------------------
# Planning
# -------------------------------------------------------------------------------------
def plan_jobs(spec: BatchSpec) -> list[Job]:
    """The jobs of ``spec``, in input order, with output names and footprints.

    Raises
    ------
    UsageError
        Two inputs whose outputs would have the same name.
    """
    from .manifest import params_key
    from .steps import STEPS

    step = STEPS.get(spec.step)
    key = params_key(step.name, spec.options, spec.read)
    jobs, names = [], {}
    for i, src in enumerate(spec.inputs):
        stem = os.path.splitext(os.path.basename(src))[0]
        name = step.output_name(stem, spec.options)
        if name in names:
            raise UsageError(
                f"batch: {names[name]} and {src} would both write {name} in {spec.out}; "
                "rename one or run them into different --out folders"
            )
        names[name] = src
        try:
            fp = predict(step, read_header(src), spec.options)
        except Exception:  # unreadable header: the worker reports the reader's message
            fp = 0
        jobs.append(
            Job(
                i,
                src,
                os.path.abspath(os.path.join(spec.out, name)),
                step.name,
                dict(spec.options),
                dict(spec.read),
                key,
                spec.force,
                fp,
            )
        )
    return jobs


def _refusal(job: Job, sched: MemoryScheduler) -> Result:
    msg = (
        f"{job.input}: predicted memory {_gib(job.footprint)} for {job.step} (from the header) "
        f"plus {_gib(sched.overhead)} per worker exceeds the memory budget "
        f"{_gib(sched.budget)}; raise --max-memory or lower --size"
    )
    return Result(job.input, "failed", error=msg, predicted_bytes=job.footprint)


# -------------------------------------------------------------------------------------
# Runners
# -------------------------------------------------------------------------------------
def _mp_context():
    """``forkserver`` (workers forked from a clean, single-threaded server that has the
    heavy modules imported once: no fork of a parent holding OIIO/OpenCV threads, and no
    re-import per worker as with ``spawn``); ``spawn`` where forkserver is missing."""
    import multiprocessing

    try:
        ctx = multiprocessing.get_context("forkserver")
    except ValueError:
        return multiprocessing.get_context("spawn")
    ctx.set_forkserver_preload(["envmap.batch.job", "envmap.hdr.io", "envmap.sampling"])
    return ctx


def _worker_init(parent: int) -> None:
    """Workers ignore SIGINT: on Ctrl-C (sent to the whole process group) the parent
    alone decides, writes the report and stops them (no traceback from each worker).

    Each worker also watches the batch process ``parent`` and exits at once when it is
    gone (``kill -9`` of the parent).  A worker's parent is the forkserver, so the
    parent-death signal would not do; it holds both ends of its job queue, so it would
    wait for work forever, keeping the resource tracker — and the caller's stdout and
    stderr — open.  A temporary file it leaves carries its pid and is removed by the
    next run.
    """
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_exit_with, args=(parent,), daemon=True).start()


def _exit_with(pid: int) -> None:
    """Block until process ``pid`` ends, then end this process (exit code 1)."""
    import select

    try:
        fd = os.pidfd_open(pid)  # readable when the process ends; immune to pid reuse
    except ProcessLookupError:
        os._exit(1)
    except (AttributeError, OSError):  # no pidfd (not Linux ≥ 5.3): poll the pid
        fd = None
    if fd is not None:
        select.select([fd], [], [])
    else:
        while True:
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                break
            except OSError:
                pass
            time.sleep(0.5)
    os._exit(1)


def _pool(n_workers: int, ctx: Any) -> Any:
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(
        max_workers=n_workers, mp_context=ctx, initializer=_worker_init, initargs=(os.getpid(),)
    )


def _crashed(job: Job) -> Result:
    return Result(
        job.input,
        "failed",
        predicted_bytes=job.footprint,
        error=f"{job.input}: the worker process died while processing it (a crash "
        "in a decoder, or killed for memory)",
    )


def _run_pool(
    jobs: list[Job], sched: MemoryScheduler, n_workers: int, done: Callable[[Job, Result], None]
) -> None:
    from concurrent.futures import FIRST_COMPLETED, wait
    from concurrent.futures.process import BrokenProcessPool

    ctx = _mp_context()
    pending = deque(jobs)
    suspects: set[int] = set()
    ex = _pool(n_workers, ctx)
    running: dict[Any, Job] = {}
    try:
        while pending or running:
            for job in sched.admit(pending, lambda j: j.index in suspects):
                running[ex.submit(execute, job)] = job
            finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
            broken, retried = False, []
            for fut in finished:
                job = running.pop(fut)
                sched.release(job)
                try:
                    done(job, fut.result())
                except BrokenProcessPool:
                    broken = True
                    if job.index in suspects:  # it ran alone and killed its worker again
                        done(job, _crashed(job))
                    else:
                        suspects.add(job.index)
                        pending.appendleft(job)
                        retried.append(job)
            if broken:
                _warn_retry(retried, running.values())
                for job in list(running.values()):  # all in flight died with the pool
                    sched.release(job)
                    suspects.add(job.index)
                    pending.appendleft(job)
                running.clear()
                pending = deque(sorted(pending, key=lambda j: (j.index not in suspects, j.index)))
                ex.shutdown(wait=True, cancel_futures=True)
                ex = _pool(n_workers, ctx)
    except BaseException:
        _kill_workers(ex)
        raise
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


def _warn_retry(died: list[Job], in_flight: Any) -> None:
    """Say that a worker died and which jobs are retried (each alone, in a fresh pool)."""
    import logging

    names = [os.path.basename(j.input) for j in [*died, *in_flight]]
    logging.getLogger("envmap").warning(
        "batch: a worker process died (a crash or the OOM killer); retrying %d job(s) one "
        "at a time: %s",
        len(names),
        ", ".join(names),
    )


def _kill_workers(ex: Any) -> None:
    """Stop this pool's own worker processes now (on Ctrl-C); they are our children,
    and envmap's atomic writers leave only temporary files, removed by the next run."""
    import contextlib
    import signal

    for proc in list(getattr(ex, "_processes", {}).values() or ()):
        with contextlib.suppress(OSError, AttributeError, ValueError):
            os.kill(proc.pid, signal.SIGTERM)


def run_batch(spec: BatchSpec, *, progress_enabled: bool | None = None) -> Report:
    """Run a batch and write its report.

    Parameters
    ----------
    spec : BatchSpec
    progress_enabled : bool, optional
        Force the progress bar on/off (default: on when stdout is a terminal).

    Returns
    -------
    Report
        Also written to ``spec.report``.  Inputs not finished when the run is
        interrupted (Ctrl-C) are reported as ``interrupted``; the exception is re-raised
        after the report is written.

    Raises
    ------
    UsageError
        Bad spec, colliding output names.
    OutputFileError
        The output folder cannot be created, or another batch holds its lock.
    """
    from ..progress import progress
    from .manifest import MANIFEST_DIR, lock
    from .steps import remove_stale_temporaries

    t0 = time.perf_counter()
    jobs = plan_jobs(spec)
    runner = "dask" if spec.dask else ("inline" if spec.jobs == 0 else "pool")
    results: dict[int, Result] = {}
    with lock(spec.out):
        remove_stale_temporaries(spec.out)
        remove_stale_temporaries(os.path.join(spec.out, MANIFEST_DIR, "records"))
        sched = MemoryScheduler(spec.max_memory, max(1, spec.jobs))
        runnable = []
        for job in jobs:
            if sched.refuses(job.footprint):
                results[job.index] = _refusal(job, sched)
            else:
                runnable.append(job)
        bar = progress(
            total=len(jobs), desc=f"batch {spec.step}", unit="file", enabled=progress_enabled
        )
        bar.update(len(results))

        def done(job: Job, r: Result) -> None:
            r.predicted_bytes = job.footprint
            results[job.index] = r
            bar.update(1)
            nfail = sum(1 for x in results.values() if x.status == "failed")
            if nfail:
                bar.set_postfix(failed=nfail, refresh=False)

        try:
            if spec.dask:
                from .dask_runner import run_dask

                run_dask(runnable, sched, spec.dask, spec.jobs, done)
            elif spec.jobs == 0:
                for job in runnable:
                    done(job, execute(job))
            else:
                _run_pool(runnable, sched, min(spec.jobs, max(1, len(runnable))), done)
        except KeyboardInterrupt:
            _finish(spec, jobs, results, runner, t0)
            raise
        finally:
            bar.close()
        return _finish(spec, jobs, results, runner, t0)


def _finish(
    spec: BatchSpec, jobs: list[Job], results: dict[int, Result], runner: str, t0: float
) -> Report:
    out = tuple(
        results.get(j.index) or Result(j.input, "interrupted", predicted_bytes=j.footprint)
        for j in jobs
    )
    rep = Report(spec, out, runner, time.perf_counter() - t0)
    rep.write()
    return rep
