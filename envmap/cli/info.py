"""``envmap info IN [--json]``."""

from __future__ import annotations

import argparse
import json

HELP = "print projection, shape, statistics and flux of an environment map"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from . import add_input_options

    add_input_options(p)
    p.add_argument("--json", action="store_true", help="print JSON")


def describe(em) -> dict:
    """Statistics of an EnvMap as a JSON-ready dict (keys documented in docs/cli.md)."""
    import numpy as np

    from ..metrics import flux, luminance

    px = em.pixels
    valid = em.valid
    finite = np.isfinite(px)
    nonfinite = int(np.sum(~finite[valid]))
    y = (
        luminance(np.where(finite, px, 0.0))
        if em.channels >= 3
        else np.where(finite[..., 0], px[..., 0], 0.0)
    )
    yv = y[valid]
    om = em.solid_angle
    pos = yv[yv > 0]
    dr = float(np.log2(pos.max() / pos.min())) if pos.size else 0.0
    mean = float(np.sum(om * valid * y) / np.sum(om * valid))
    return {
        "path": em.meta.get("source"),
        "projection": em.projection.name,
        "shape": list(em.shape),
        "size": em.size,
        "channels": em.channels,
        "dtype": em.meta.get("file_dtype", str(px.dtype)),
        "layout": em.meta.get("layout"),
        "convention": em.meta.get("convention", "envmap"),
        "colorspace": em.colorspace,
        "luminance": {
            "min": float(yv.min()) if yv.size else 0.0,
            "max": float(yv.max()) if yv.size else 0.0,
            "mean_solid_angle_weighted": mean,
        },
        "dynamic_range_stops": dr,
        "solid_angle_sum_sr": float(np.sum(om * valid)),
        "solid_angle_sum_over_4pi": float(np.sum(om * valid) / (4 * np.pi)),
        "flux": [float(f) for f in flux(em)],
        "nonfinite_count": nonfinite,
        "negative_count": int(np.sum(np.where(finite, px, 0.0)[valid] < 0)),
        "world_from_probe": [list(r) for r in em.world_from_probe.tolist()],
    }


def run(args: argparse.Namespace) -> int:
    from .. import load

    em = load(args.input, args.source, convention=args.input_convention)
    info = describe(em)
    info["path"] = args.input
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    lum = info["luminance"]
    lines = [
        f"{args.input}",
        f"  projection   {info['projection']}  shape {info['shape']}  "
        f"channels {info['channels']}  dtype {info['dtype']}",
        f"  convention   {info['convention']}  layout {info['layout'] or '-'}  "
        f"colorspace {info['colorspace']}",
        f"  luminance    min {lum['min']:.4g}  max {lum['max']:.4g}  "
        f"mean (Ω-weighted) {lum['mean_solid_angle_weighted']:.4g}",
        f"  dyn. range   {info['dynamic_range_stops']:.2f} stops",
        f"  ΣΩ           {info['solid_angle_sum_sr']:.9g} sr "
        f"({info['solid_angle_sum_over_4pi']:.9f} × 4π)",
        f"  flux         {', '.join(f'{f:.6g}' for f in info['flux'])}",
        f"  non-finite   {info['nonfinite_count']}   negative {info['negative_count']}",
    ]
    print("\n".join(lines))
    return 0
