"""The ``area`` filter's samples per axis from counts (footprint._k_of_r90) must be the
``k = clip(ceil(sqrt(max(r90, 1)) − 1e-6), 1, max_samples)`` of numpy's 90th percentile,
ties, equal values and values one float32 step from a threshold included."""

from __future__ import annotations

import numpy as np

from envmap.sampling.footprint import _k_of_r90


def _k_from_percentile(f: np.ndarray, max_samples: int) -> int:
    r90 = float(np.percentile(f, 90)) if f.size else 1.0
    return int(np.clip(np.ceil(np.sqrt(max(r90, 1.0)) - 1e-6), 1, max_samples))


def test_k_from_counts_is_the_percentiles():
    rng = np.random.default_rng(0)
    thresholds = np.float32([(j + 1e-6) ** 2 for j in range(1, 6)])
    cases = [np.zeros(0, np.float32)]
    for t in range(3000):
        n = int(rng.integers(1, 60))
        kind = t % 5
        if kind == 0:
            f = rng.random(n) * 20
        elif kind == 1:
            f = np.round(rng.random(n) * 20)  # ties on the integers
        elif kind == 2:
            f = np.full(n, rng.choice([0.5, 1, 4, 9, 16, 25]))
        elif kind == 3:
            f = rng.random(n) ** 4 * 30
        else:  # a threshold rounded to float32, and one float32 step below / above it
            th = rng.choice(thresholds)
            step = rng.choice([0, 100, th])  # (toward th itself: th)
            f = np.full(n, np.nextafter(th, np.float32(step)))
            f[: n // 3] = rng.random(n // 3) * th  # (below: the percentile is the step)
        cases.append(np.asarray(f, dtype=np.float32))
    for f in cases:
        for max_samples in (1, 2, 3, 4, 6):
            assert _k_of_r90(f, max_samples) == _k_from_percentile(f, max_samples), (f, max_samples)
