"""Run every envmap writer under a file-size limit (``RLIMIT_FSIZE``) and report.

Used by ``tests/test_faults.py`` as a child process (a writer that deadlocks must not
hang pytest): ``python tests/fault_writers.py OUT_DIR LIMIT_BYTES`` (the inputs are
noise, written to ``OUT_DIR/noise.exr`` before the limit is set).  For each writer it
prints one JSON line: ``mode``, ``name``, ``error`` (exception class or ``null``),
``message``, ``seconds`` and ``dir`` (its output folder, ``OUT_DIR/MODE/NAME``).

It runs twice: ``precheck`` as shipped, then ``no-precheck`` with the room check before
writing disabled, so that the errors of the writes themselves (EFBIG) and the
read-back check of PNG files are exercised; the writers that never return from a failed
write in OpenImageIO/libjpeg (tiled EXR, JPEG) are left out of that mode.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import resource
import sys
import time

import numpy as np


def writers(em, chain):  # type: ignore[no-untyped-def]
    import envmap
    from envmap.batch.manifest import write_record
    from envmap.batch.report import Report
    from envmap.cli import main
    from envmap.hdr.atomic import _text_job, _write_atomically
    from envmap.hdr.multipart import write_parts
    from envmap.prefilter import save_mipchain, save_mipchain_exr

    cube = envmap.convert(em, "cubemap", size=96)  # 110 kB float faces

    def cli(*argv: str):  # type: ignore[no-untyped-def]
        def run(d: str) -> None:
            err = io.StringIO()
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                rc = main([a.replace("OUT", d) for a in argv])
            if rc != 0:
                raise RuntimeError(f"rc {rc}: {err.getvalue().strip()}")

        return run

    src = os.environ["FAULT_INPUT"]
    px, text = em.pixels, "[" + "0, " * 40000 + "0]"

    def spec(d: str):  # type: ignore[no-untyped-def]
        from types import SimpleNamespace

        return SimpleNamespace(step="convert", options={"pad": "x" * 100_000}, read={}, out=d,
                               jobs=1, max_memory=None, report=f"{d}/report.json")  # fmt: skip

    return {
        "exr": lambda d: envmap.save(em, f"{d}/o.exr"),
        "exr_faces": lambda d: envmap.save(cube, f"{d}/o_{{face}}.exr"),
        "exr_mipmap": lambda d: envmap.save(em, f"{d}/o.exr", mipmap=True),
        "exr_parts": lambda d: write_parts(f"{d}/o.exr", {"a": (em.pixels, {}), "b": (px, {})}),
        "hdr": lambda d: envmap.save(em, f"{d}/o.hdr"),
        "pfm": lambda d: envmap.save(em, f"{d}/o.pfm"),
        "tiff": lambda d: envmap.save(em, f"{d}/o.tif"),
        "png": lambda d: envmap.save(em, f"{d}/o.png"),
        "png16": lambda d: envmap.save(em, f"{d}/o.png", dtype="uint16"),
        "jpeg": lambda d: envmap.save(em, f"{d}/o.jpg"),
        "jpeg_ultrahdr": lambda d: envmap.save(em, f"{d}/o.jpg", dtype="half"),
        "chain_exr": lambda d: save_mipchain_exr(chain, f"{d}/c.exr"),
        "chain_folder": lambda d: save_mipchain(chain, f"{d}/chain"),
        "json": lambda d: _write_atomically([(f"{d}/o.json", _text_job(text))]),
        "batch_record": lambda d: write_record(d, "x", src, "0" * 64, "k" * 100_000, []),
        "batch_report": lambda d: Report(spec(d), (), "local", 0.0).write(),
        "cli_preview_png": cli("preview", src, "OUT/p.png"),
        "cli_preview_jpg": cli("preview", src, "OUT/p.jpg"),
        "cli_convert_exr": cli("convert", src, "OUT/c.exr", "--to", "latlong"),
        "cli_prefilter_exr": cli(
            "prefilter",
            src,
            "OUT/c.exr",
            "--levels",
            "2",
            "--size",
            "32",
            "--method",
            "cube",
            "--sun",
            "off",
        ),  # fmt: skip
    }


def main() -> None:
    out, limit = sys.argv[1], int(sys.argv[2])
    import envmap
    import envmap.hdr.atomic as atomic
    from envmap.prefilter.mipchain import MipChain

    rng = np.random.default_rng(1)  # noise: nothing compresses below the limit
    em = envmap.EnvMap(rng.random((128, 256, 3), dtype=np.float32), "latlong")
    os.environ["FAULT_INPUT"] = os.path.join(out, "noise.exr")
    envmap.save(em, os.environ["FAULT_INPUT"])
    lv0 = envmap.EnvMap(rng.random((6, 32, 32, 3), dtype=np.float32), "cubemap")
    lv1 = envmap.EnvMap(rng.random((6, 16, 16, 3), dtype=np.float32), "cubemap")
    chain = MipChain((lv0, lv1), "phong", (100.0, 10.0), (50.0, 5.0))
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))
    for mode in ("precheck", "no-precheck"):
        table = writers(em, chain)
        if mode == "no-precheck":
            atomic._check_room = lambda jobs, per_file=True: None
            for name in ("exr_mipmap", "chain_exr", "jpeg", "jpeg_ultrahdr", "cli_preview_jpg",
                         "cli_prefilter_exr"):  # fmt: skip
                table.pop(name)
        for name, write in table.items():
            d = os.path.join(out, mode, name)
            os.makedirs(d)
            t0 = time.perf_counter()
            try:
                write(d)
                err, msg = None, ""
            except Exception as e:  # noqa: BLE001 - reported to the test
                err, msg = type(e).__name__, str(e)
            rec = {"mode": mode, "name": name, "error": err, "message": msg,
                   "seconds": time.perf_counter() - t0, "dir": d}  # fmt: skip
            print(json.dumps(rec), flush=True)


if __name__ == "__main__":
    main()
