"""Machine information for benchmark records: CPU, cores, numpy BLAS (threadpoolctl if
installed, else ``numpy.show_config``), OpenCV build, library versions, git revision."""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path
from typing import Any

import numpy as np


# ------------------------------------------------------------------------------------
# machine information
# ------------------------------------------------------------------------------------
def cpu_model() -> str:
    """CPU model name from /proc/cpuinfo (``platform.processor()`` elsewhere)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def _usable_cores() -> int | None:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None


def _numpy_blas() -> Any:
    """BLAS numpy uses: threadpoolctl's view if installed, else numpy's build config."""
    try:
        from threadpoolctl import threadpool_info

        info = [
            {
                k: d.get(k)
                for k in (
                    "internal_api",
                    "version",
                    "num_threads",
                    "threading_layer",
                    "architecture",
                    "filepath",
                )
            }
            for d in threadpool_info()
        ]
        return {"source": "threadpoolctl", "libraries": info}
    except ImportError:
        pass
    try:
        cfg = np.show_config(mode="dicts")  # numpy ≥ 1.26
        deps = (cfg or {}).get("Build Dependencies", {})
        blas = deps.get("blas", {})
        return {
            "source": "numpy.show_config",
            "name": blas.get("name"),
            "version": blas.get("version"),
            "configuration": blas.get("openblas configuration"),
        }
    except Exception as exc:  # noqa: BLE001 - informational only
        return {"source": "unavailable", "error": repr(exc)}


def _opencv_info() -> dict[str, Any]:
    try:
        import cv2
    except ImportError:
        return {"version": None}
    out: dict[str, Any] = {
        "version": cv2.__version__,
        "threads": cv2.getNumThreads(),
        "optimized": bool(cv2.useOptimized()),
    }
    for line in cv2.getBuildInformation().splitlines():
        s = line.strip()
        for key, name in (
            ("Baseline:", "simd_baseline"),
            ("Dispatched code generation:", "simd_dispatched"),
            ("Parallel framework:", "parallel_framework"),
        ):
            if s.startswith(key):
                out[name] = s[len(key) :].strip()
    return out


def _thread_settings() -> dict[str, Any]:
    from ..threads import thread_settings

    return thread_settings()


def _git_revision(root: Path) -> dict[str, Any]:
    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=root, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()

    try:
        rev = git("rev-parse", "--short", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
        return {"commit": rev, "dirty": bool(dirty)}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def library_versions() -> dict[str, str | None]:
    """Versions of the libraries the benchmarks touch (None where not importable)."""
    import importlib.metadata as md

    out: dict[str, str | None] = {}
    for dist in (
        "numpy",
        "scipy",
        "opencv-python",
        "opencv-python-headless",
        "OpenImageIO",
        "OpenEXR",
        "matplotlib",
        "colour-science",
        "py360convert",
        "threadpoolctl",
    ):
        try:
            out[dist] = md.version(dist)
        except md.PackageNotFoundError:
            out[dist] = None
    return out


def machine_info() -> dict[str, Any]:
    """CPU, cores, Python / numpy / OpenCV / envmap versions, BLAS, load, git revision."""
    try:
        import envmap

        envmap_version = envmap.__version__
    except ImportError:
        envmap_version = None
    try:
        load = os.getloadavg()
    except (AttributeError, OSError):
        load = None
    return {
        "cpu_model": cpu_model(),
        "cpu_count": os.cpu_count(),
        "usable_cores": _usable_cores(),
        "machine": platform.machine(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numpy_blas": _numpy_blas(),
        "opencv": _opencv_info(),
        "envmap": envmap_version,
        "libraries": library_versions(),
        "loadavg_at_start": load,
        "threads": _thread_settings(),
        "git": _git_revision(Path(__file__).resolve().parents[2]),
    }


def machine_summary(info: dict[str, Any]) -> str:
    """One-paragraph human-readable form of :func:`machine_info`."""
    blas = info.get("numpy_blas") or {}
    if blas.get("source") == "threadpoolctl":
        libs = blas.get("libraries") or []
        blas_s = (
            ", ".join(
                f"{d.get('internal_api')} {d.get('version')} ({d.get('num_threads')} threads)"
                for d in libs
            )
            or "none loaded"
        )
    else:
        blas_s = f"{blas.get('name')} {blas.get('version')}"
    cv = info.get("opencv") or {}
    load = info.get("loadavg_at_start")
    load_s = "n/a" if load is None else " ".join(f"{x:.2f}" for x in load)
    git = info.get("git") or {}
    return (
        f"CPU: {info['cpu_model']} — {info['usable_cores'] or info['cpu_count']} usable cores "
        f"({info['cpu_count']} online); load avg {load_s}\n"
        f"Python {info['python']}, numpy {info['numpy']} (BLAS: {blas_s}), "
        f"OpenCV {cv.get('version')} ({cv.get('threads')} threads, "
        f"{cv.get('parallel_framework', '?')}), envmap {info['envmap']} "
        f"(git {git.get('commit')}{'+dirty' if git.get('dirty') else ''})"
    )
