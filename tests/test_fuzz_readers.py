"""Fuzzing the readers: valid small files with mutated bytes (flips, overwrites,
truncation, insertions) must either read as a bounded image or raise envmap's own
one-line error; never another exception, never a crash of the interpreter, never an
allocation beyond what ``max_pixels`` allows.

Two layers: an in-process hypothesis test (bounded number of examples; peak Python/numpy
allocations measured with tracemalloc) and a subprocess smoke run of many seeded
mutations under ``RLIMIT_AS`` (a segfault or abort there shows as the child's signal,
and the file that caused it is named).
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from envmap.errors import EnvmapError
from envmap.hdr.io import read_image, write_image

#: readers are asked to refuse more than this; a 256-texel image is far below it
MAX_PIXELS = 4096
#: peak traced allocation allowed per read: MAX_PIXELS × 4 channels × float32 plus the
#: decoder's copies (×8) and Python overhead (1 MiB); far below "unbounded"
PEAK_BYTES = MAX_PIXELS * 4 * 4 * 8 + 2**20


@pytest.fixture(scope="module")
def seeds(tmp_path_factory) -> dict[str, bytes]:
    d = tmp_path_factory.mktemp("seeds")
    px = np.random.default_rng(3).random((8, 16, 3), dtype=np.float32)
    cases = {
        "a.exr": {},
        "h.exr": {"dtype": "half"},
        "a.hdr": {},
        "a.png": {},
        "w.png": {"dtype": "uint16"},
        "a.pfm": {},
        "a.tif": {},
    }
    out = {}
    for name, kw in cases.items():
        write_image(d / name, px * (0.9 if name.endswith(".png") else 3.0), **kw)
        out[name] = (d / name).read_bytes()
    return out


def mutate(data: bytes, ops: list[tuple[int, int, int]]) -> bytes:
    """Apply (kind, position, value) edits: 0 flip a bit, 1 overwrite a byte, 2 truncate,
    3 insert a byte, 4 overwrite 4 bytes with a large little-endian integer."""
    b = bytearray(data)
    for kind, pos, val in ops:
        if not b:
            break
        i = pos % len(b)
        if kind == 0:
            b[i] ^= 1 << (val % 8)
        elif kind == 1:
            b[i] = val % 256
        elif kind == 2:
            del b[i:]
        elif kind == 3:
            b.insert(i, val % 256)
        else:
            b[i : i + 4] = (val * 65537 % 2**32).to_bytes(4, "little")
    return bytes(b)


def check_outcome(path: str) -> str:
    """Read ``path``; 'ok' or 'error' (envmap's own); anything else fails the test."""
    try:
        px, _ = read_image(path, max_pixels=MAX_PIXELS)
    except EnvmapError as e:
        msg = str(e)
        assert "\n" not in msg and path in msg, msg
        return "error"
    assert px.dtype == np.float32 and px.ndim == 3
    assert px.shape[0] * px.shape[1] <= MAX_PIXELS
    return "ok"


OPS = st.lists(
    st.tuples(st.integers(0, 4), st.integers(0, 2**20), st.integers(0, 2**31)),
    min_size=1,
    max_size=6,
)


@settings(
    max_examples=120,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(
    name=st.sampled_from(["a.exr", "h.exr", "a.hdr", "a.png", "w.png", "a.pfm", "a.tif"]), ops=OPS
)
def test_mutated_files_in_process(seeds, tmp_path, name, ops):
    path = tmp_path / f"fuzz{Path(name).suffix}"
    path.write_bytes(mutate(seeds[name], ops))
    tracemalloc.start()
    try:
        check_outcome(str(path))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < PEAK_BYTES, f"{name} {ops}: read allocated {peak} bytes"


CHILD = textwrap.dedent(
    """
    import json, resource, sys
    import numpy as np
    from envmap.errors import EnvmapError
    from envmap.hdr.io import read_image
    sys.path.insert(0, sys.argv[3])
    from test_fuzz_readers import MAX_PIXELS, mutate

    seeds = json.load(open(sys.argv[1]))
    rng = np.random.default_rng(int(sys.argv[2]))
    # cap the address space at what the imports use plus 1 GiB: an unbounded
    # allocation in a decoder fails (MemoryError) instead of taking the machine
    with open("/proc/self/status") as f:
        vm = next(int(l.split()[1]) * 1024 for l in f if l.startswith("VmSize"))
    resource.setrlimit(resource.RLIMIT_AS, (vm + 2**30, vm + 2**30))
    counts = {"ok": 0, "error": 0}
    other = []
    work = sys.argv[4]
    for k in range(int(sys.argv[5])):
        name = sorted(seeds)[k % len(seeds)]
        data = bytes.fromhex(seeds[name])
        ops = [(int(rng.integers(5)), int(rng.integers(len(data))), int(rng.integers(2**31)))
               for _ in range(int(rng.integers(1, 6)))]
        path = f"{work}/case{k}{name[name.rfind('.'):]}"
        with open(path, "wb") as f:
            f.write(mutate(data, ops))
        with open(f"{work}/current", "w") as f:
            f.write(f"{name} {ops}")
        try:
            read_image(path, max_pixels=MAX_PIXELS)
            counts["ok"] += 1
        except EnvmapError:
            counts["error"] += 1
        except BaseException as e:
            other.append(f"{name} {ops}: {type(e).__name__}: {e}")
    print(json.dumps({"counts": counts, "other": other}))
    """
)


def test_mutated_files_subprocess_smoke(seeds, tmp_path):
    seed_file = tmp_path / "seeds.json"
    seed_file.write_text(json.dumps({k: v.hex() for k, v in seeds.items()}))
    work = tmp_path / "work"
    work.mkdir()
    n = 250
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            CHILD,
            str(seed_file),
            "20261212",
            str(Path(__file__).parent),
            str(work),
            str(n),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    current = (work / "current").read_text() if (work / "current").exists() else "?"
    assert proc.returncode == 0, (
        f"reader crashed the interpreter (exit {proc.returncode}) on {current}: "
        f"{proc.stderr[-2000:]}"
    )
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    assert not res["other"], res["other"][:5]
    assert sum(res["counts"].values()) == n
    assert res["counts"]["error"] > 0, res  # the mutations do break files
