"""``envmap demo``: the main job on the probe shipped with envmap (a real CC0 sun probe,
``envmap/data/esplanade_256x128.exr``) or on a probes_synth scene: every projection, a
contact sheet, a prefiltered chain, three shaded spheres and the ray-traced vs
environment-mapped mirror sphere, with labelled figures."""

from __future__ import annotations

import argparse
import os
import time

HELP = (
    "showcase on the real probe shipped with envmap (or a probes_synth scene): every "
    "projection, a contact sheet, a prefiltered chain, shaded spheres and a mirror sphere "
    "ray traced vs environment mapped, written to demo_out/"
)

#: the probe shipped with the package (CC0, envmap/data/README.md)
DEFAULT_PROBE = "esplanade_256x128.exr"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="demo_out", help="output folder (default %(default)s)")
    p.add_argument(
        "--scene",
        default=None,
        help="render this probes_synth scene (name or file, or 'patches' for the analytic "
        "sky + sun + coloured patches) instead of the shipped real probe; the mirror-sphere "
        "figure uses it too (default: the room)",
    )
    p.add_argument(
        "--size",
        type=int,
        default=128,
        help="lat-long height of the probe (default %(default)s)",
    )
    p.add_argument("--filter", default="area", help="conversion filter (default %(default)s)")


def tonemap_tile(em, height: int):
    """Tone-mapped 8-bit-ready sRGB tile of a map (cube shown as a horizontal cross)."""
    import cv2
    import numpy as np

    from ..layouts import faces_to_image
    from ..metrics import srgb_encode

    px = em.pixels[..., :3]
    if em.projection.image_ndim == 3:  # cube faces: show them as a cross
        px = faces_to_image(px, "hcross")
    img = srgb_encode(np.clip(px / (1.0 + px), 0.0, 1.0) * 1.6)  # Reinhard-ish preview
    img = np.clip(img, 0, 1).astype(np.float32)
    w = max(1, round(img.shape[1] * height / img.shape[0]))
    return cv2.resize(img, (w, height), interpolation=cv2.INTER_AREA)


def contact_sheet(maps: dict, height: int = 200):
    """Tiles side by side in two rows with their names; float RGB in [0, 1]."""
    import cv2
    import numpy as np

    tiles = []
    for name, em in maps.items():
        t = tonemap_tile(em, height)
        label = np.zeros((28, t.shape[1], 3), np.uint8)
        cv2.putText(
            label, name, (6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA
        )
        tiles.append(np.concatenate([label.astype(np.float32) / 255.0, t], axis=0))
    rows, row, width = [], [], 0
    limit = sum(t.shape[1] for t in tiles) / 2
    for t in tiles:
        row.append(t)
        width += t.shape[1]
        if width >= limit and len(rows) == 0:
            rows.append(row)
            row, width = [], 0
    if row:
        rows.append(row)
    gap = 8
    widths = [sum(t.shape[1] for t in r) + gap * (len(r) - 1) for r in rows]
    sheet = np.full((len(rows) * (tiles[0].shape[0] + gap) - gap, max(widths), 3), 0.08, np.float32)
    y = 0
    for r in rows:
        x = 0
        for t in r:
            sheet[y : y + t.shape[0], x : x + t.shape[1]] = t
            x += t.shape[1] + gap
        y += tiles[0].shape[0] + gap
    return sheet


def _label(img, texts):  # type: ignore[no-untyped-def]
    """``img`` with a bar of column labels above it (:func:`envmap.shading.output.label_image`)."""
    from ..shading.output import label_image

    return label_image(img, texts)


def _envmap_vs_raytrace_figure(scene, out_dir: str, write_image) -> None:
    """Mirror sphere ray traced vs environment mapped at growing offsets: a labelled
    figure (rows: offsets 0, 0.25, 0.5, 1 with their errors; columns: traced, mapped,
    |difference| × 4; +3 EV, Reinhard) and the error table."""
    import numpy as np

    from probes_synth.compare import envmap_vs_raytrace

    from ..metrics import srgb_decode, srgb_encode

    res = envmap_vs_raytrace(
        scene, (0.0, 0.25, 0.5, 1.0), radius=0.1, image_size=128, pixel_samples_per_axis=2
    )
    print("  mirror sphere r = 0.1, ray traced vs environment mapped (rel. RMSE of Y):")
    print("    offset " + "  ".join(f"{c.offset:6.2f}" for c in res))
    print("    error  " + "  ".join(f"{c.rel_rmse:6.3f}" for c in res))
    rows = []
    for c in res:
        tiles = [8.0 * c.traced, 8.0 * c.mapped, 32.0 * np.abs(c.traced - c.mapped)]  # +3 EV
        # 2× (nearest) so that the labels fit the 128-pixel tiles
        tiles = [np.repeat(np.repeat(srgb_encode(np.clip(t / (1 + t), 0, 1)), 2, 0), 2, 1)
                 for t in tiles]  # fmt: skip
        row = np.concatenate(tiles, axis=1)
        rows.append(_label(row, [f"offset {c.offset:.2f}", "", f"rel. RMSE {c.rel_rmse:.3f}"]))
    head = np.zeros((0, rows[0].shape[1], 3), np.float32)
    rows.insert(0, _label(head, ["ray traced", "environment mapped", "|difference| x 4"]))
    fig = np.concatenate(rows, axis=0).astype(np.float32)
    path = os.path.join(out_dir, "envmap_vs_raytrace.png")
    # tiles are display values already (sRGB-encoded Reinhard); store them as they are
    write_image(path, srgb_decode(fig).astype(np.float32), force=True)


def _shaded_demo(probe, out_dir: str) -> None:
    """Prefilter the probe (sun split, order-2 SH, Phong chain), write the chain to
    ``chain/`` (level_NN.exr + manifest.json) and shade three spheres (Phong,
    Blinn–Phong, normalised Phong) on a floor under it plus a point light, 480 × 240
    with 2 × 2 rays per pixel; writes ``shaded.exr`` (+ layers) and a labelled
    ``shaded.png``."""
    from ..prefilter import save_mipchain
    from ..shading import (
        Camera,
        Material,
        Plane,
        PointLight,
        ShadingScene,
        Sphere,
        prepare_environment,
        render,
    )
    from ..shading.output import label_preview, write_rendering

    t = time.perf_counter()
    env = prepare_environment(probe, chain_size=32)
    chain_dir = os.path.join(out_dir, "chain")
    save_mipchain(env.chain, chain_dir, force=True)
    mats = {
        "phong": Material("phong", (0.8, 0.25, 0.2), k_D=0.6, k_S=0.4, exponent=50),
        "blinn": Material("blinn_phong", (0.2, 0.5, 0.8), k_D=0.6, k_S=0.4, exponent=200),
        "norm": Material("phong", (0.9, 0.8, 0.3), k_D=0.4, k_S=0.6, exponent=200, normalized=True),
        "floor": Material("phong", (0.5, 0.5, 0.5), k_D=0.8, k_S=0.0),
    }
    shapes = (
        Sphere((1.3, 0.0, 0.0), 0.6, "phong"),
        Sphere((0.0, 0.0, 0.0), 0.6, "blinn"),
        Sphere((-1.3, 0.0, 0.0), 0.6, "norm"),
        Plane((0, -0.6, 0), (0, 1, 0), 1.0, "floor"),
    )
    cam = Camera((0.0, 0.8, -4.0), (0.0, -0.1, 0.0), width=480, height=240, fov_deg=40,
                 samples_per_axis=2)  # fmt: skip
    scene = ShadingScene(cam, shapes, mats, (PointLight((2, 3, -2), (6, 6, 6)),), env)
    r = render(scene)
    path = os.path.join(out_dir, "shaded.exr")
    png = os.path.join(out_dir, "shaded.png")
    write_rendering(r.image, path, layers=dict(r.layers), preview=png, force=True)
    label_preview(png, ["Phong h=50 kD=.6 kS=.4", "Blinn-Phong h=200", "norm. Phong h=200 kS=.6"])
    sun = "a sun split out" if env.sun is not None else "no sun"
    print(f"  prefiltered chain: {env.chain.num_levels} levels → {chain_dir}/ (manifest.json)")
    print(
        f"  shaded 3 spheres under the probe (SH + chain, {sun}), {cam.width}×{cam.height}, "
        f"2×2 rays per pixel → {path} ({time.perf_counter() - t:.2f} s)"
    )


def run(args: argparse.Namespace) -> int:
    import numpy as np

    import probes_synth as ps

    from .. import convert, projections, save
    from ..errors import UsageError
    from ..hdr.io import write_image
    from ..metrics import flux_error, srgb_decode

    if args.size < 8:
        raise UsageError(f"--size must be ≥ 8, got {args.size}")
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()
    from .synth import load_any_scene

    if args.scene is None:
        from importlib.resources import files

        from .. import load

        src = files("envmap") / "data" / DEFAULT_PROBE
        probe = convert(load(str(src)), "latlong", size=args.size, filter="area")
        what = f"the shipped real probe {DEFAULT_PROBE} (CC0)"
    elif args.scene == "patches":
        probe = ps.render(ps.DEFAULT_PROBE, "latlong", args.size, samples_per_axis=4)
        what = "the analytic 'patches' probe"
    else:
        probe = ps.render_probe(
            load_any_scene(args.scene), "latlong", args.size, samples_per_axis=2
        )
        what = f"the {args.scene!r} probe"
    dt = time.perf_counter() - t0
    print(f"read {what}, lat-long {probe.shape} ({dt:.2f} s)")
    maps = {"latlong": probe}
    for name in projections.names():
        if name == "latlong":
            continue
        t = time.perf_counter()
        out = convert(probe, name, filter=args.filter)  # size: keeps the probe's resolution
        back = convert(out, "latlong", size=args.size, filter="bilinear")
        err = float(np.max(flux_error(back, probe)))
        maps[name] = out
        print(
            f"  {name:16s} {str(list(out.shape)):16s} {1e3 * (time.perf_counter() - t):7.1f} ms"
            f"   flux round trip {100 * err:.3f} %"
        )
    for name, em in maps.items():
        path = os.path.join(args.out, f"probe_{name}.exr")
        save(em, path, force=True, layout="hcross" if em.projection.image_ndim == 3 else None)
    if args.scene != "patches":  # a scene with near geometry: the room by default
        _envmap_vs_raytrace_figure(load_any_scene(args.scene or "room"), args.out, write_image)
    _shaded_demo(probe, args.out)
    sheet = contact_sheet(maps)
    sheet_path = os.path.join(args.out, "contact_sheet.png")
    write_image(sheet_path, srgb_decode(sheet).astype(np.float32), force=True)
    print(f"wrote {len(maps)} maps and {sheet_path} in {time.perf_counter() - t0:.2f} s")
    return 0
