"""How much memory one operation may plan to use, and the up-front refusal when it
cannot fit (issue 18: every prefilter method bounds its memory).

The budget is :data:`BUDGET_FRACTION` of the memory available now (``MemAvailable`` of
``/proc/meminfo``; elsewhere the free physical pages), or ``ENVMAP_MEMORY_BUDGET``
(bytes, or with a ``KiB``/``MiB``/``GiB`` suffix) when it is set.  Methods compare their
predicted peak with it *before* allocating: they either work in blocks that fit or
refuse with one line naming what does not fit and what to use instead.
"""

from __future__ import annotations

import os
import re

from .errors import UsageError

#: share of the available memory one operation may plan to use
BUDGET_FRACTION = 0.5
#: environment variable overriding the budget (bytes; KiB/MiB/GiB suffixes allowed)
BUDGET_VAR = "ENVMAP_MEMORY_BUDGET"
_UNITS = {"": 1, "b": 1, "kib": 2**10, "mib": 2**20, "gib": 2**30, "k": 2**10, "m": 2**20,
          "g": 2**30}  # fmt: skip


def meminfo_available() -> int | None:
    """``MemAvailable`` of ``/proc/meminfo`` in bytes, or None where it cannot be read."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def available_bytes() -> int:
    """Memory available to new allocations now, in bytes (``MemAvailable``; else the
    free physical pages; else 4 GiB)."""
    got = meminfo_available()
    if got is not None:
        return got
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):
        return 4 * 2**30


def memory_budget() -> int:
    """Bytes one operation may plan to use (module notes)."""
    text = os.environ.get(BUDGET_VAR, "").strip()
    if text:
        m = re.fullmatch(r"([0-9]*\.?[0-9]+)\s*([a-zA-Z]*)", text)
        if not m or m.group(2).lower() not in _UNITS:
            raise UsageError(f"{BUDGET_VAR}={text!r}: expected bytes, e.g. 512MiB or 2GiB")
        return int(float(m.group(1)) * _UNITS[m.group(2).lower()])
    return int(BUDGET_FRACTION * available_bytes())


def fmt_bytes(n: float) -> str:
    """``n`` bytes as ``'1.5 GiB'`` / ``'320 MiB'``."""
    return f"{n / 2**30:.1f} GiB" if n >= 2**30 else f"{n / 2**20:.0f} MiB"


def require(nbytes: float, what: str, hint: str = "") -> None:
    """Refuse (:class:`UsageError`, one line) when ``nbytes`` exceed :func:`memory_budget`.

    Parameters
    ----------
    nbytes : float
        Predicted peak of the operation, bytes.
    what : str
        The operation, for the message (e.g. ``"spatial prefilter 6×256² → 6×256²"``).
    hint : str
        What to do instead (appended after ``"; "``).
    """
    budget = memory_budget()
    if nbytes > budget:
        tail = f"; {hint}" if hint else ""
        raise UsageError(
            f"{what} needs about {fmt_bytes(nbytes)}, more than the memory budget "
            f"{fmt_bytes(budget)} (half the available memory, or {BUDGET_VAR}){tail}"
        )
