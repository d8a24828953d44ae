"""OpenEXR compresses a file's line blocks on envmap's threads: the file's bytes must
not depend on the count (envmap.hdr.exr.exr_threads)."""

from __future__ import annotations

import numpy as np
import pytest

import envmap
from envmap import threads as _threads


@pytest.mark.parametrize("compression", ["zip", "piz", "none"])
def test_exr_bytes_do_not_depend_on_threads(tmp_path, compression):
    # a 6×64² cube of smooth HDR values plus noise: many ZIP/PIZ line blocks, each
    # compressed on its own; the files must be byte-for-byte equal
    rng = np.random.default_rng(3)
    px = (rng.random((6, 64, 64, 3)) * 50).astype(np.float32)
    em = envmap.EnvMap(px, "cubemap")
    files = {}
    for n in (1, 2, 3):
        with _threads.limit_threads(n):
            path = tmp_path / f"c{n}.exr"
            envmap.save(em, path, compression=compression)
            files[n] = path.read_bytes()
    assert files[1] == files[2] == files[3]
    back = envmap.load(tmp_path / "c2.exr")
    assert np.array_equal(back.pixels, px)  # (lossless compressions)
