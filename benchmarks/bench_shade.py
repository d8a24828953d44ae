"""Benchmark of the shading renderer: a 512×512 sphere under IBL + 2 shadowed point
lights, and a ~100k-triangle mesh.

Run::

    uv run python benchmarks/bench_shade.py            # 512×512, median of 3
    uv run python benchmarks/bench_shade.py --quick    # 128×128, median of 1

Rows:

* ``sphere_ibl``: a sphere on a floor plane, SH diffuse (order 2) + chain specular
  (built beforehand, not timed; phong lobe, N0 = 64) + the extracted sun + 2 point
  lights with shadow rays; 1 ray per pixel.  Target ≤ 0.5 s at 512².
* ``mesh_torus``: the same lighting on a trimesh torus of 102 400 triangles (BVH
  build timed separately).  Target ≤ 5 s at 512².

Baseline measured in the same run: ``probes_synth.reference_shading`` (the
importance-sampled reflectance integral, 256 samples × 2 batches) on a subset of the
sphere's pixels, reported per pixel; ``speedup`` = reference time per pixel / renderer
time per pixel.  Wall time is the target's measure; CPU time (all threads) is reported
beside it, and the load average before and after (the machine may be shared).  Output:
a table and ``<out>/bench_shade.json``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from common import machine_info, machine_summary, median_time, now_iso, write_json  # noqa: E402

import probes_synth as ps  # noqa: E402
from envmap.shading import (  # noqa: E402
    Camera,
    Material,
    Mesh,
    Plane,
    PointLight,
    ShadingScene,
    Sphere,
    prepare_environment,
    render,
)

TARGETS_S = {"sphere_ibl": 0.5, "mesh_torus": 5.0}


def scene_for(obj, env, size: int) -> ShadingScene:
    cam = Camera((0.0, 0.8, -4.0), (0.0, 0.0, 0.0), width=size, height=size, fov_deg=35)
    mats = {"m": Material("phong", (0.8, 0.3, 0.2), k_D=0.6, k_S=0.4, exponent=100,
                          normalized=True),
            "floor": Material("phong", (0.5, 0.5, 0.5), k_D=0.8, k_S=0.0)}  # fmt: skip
    lights = (PointLight((2.0, 3.0, -2.0), (8, 8, 8)), PointLight((-2.0, 2.0, -1.0), (4, 4, 6)))
    return ShadingScene(cam, (obj, Plane((0, -1, 0), (0, 1, 0), 1.0, "floor")), mats,
                        lights, env)  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--out", default="bench_out")
    a = ap.parse_args(argv)
    size = 128 if a.quick else 512
    reps = a.repeats or (1 if a.quick else 3)
    info = machine_info()
    print(machine_summary(info))
    sky = ps.get_scene("sky_sun")
    t0 = time.perf_counter()
    env = prepare_environment(
        ps.render_probe(sky, "cubemap", 64, samples_per_axis=2), chain_size=64
    )
    prep = time.perf_counter() - t0
    import trimesh

    tor = trimesh.creation.torus(0.8, 0.3, major_sections=320, minor_sections=160)
    t0 = time.perf_counter()
    mesh = Mesh(vertices=tor.vertices, faces=tor.faces, material="m")
    build = time.perf_counter() - t0
    jobs = {"sphere_ibl": Sphere((0, 0, 0), 1.0, "m"), "mesh_torus": mesh}
    # baseline: the reference integral per pixel, on a subset of the sphere's normals
    rng = np.random.default_rng(0)
    nrm = rng.normal(size=(2000 if not a.quick else 500, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    mat = ps.Material(
        "phong", (0.8, 0.3, 0.2), (1, 1, 1), k_D=0.6, k_S=0.4, exponent=100, normalized=True
    )
    base = median_time(lambda: ps.reference_shading(sky, nrm, -nrm, mat, samples=256,
                                                    batches=2), repeats=1, warmup=0)  # fmt: skip
    ref_px = base.median / len(nrm)
    print(
        f"{size}×{size}, median of {reps}; env prep (probe + SH + chain, untimed) "
        f"{prep:.2f} s; torus {len(tor.faces)} triangles, BVH build {build:.2f} s"
    )
    print(f"baseline reference_shading: {1e6 * ref_px:.1f} µs/pixel")
    print(
        f"{'job':>11s} {'median s':>9s} {'CPU s':>6s} {'µs/pixel':>9s} {'speed-up':>9s} "
        f"{'target':>7s}"
    )
    rows = []
    for name, obj in jobs.items():
        sc = scene_for(obj, env, size)
        cpu: list[float] = []

        def run(s=sc, cpu=cpu) -> None:
            c0 = time.process_time()  # all threads of the process
            render(s)
            cpu.append(time.process_time() - c0)

        tm = median_time(run, repeats=reps, warmup=1 if not a.quick else 0)
        cpu_s = float(np.median(cpu[len(cpu) - tm.n :]))  # the timed runs only
        px = tm.median / (size * size)
        scaled = tm.median * (512 * 512) / (size * size)
        mark = "PASS" if scaled <= TARGETS_S[name] else "MISS"
        print(
            f"{name:>11s} {tm.median:9.3f} {cpu_s:6.2f} {1e6 * px:9.2f} {ref_px / px:9.0f} "
            f"{TARGETS_S[name]:6.1f}s {mark if not a.quick else ''}"
        )
        rows.append(
            {
                "job": name,
                "time": tm.as_dict(),
                "cpu_s_median": cpu_s,
                "us_per_pixel": 1e6 * px,
                "speedup_vs_reference": ref_px / px,
                "target_s_at_512": TARGETS_S[name],
                "meets_target": bool(scaled <= TARGETS_S[name]) if not a.quick else None,
            }
        )
    out = write_json(Path(a.out) / "bench_shade.json", {
        "date": now_iso(), "machine": info, "size": size, "repeats": reps,
        "env_prep_s": prep, "bvh_build_s": build, "triangles": len(tor.faces),
        "reference_us_per_pixel": 1e6 * ref_px, "results": rows,
        "load_avg_end": list(os.getloadavg())})  # fmt: skip
    print(f"load average at the end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
