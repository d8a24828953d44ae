"""Import graph of the fast paths (issue 18): ``import envmap``, ``envmap --help``,
``envmap CMD --help`` for every command and ``envmap sh`` load none of the heavy
modules until a computation needs them; ``import envmap`` and every ``--help`` load
not even numpy (the help's registry names come from ``envmap/cli/_names_snapshot.py``,
checked here against the live registries).

Each check runs in a fresh interpreter and reads ``sys.modules`` afterwards (the
import graph, not a time: times depend on the machine's load).  All ``--help`` calls
share one interpreter: a heavy module loaded by any of them stays in ``sys.modules``,
so an empty union means each call alone loads none; the failure message names the
command that loaded it first.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROBE = ROOT / "tests" / "data" / "probes" / "apartment.exr"

#: heavy third-party modules (each ≥ 0.1 s to import here) that must load on first use
HEAVY = (
    "scipy.spatial",
    "scipy.sparse",
    "colour",
    "cv2",
    "OpenImageIO",
    "OpenEXR",
    "trimesh",
    "dask",
    "matplotlib",
    "numba",
    "probes_synth",
)
#: not loaded by ``import envmap`` nor by any ``--help`` (numpy alone is 0.1–0.4 s of
#: CPU here, most of the start-up)
HELP_HEAVY = HEAVY + ("numpy",)

_SCRIPT = """
import json, sys
HEAVY = {heavy!r}
def loaded():
    return [m for m in HEAVY if m in sys.modules]
report = {{}}
HELP_HEAVY = {help_heavy!r}
def loaded_for_help():
    return [m for m in HELP_HEAVY if m in sys.modules]
{body}
print(json.dumps(report))
"""


def _run(body: str) -> dict:
    code = _SCRIPT.format(heavy=HEAVY, help_heavy=HELP_HEAVY, body=body)
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_envmap_loads_no_heavy_module() -> None:
    report = _run("import envmap\nreport['import envmap'] = loaded_for_help()")
    assert report == {"import envmap": []}


def test_lazy_names_resolve_on_first_use() -> None:
    # the attributes ``import envmap`` no longer imports still work, and a map read
    # without ``envmap.convert`` ever touched converts (EnvMap.to loads its delegate)
    body = "\n".join(
        [
            "import envmap",
            "from envmap.envmap import EnvMap",
            "import numpy as np",
            "em = EnvMap(np.ones((4, 8, 3), np.float32), 'latlong')",
            "report['to'] = list(em.to('cubemap', size=2).shape)",
            "report['names'] = [envmap.EnvMap is EnvMap, callable(envmap.convert),",
            "                   callable(envmap.sample), 'area' in envmap.FILTERS.names(),",
            "                   envmap.projections.get('cube').name == 'cubemap']",
            "report['repr'] = hasattr(EnvMap, '_repr_png_')",
        ]
    )
    report = _run(body)
    assert report == {"to": [6, 2, 2], "names": [True] * 5, "repr": True}


def test_help_names_snapshot_matches_the_registries() -> None:
    # the help lists these names without importing their registries: a registry that
    # gains, loses or renames an entry must be re-snapshotted (python -m envmap.cli.names)
    from envmap.cli._names_snapshot import SNAPSHOT
    from envmap.cli.names import KEYS, summary

    assert list(SNAPSHOT) == list(KEYS)
    stale = {key: summary(key) for key in KEYS if summary(key) != SNAPSHOT[key]}
    assert not stale, f"rerun `python -m envmap.cli.names`; changed: {stale}"


def test_help_of_every_command_loads_no_heavy_module() -> None:
    from envmap.cli import COMMANDS

    body = "\n".join(
        [
            "import contextlib, io",
            "from envmap.cli import main",
            "for argv in ARGVS:",
            "    with contextlib.redirect_stdout(io.StringIO()):",
            "        rc = main(argv)",
            "    assert rc == 0, (argv, rc)",
            "    report[' '.join(argv)] = loaded_for_help()",
        ]
    )
    # `synth --help` lists probes_synth's scenes from the snapshot too (probes_synth
    # imports numpy and envmap.shading: 0.8 s of start-up before)
    names = COMMANDS.names()
    argvs = [["--help"]] + [[name, "--help"] for name in names]
    report = _run(f"ARGVS = {argvs!r}\n{body}")
    assert len(report) == len(names) + 1
    first = {cmd: mods for cmd, mods in report.items() if mods}
    assert not first, f"heavy modules loaded (cumulative, first culprit first): {first}"


@pytest.mark.skipif(not PROBE.exists(), reason="test probe missing")
def test_sh_loads_only_the_exr_reader(tmp_path: Path) -> None:
    # `envmap sh` reads one EXR (OpenImageIO) and projects it: nothing else heavy, and of
    # envmap.prefilter only the SH modules
    body = "\n".join(
        [
            "import contextlib, io",
            "from envmap.cli import main",
            "buf = io.StringIO()",
            "with contextlib.redirect_stdout(buf):",
            f"    rc = main(['sh', {str(PROBE)!r}, '--order', '2', '--json'])",
            "assert rc == 0, rc",
            "report['sh'] = loaded()",
            "report['prefilter'] = sorted(m for m in sys.modules",
            "                             if m.startswith('envmap.prefilter.'))",
            "report['polynomial'] = 'numpy.polynomial' in sys.modules",
            "report['batch'] = sorted(m for m in sys.modules if m.startswith('envmap.batch.'))",
            "report['out'] = buf.getvalue()",
        ]
    )
    report = _run(body)
    assert report["sh"] == ["OpenImageIO"]
    # the prefilter package loads only what SH needs (not the chain builder, the
    # planner, the sun extractor … nor numpy.polynomial, which they import)
    assert report["prefilter"] == ["envmap.prefilter.sh", "envmap.prefilter.sh_export"]
    assert report["polynomial"] is False
    # of envmap.batch only the memory check's header footprint model and its steps
    # table (not the worker pool, the jobs, the report nor the spec's file globbing)
    assert report["batch"] == ["envmap.batch.footprint", "envmap.batch.options",
                               "envmap.batch.steps"]  # fmt: skip
    assert report["out"].strip()  # it did compute and print the coefficients
