"""Flux kept by one-way conversions: every filter × every target projection.

Run::

    uv run python benchmarks/bench_flux.py                     # 512×256 sources (≈ 30 s)
    uv run python benchmarks/bench_flux.py --quick             # 128×64 sources (smoke test)
    uv run python benchmarks/bench_flux.py --probe /path/to/esplanade.exr   # + a real probe

Sources (lat-long, ``--size`` rows, RGB float32), rendered by ``probes_synth`` as texel
averages (:func:`probes_synth.render_probe`, ``--samples-per-axis``² samples per texel):

* ``smooth`` — the ``sky_sun`` scene's daylight sky without its sun;
* ``sun`` — the ``sky_sun`` scene: the same sky and a 0.27° sun (smaller than a source
  texel at 256 rows) at 1e5 × the zenith radiance, ≈ 43 % of the luminance flux; the
  disk is added exactly by the renderer (its flux in the source is exact);
* with ``--probe PATH``, a real lat-long probe read from ``PATH`` (its own size).

Each source is converted with ``envmap.convert`` to every registered projection, with
every filter of ``envmap.FILTERS``, at two sizes: **same** — ``auto_size`` (the target's
densest texels as small as the source texels there) — and **4× down** (``same // 4``,
made valid).  Measured: the relative flux error ``Φ_target / Φ_source − 1`` with
``Φ = Σ Ω_i L_i`` over valid texels (:func:`envmap.metrics.flux`, exact texel solid
angles), of the luminance (Rec. 709 weights) and the largest per-channel magnitude.
Signed: negative = flux lost.  Column ``rim``: the fraction of the sphere that the
target cannot store (``Σ Ω`` of its invalid texels / 4π: disk texels whose centre lies
outside the disk although part of the texel is inside) — a loss of every filter.

Output: a table on stdout (luminance flux error in %) and ``<out>/bench_flux.json``
(machine, date, command line, every measurement).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import command_line, machine_info, machine_summary, now_iso, write_json  # noqa: E402

import envmap  # noqa: E402
import probes_synth  # noqa: E402
from envmap import projections  # noqa: E402
from envmap.errors import UsageError  # noqa: E402
from envmap.metrics import flux  # noqa: E402
from envmap.sampling.filters import FILTERS  # noqa: E402
from envmap.sampling.resample import auto_size  # noqa: E402
from probes_synth.scene import Scene  # noqa: E402

#: Rec. 709 luminance weights (docs/conventions.md §6)
Y709 = np.array([0.2126, 0.7152, 0.0722])
SCALES = {"same": 1, "4x down": 4}


def sources(size: int, samples_per_axis: int, probe: str | None) -> dict[str, envmap.EnvMap]:
    """The source lat-longs by name."""
    scene = probes_synth.get_scene("sky_sun")
    out = {
        "smooth": probes_synth.render_probe(
            Scene(sky=scene.sky), "latlong", size, samples_per_axis=samples_per_axis
        ),
        "sun": probes_synth.render_probe(scene, "latlong", size, samples_per_axis=samples_per_axis),
    }
    if probe:
        em = envmap.load(probe)
        if em.projection.name != "latlong":
            raise UsageError(f"{probe}: --probe needs a lat-long map, got {em.projection.name}")
        out[Path(probe).stem] = em
    return out


def valid_size(proj, size: int) -> int:
    """``size`` or the next size the projection accepts (octahedral: even)."""
    size = max(int(size), 2)
    try:
        proj.check_shape(proj.shape(size))
    except UsageError:
        size += 1
    return size


def measure(src: envmap.EnvMap, target: str, size: int, filt: str) -> dict:
    phi0 = flux(src)
    t0 = time.perf_counter()
    out = envmap.convert(src, target, size, filter=filt)
    dt = time.perf_counter() - t0
    phi = flux(out)
    rel = phi / phi0 - 1.0
    proj = projections.get(target)
    om = proj.texel_solid_angle(out.shape)
    return {
        "unstored_fraction": float(om[~proj.valid_mask(out.shape)].sum() / (4 * np.pi)),
        "target": target,
        "size": size,
        "shape": list(out.shape),
        "filter": filt,
        "flux_source": phi0.tolist(),
        "flux_target": phi.tolist(),
        "rel_error_channels": rel.tolist(),
        "rel_error_luminance": float(Y709 @ phi / (Y709 @ phi0) - 1.0),
        "max_abs_rel_error": float(np.max(np.abs(rel))),
        "seconds": dt,
    }


def print_table(name: str, src: envmap.EnvMap, rows: list[dict], filters: list[str]) -> None:
    h, w = src.shape
    print(f"\n{name} ({w}×{h} lat-long): luminance flux error Φ_target/Φ_source − 1, %")
    print(
        f"{'scale':>8s} {'target':>16s} {'size':>5s} {'rim':>7s} "
        + " ".join(f"{f:>9s}" for f in filters)
    )
    key = {(r["scale"], r["target"], r["filter"]): r for r in rows}
    for scale in SCALES:
        for target in projections.names():
            cells = [key[(scale, target, f)] for f in filters]
            vals = " ".join(f"{100 * c['rel_error_luminance']:+9.3f}" for c in cells)
            rim = -100 * cells[0]["unstored_fraction"] + 0.0  # no "-0.000"
            print(f"{scale:>8s} {target:>16s} {cells[0]['size']:5d} {rim:+7.3f} {vals}")
    worst = {
        f: max(abs(r["rel_error_luminance"]) for r in rows if r["filter"] == f) for f in filters
    }
    print(f"{'max |·|':>39s} " + " ".join(f"{100 * worst[f]:9.3f}" for f in filters))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="128×64 sources, 2×2 samples per texel")
    ap.add_argument("--size", type=int, default=None, help="source rows (default 256)")
    ap.add_argument(
        "--samples-per-axis", type=int, default=2, help="samples per texel axis (default 2)"
    )
    ap.add_argument("--probe", default=None, help="also measure this real lat-long probe")
    ap.add_argument("--out", default="bench_out", help="output folder (default bench_out)")
    a = ap.parse_args(argv)
    size = a.size or (64 if a.quick else 256)
    filters = FILTERS.names()
    info = machine_info()
    print(machine_summary(info))
    t0 = time.perf_counter()
    srcs = sources(size, a.samples_per_axis, a.probe)
    t_render = time.perf_counter() - t0
    results = {}
    for name, src in srcs.items():
        rows = []
        for target in projections.names():
            proj = projections.get(target)
            same = auto_size(src.projection, src.shape, proj)
            for scale, k in SCALES.items():
                n = valid_size(proj, same // k)
                for filt in filters:
                    rows.append({"scale": scale, **measure(src, target, n, filt)})
        print_table(name, src, rows, filters)
        results[name] = {"shape": list(src.shape), "rows": rows}
    total = time.perf_counter() - t0
    print(f"\nrendering {t_render:.1f} s, total {total:.1f} s")
    out = write_json(
        Path(a.out) / "bench_flux.json",
        {
            "date": now_iso(),
            "machine": info,
            "command_line": command_line(),
            "source_rows": size,
            "samples_per_axis": a.samples_per_axis,
            "filters": filters,
            "results": results,
            "seconds": total,
        },
    )
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
