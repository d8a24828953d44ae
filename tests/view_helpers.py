"""Shared by the ``envmap view`` tests: start the server as the CLI does, and a
direction-labelled radiance (each axis' cone its own colour) rendered by the tests'
geometry oracle."""

from __future__ import annotations

import re
import selectors
import signal
import subprocess
import sys
import time

import numpy as np

#: colour of the cone around each axis (the axis |d| is largest along): +X, −X, +Y,
#: −Y, +Z, −Z (as probes_synth's ``axes`` scene)
AXIS_RGB = {
    (1, 0, 0): (1.0, 0.1, 0.1),
    (-1, 0, 0): (0.1, 1.0, 0.1),
    (0, 1, 0): (1.0, 0.1, 1.0),
    (0, -1, 0): (0.1, 1.0, 1.0),
    (0, 0, 1): (0.1, 0.1, 1.0),
    (0, 0, -1): (1.0, 1.0, 0.1),
}


def axis_labels(d: np.ndarray) -> np.ndarray:
    """Radiance ``(..., 3)`` of unit directions ``d (..., 3)``: the colour of the axis
    cone each lies in (:data:`AXIS_RGB`)."""
    d = np.asarray(d, dtype=np.float64)
    k = np.argmax(np.abs(d), axis=-1)
    s = np.take_along_axis(d, k[..., None], axis=-1)[..., 0] >= 0
    table = np.zeros((3, 2, 3))
    for axis, rgb in AXIS_RGB.items():
        i = int(np.flatnonzero(axis)[0])
        table[i, int(axis[i] > 0)] = rgb
    return table[k, s.astype(int)]


def start_viewer(paths, timeout: float = 30.0) -> tuple[subprocess.Popen, str]:
    """``envmap view --no-browser PATHS`` in a child process; returns it and the URL it
    printed (fails the test if none comes within ``timeout`` s)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "envmap", "view", "--no-browser", *map(str, paths)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    end = time.monotonic() + timeout
    line = ""
    while time.monotonic() < end and not line:
        if sel.select(timeout=0.2):
            line = proc.stdout.readline()
            if not line:
                break
    sel.close()
    m = re.search(r"http://127\.0\.0\.1:\d+/", line)
    if m is None:
        proc.kill()
        raise AssertionError(f"envmap view printed no URL: {line!r} {proc.stderr.read()!r}")
    return proc, m.group(0)


def stop_viewer(proc: subprocess.Popen) -> tuple[int, str]:
    """Ctrl-C (SIGINT) the server; its exit code and stderr."""
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        raise AssertionError("envmap view did not stop on Ctrl-C") from None
    return proc.returncode, err
