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
* ``sphere_exact``: ``sphere_ibl`` with ``specular_integral="exact"`` (the Phong lobe
  stopped at the horizon, issue 13); ``sphere_blinn`` / ``sphere_blinn_exact``: the
  sphere in Blinn–Phong (h = 100) through the chain (Phong at h/4) and exactly.  No
  target: their cost is reported against ``sphere_ibl`` / ``sphere_blinn`` of the run.

Accuracy section (issue 13): a unit sphere seen orthographically (``--accuracy-size``
pixels across, default 24: the view of tests/test_ibl_end_to_end.py) under that test's
sun scene — a 2°-radius sun at 1000 × the sky's mean over a daylight sky, rendered as a
6 × 64² cube probe — lit through the auto chain (``chain_levels="auto"``, T = 1e-2; the
build is timed and reported), k_S = 1, normalised Phong and Blinn–Phong at h ∈ {1, 10,
50, 200, 1000, 2048}, with ``specular_integral="chain"`` and ``"exact"``.  Error: the
mean over the pixels whose reference is ≥ 1 % of the brightest of Σ_c |got − ref| /
Σ_c ref, against ``probes_synth.reference_shading`` (512 samples × 4 batches for
h ≤ 10, else 256 × 4; its mean relative 1-σ error beside it).  At sharp lobes the
selection depends on the view: where a pixel falls on the sun's peak (32 pixels
across) only the highlight's few rim pixels pass it.  Time: the median render of the
sphere with each integral (after a warm-up, which builds the residual's cube copies),
wall and CPU (all threads), quoted as the ratios exact / chain of the same run.
``--quick`` (a smoke run; its times mean nothing): a 6 × 32² probe, the fixed chain
(N0 = 32, not the auto chain: its build takes ~10–70 s here), h ∈ {10, 1000}, 12
pixels, no warm-up.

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
from dataclasses import replace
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


def scene_for(obj, env, size: int, model: str = "phong") -> ShadingScene:
    cam = Camera((0.0, 0.8, -4.0), (0.0, 0.0, 0.0), width=size, height=size, fov_deg=35)
    mats = {"m": Material(model, (0.8, 0.3, 0.2), k_D=0.6, k_S=0.4, exponent=100,
                          normalized=True),
            "floor": Material("phong", (0.5, 0.5, 0.5), k_D=0.8, k_S=0.0)}  # fmt: skip
    lights = (PointLight((2.0, 3.0, -2.0), (8, 8, 8)), PointLight((-2.0, 2.0, -1.0), (4, 4, 6)))
    return ShadingScene(cam, (obj, Plane((0, -1, 0), (0, 1, 0), 1.0, "floor")), mats,
                        lights, env)  # fmt: skip


SKY_SUN = (0.35, 0.6, 0.55)  # the daylight sky's sun direction (unnormalised)
SUN_DIR = (0.2, 0.3, -0.93)  # the 1000 × sun's direction, toward the viewer
ACCURACY_H = (1.0, 10.0, 50.0, 200.0, 1000.0, 2048.0)


def _unit(v) -> tuple[float, float, float]:
    a = np.asarray(v, dtype=np.float64)
    return tuple(float(x) for x in a / np.linalg.norm(a))


def sun_scene(probe_size: int):
    """The analytic sun scene and its ``probe_size`` cube probe (module doc)."""
    from probes_synth.scene import DaylightSky, Scene, Sun

    sky = DaylightSky(_unit(SKY_SUN))
    em = ps.render_probe(Scene(sky=sky), "latlong", 16, samples_per_axis=2)
    om = (em.solid_angle * em.valid).astype(np.float64)
    mean = np.tensordot(om, em.pixels.astype(np.float64), axes=om.ndim) / (4 * np.pi)
    scene = Scene(sky=sky, sun=Sun.from_degrees(_unit(SUN_DIR), 2.0, tuple(1000.0 * mean)))
    return scene, ps.render_probe(scene, "cubemap", probe_size, samples_per_axis=2)


def sphere_view(mat, n: int, env) -> tuple[ShadingScene, np.ndarray, np.ndarray]:
    """An orthographic ``n × n`` view of the unit sphere along +Z (the shading tests'
    view): the scene, the hit mask ``(n²,)`` (image-plane radius² < 0.999, clear of the
    silhouette) and the analytic normals of the hit pixels ``(m, 3)``."""
    cam = Camera((0, 0, -5), (0, 0, 0), (0, 1, 0), n, n, "orthographic", ortho_height=2.0)
    o = cam.rays()[0].reshape(-1, 3)
    x, y = o[:, 0], o[:, 1]
    hit = x * x + y * y < 0.999
    nrm = np.stack([x, y, -np.sqrt(np.maximum(1 - x * x - y * y, 0))], axis=1)[hit]
    return ShadingScene(cam, (Sphere((0, 0, 0), 1, "m"),), {"m": mat}, (), env), hit, nrm


def accuracy(quick: bool, size: int, reps: int) -> dict:
    """The accuracy section (module doc): one row per (model, h) with the mean relative
    error of each integral, the reference's σ and the exact / chain time ratio."""
    probe = 32 if quick else 64
    hs = (10.0, 1000.0) if quick else ACCURACY_H
    scene, em = sun_scene(probe)
    t0 = time.perf_counter()
    if quick:
        env = prepare_environment(em, chain_size=32)
    else:
        env = prepare_environment(em, chain_levels="auto", chain_tolerance=1e-2)
    build = time.perf_counter() - t0
    envs = {"chain": env, "exact": replace(env, specular_integral="exact")}
    chain = env.chain
    print(
        f"\naccuracy: 6×{probe}² sun probe, {'fixed' if quick else 'auto (T = 1e-2)'} chain "
        f"of {len(chain.levels)} levels (N0 = {chain.levels[0].shape[1]}, suns "
        f"{len(chain.suns)}), prepared in {build:.1f} s; sphere {size}², median of {reps}"
    )
    print(f"{'model':>11s} {'h':>6s} {'chain err':>9s} {'exact err':>9s} {'ref σ':>8s} "
          f"{'chain s':>8s} {'exact s':>8s} {'exact/chain':>11s} {'CPU ratio':>9s}")  # fmt: skip
    rows = []
    for model in ("phong", "blinn_phong"):
        for h in hs:
            mat = Material(model, (0.6, 0.6, 0.6), (1, 1, 1), 0.0, 0.0, 1.0, h,
                           normalized=True)  # fmt: skip
            row: dict = {"model": model, "h": h}
            ref = None
            for name, e in envs.items():
                sc, hit, nrm = sphere_view(mat, size, e)
                got: list = []
                cpu: list[float] = []

                def run(s=sc, g=got, cpu=cpu) -> None:
                    c0 = time.process_time()  # all threads of the process
                    g.append(render(s, background=False))
                    cpu.append(time.process_time() - c0)

                tm = median_time(run, repeats=reps, warmup=0 if quick else 1)
                row[f"{name}_cpu_s"] = float(np.median(cpu[len(cpu) - tm.n :]))
                img = got[-1].image.reshape(-1, 3)[hit].astype(np.float64)
                if ref is None:
                    ref = ps.reference_shading(scene, nrm, np.array([0.0, 0.0, -1.0]),
                                               mat, samples=512 if h <= 10 else 256,
                                               batches=4)  # fmt: skip
                    lum = ref.value.sum(axis=1)
                    sel = lum >= 0.01 * lum.max()
                    row["reference_sigma"] = float(
                        np.mean(ref.error[sel].sum(axis=1) / lum[sel]))
                rel = np.abs(img[sel] - ref.value[sel]).sum(axis=1) / lum[sel]
                row[f"{name}_mean_rel"] = float(rel.mean())
                row[f"{name}_time"] = tm.as_dict()
            row["time_ratio_exact_chain"] = (row["exact_time"]["median_ms"]
                                             / row["chain_time"]["median_ms"])  # fmt: skip
            row["cpu_ratio_exact_chain"] = row["exact_cpu_s"] / row["chain_cpu_s"]
            print(f"{model:>11s} {h:6g} {100 * row['chain_mean_rel']:8.2f}% "
                  f"{100 * row['exact_mean_rel']:8.2f}% {100 * row['reference_sigma']:7.3f}% "
                  f"{row['chain_time']['median_ms'] / 1e3:8.3f} "
                  f"{row['exact_time']['median_ms'] / 1e3:8.3f} "
                  f"{row['time_ratio_exact_chain']:11.1f} "
                  f"{row['cpu_ratio_exact_chain']:9.1f}")  # fmt: skip
            rows.append(row)
    return {"probe_face": probe, "chain": "fixed N0=32" if quick else "auto T=1e-2",
            "chain_levels": len(chain.levels), "prepare_s": build, "sphere_pixels": size,
            "repeats": reps, "rows": rows}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--out", default="bench_out")
    ap.add_argument("--accuracy-size", type=int, default=None,
                    help="pixels across the accuracy section's sphere (default 24; quick 12)")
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
    exact = replace(env, specular_integral="exact")
    ball = Sphere((0, 0, 0), 1.0, "m")
    jobs = {"sphere_ibl": (ball, env, "phong"), "mesh_torus": (mesh, env, "phong"),
            "sphere_exact": (ball, exact, "phong"), "sphere_blinn": (ball, env, "blinn_phong"),
            "sphere_blinn_exact": (ball, exact, "blinn_phong")}  # fmt: skip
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
        f"{'job':>18s} {'median s':>9s} {'CPU s':>6s} {'µs/pixel':>9s} {'speed-up':>9s} "
        f"{'target':>7s}"
    )
    rows = []
    for name, (obj, job_env, model) in jobs.items():
        sc = scene_for(obj, job_env, size, model)
        cpu: list[float] = []

        def run(s=sc, cpu=cpu) -> None:
            c0 = time.process_time()  # all threads of the process
            render(s)
            cpu.append(time.process_time() - c0)

        tm = median_time(run, repeats=reps, warmup=1 if not a.quick else 0)
        cpu_s = float(np.median(cpu[len(cpu) - tm.n :]))  # the timed runs only
        px = tm.median / (size * size)
        scaled = tm.median * (512 * 512) / (size * size)
        target = TARGETS_S.get(name)
        mark = "" if target is None or a.quick else ("PASS" if scaled <= target else "MISS")
        tgt = "—" if target is None else f"{target:.1f}s"
        print(
            f"{name:>18s} {tm.median:9.3f} {cpu_s:6.2f} {1e6 * px:9.2f} {ref_px / px:9.0f} "
            f"{tgt:>7s} {mark}"
        )
        rows.append(
            {
                "job": name,
                "time": tm.as_dict(),
                "cpu_s_median": cpu_s,
                "us_per_pixel": 1e6 * px,
                "speedup_vs_reference": ref_px / px,
                "target_s_at_512": target,
                "meets_target": None if target is None or a.quick else bool(scaled <= target),
            }
        )
    load_timing = list(os.getloadavg())
    acc = accuracy(a.quick, a.accuracy_size or (12 if a.quick else 24), reps)
    out = write_json(Path(a.out) / "bench_shade.json", {
        "date": now_iso(), "machine": info, "size": size, "repeats": reps,
        "env_prep_s": prep, "bvh_build_s": build, "triangles": len(tor.faces),
        "reference_us_per_pixel": 1e6 * ref_px, "results": rows,
        "load_avg_after_timing": load_timing, "accuracy": acc,
        "load_avg_end": list(os.getloadavg())})  # fmt: skip
    print(f"load average at the end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
