"""How many threads envmap's native libraries use: BLAS (OpenBLAS/MKL through
threadpoolctl), OpenCV, and envmap's own map-building pool.

With OpenBLAS left at its default (one thread per core) on a machine whose other cores
are busy, its threads spin-wait on each other and a prefilter chain runs about 4× slower
(issue 18).  The CLI therefore sets every pool to one count deliberately: ``--threads N``,
by default :func:`free_cores` (the usable cores less the 1-minute load average).

:func:`set_threads` is process-wide; :func:`limit_threads` sets the counts for a block
and restores the previous ones (the CLI's ``main`` runs each command inside it, so a
caller's process keeps its own settings); :func:`thread_settings` reports what is in
force (for benchmark rows).
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
from collections.abc import Callable, Iterator
from typing import Any

from .errors import UsageError

#: environment variables read by libraries when they load (OpenCV, OpenBLAS, OpenMP)
_LOAD_TIME_VARS = ("OPENCV_FOR_THREADS_NUM", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")
#: the count set by :func:`set_threads` (None: the usable cores)
_THREADS: int | None = None


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity; ``os.cpu_count()`` elsewhere)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def free_cores(load: float | None = None) -> int:
    """Usable cores not busy with other work: ``usable − round(load)``, at least 1.

    Parameters
    ----------
    load : float, optional
        Run-queue length to subtract (default: the 1-minute load average; 0 where the
        platform has none).
    """
    if load is None:
        try:
            load = os.getloadavg()[0]
        except (AttributeError, OSError):
            load = 0.0
    n = usable_cores()
    busy = math.floor(max(0.0, float(load)) + 0.5) if math.isfinite(load) else 0
    return max(1, min(n, n - busy))


def threads() -> int:
    """Threads envmap's own pools use: the :func:`set_threads` count, else the usable
    cores."""
    return _THREADS if _THREADS is not None else usable_cores()


def _apply(n: int | None) -> Callable[[], None]:
    """Set every pool to ``n`` threads (None: :func:`free_cores`); returns the function
    that puts back what was in force before."""
    global _THREADS
    count = free_cores() if n is None else int(n)
    if count < 1:
        raise UsageError(f"--threads must be ≥ 1, got {count}")
    saved_threads = _THREADS
    saved_env = {var: os.environ.get(var) for var in _LOAD_TIME_VARS}
    cv2 = sys.modules.get("cv2")
    saved_cv2 = cv2.getNumThreads() if cv2 is not None else None
    from threadpoolctl import ThreadpoolController, threadpool_limits

    loaded = {d["filepath"] for d in ThreadpoolController().info()}
    limiter = threadpool_limits(limits=count)  # BLAS / OpenMP libraries loaded now
    _THREADS = count
    # libraries loaded later read these when they load: OpenCV (imported on first use)
    # and the OpenBLAS copies that cv2 and scipy.linalg bring with them
    for var in _LOAD_TIME_VARS:
        os.environ[var] = str(count)
    if cv2 is not None:
        cv2.setNumThreads(count)

    def restore() -> None:
        global _THREADS
        limiter.restore_original_limits()
        # libraries loaded inside read ``count`` from the environment: their default
        default = saved_env["OPENBLAS_NUM_THREADS"] or saved_env["OMP_NUM_THREADS"]
        for lib in ThreadpoolController().lib_controllers:
            if lib.filepath not in loaded:
                lib.set_num_threads(int(default) if default else usable_cores())
        _THREADS = saved_threads
        for var, value in saved_env.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value
        now = sys.modules.get("cv2")
        if now is not None:  # loaded before: its count then; loaded since: its default
            now.setNumThreads(saved_cv2 if saved_cv2 is not None else usable_cores())

    return restore


def set_threads(n: int | None) -> dict[str, Any]:
    """Use ``n`` threads in BLAS, OpenCV and envmap's own pools from now on (``None``:
    the count of :func:`free_cores`).

    Libraries not loaded yet are configured without importing them, through the
    environment variables they read when they load (``OPENCV_FOR_THREADS_NUM``,
    ``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS``): cv2 and scipy.linalg each bring
    their own OpenBLAS.

    Returns
    -------
    dict
        :func:`thread_settings` after the change.

    Raises
    ------
    UsageError
        ``n < 1``.
    """
    _apply(n)
    return thread_settings()


def threads_in_argv(argv: list[str]) -> int | None:
    """The value of a ``--threads N`` / ``--threads=N`` in a command line (the last one;
    None when absent or not a whole number — the parser reports that)."""
    found = None
    for i, word in enumerate(argv):
        value = argv[i + 1] if word == "--threads" and i + 1 < len(argv) else None
        if word.startswith("--threads="):
            value = word.split("=", 1)[1]
        if value is not None and value.strip().isdigit():
            found = int(value)
    return found


@contextlib.contextmanager
def load_time_threads(n: int | None) -> Iterator[None]:
    """For a ``with`` block that imports numpy for the first time: the load-time thread
    variables (``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS``, ``OPENCV_FOR_THREADS_NUM``)
    set to the count :func:`limit_threads` will use (``n``, None: :func:`free_cores`),
    then put back.

    OpenBLAS starts its threads when it loads and they spin while waiting for work; a
    later limit idles them but their start is paid (``envmap --threads 1 sh`` of a
    2048×1024 HDR: 0.42–0.45 s CPU with numpy's OpenBLAS loaded at 2 threads during
    argument parsing, 0.29–0.32 s loaded at 1).  Nothing is changed when numpy is loaded
    already (the caller's libraries keep their own counts) or ``n < 1`` (the parser
    refuses it)."""
    if "numpy" in sys.modules or (n is not None and n < 1):
        yield
        return
    count = free_cores() if n is None else int(n)
    saved = {var: os.environ.get(var) for var in _LOAD_TIME_VARS}
    for var in _LOAD_TIME_VARS:
        os.environ[var] = str(count)
    try:
        yield
    finally:
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


@contextlib.contextmanager
def limit_threads(n: int | None) -> Iterator[dict[str, Any]]:
    """:func:`set_threads` for the duration of a ``with`` block, then the previous
    counts again; yields the settings in force."""
    restore = _apply(n)
    try:
        yield thread_settings()
    finally:
        restore()


def thread_settings() -> dict[str, Any]:
    """Thread counts in force: ``envmap`` (own pools), ``blas`` (per loaded BLAS/OpenMP
    library, from threadpoolctl), ``opencv`` (``cv2.getNumThreads()`` if loaded, else
    the pending ``OPENCV_FOR_THREADS_NUM``), plus ``usable_cores``."""
    from threadpoolctl import threadpool_info

    out: dict[str, Any] = {"envmap": threads(), "usable_cores": usable_cores()}
    out["blas"] = {f"{d.get('internal_api')}": d.get("num_threads") for d in threadpool_info()}
    cv2 = sys.modules.get("cv2")
    if cv2 is not None:
        out["opencv"] = int(cv2.getNumThreads())
    else:
        env = os.environ.get("OPENCV_FOR_THREADS_NUM")
        out["opencv"] = int(env) if env and env.isdigit() else None
    return out
