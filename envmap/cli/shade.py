"""``envmap shade``: render a scene file (or a course figure) under lights and an
environment; HDR EXR, per-term layers and a tone-mapped PNG preview."""

from __future__ import annotations

import argparse
import os
import time

HELP = (
    "render a shading scene (TOML/JSON: camera, objects, materials, lights, environment) "
    "or a course figure (--figure) to HDR EXR + per-term layers + a PNG preview"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from . import registry_choice
    from .names import registry

    FIGURES = registry("envmap.shading.figures:FIGURES")

    p.add_argument("scene", nargs="?", metavar="SCENE", help="scene file (.toml or .json)")
    p.add_argument("-o", "--output", metavar="OUT", help="output HDR image (e.g. out.exr)")
    p.add_argument("--env", metavar="PROBE", help="environment map (overrides the scene's)")
    p.add_argument(
        "--chain", metavar="CHAIN", help="prefiltered mip chain (folder or .exr) for specular"
    )
    p.add_argument("--preview", metavar="PNG", help="also write a tone-mapped preview")
    p.add_argument(
        "--figure",
        type=registry_choice(FIGURES),
        metavar="NAME",
        help="render a course figure instead of a scene: " + ", ".join(FIGURES.names()),
    )
    p.add_argument(
        "--gallery",
        metavar="DIR",
        help="render every figure (plain and under --env) as PNGs into DIR (docs/gallery)",
    )
    p.add_argument("--size", type=int, default=128, help="figure tile size (default 128)")
    p.add_argument("--no-layers", action="store_true", help="do not write per-term layers")
    p.add_argument("--exposure", type=float, default=0.0, help="preview exposure in stops")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    SPECULAR_INTEGRALS = registry("envmap.shading.specular_integrals:SPECULAR_INTEGRALS")
    p.add_argument(
        "--specular-integral",
        type=registry_choice(SPECULAR_INTEGRALS),
        metavar="HOW",
        help="IBL specular: " + ", ".join(SPECULAR_INTEGRALS.names())
        + " (overrides the scene's environment.specular_integral; default chain)",
    )
    from . import add_negative_option

    add_negative_option(p, "clamp")


def _environment(args: argparse.Namespace):
    from .. import load
    from ..shading import prepare_environment
    from ..shading.scene_io import load_chain

    if args.env is None:
        return None
    chain = load_chain(args.chain) if args.chain else None
    return prepare_environment(
        load(args.env), chain=chain, split_sun=chain is None, negative=args.negative,
        specular_integral=args.specular_integral or "chain",
    )


def run(args: argparse.Namespace) -> int:
    from ..errors import UsageError
    from ..shading.output import write_rendering

    if args.size < 8:
        raise UsageError(f"--size must be ≥ 8, got {args.size}")
    t0 = time.perf_counter()
    inputs = [x for x in (args.scene, args.env, args.chain) if x]
    if args.gallery:
        return _gallery(args, t0)
    if args.figure:
        if args.scene:
            raise UsageError("give either SCENE or --figure, not both")
        if not (args.output or args.preview):
            raise UsageError("--figure needs -o OUT.exr and/or --preview OUT.png")
        from ..shading.figures import figure, figure_labels
        from ..shading.output import label_preview

        img = figure(args.figure, _environment(args), args.size)
        written = write_rendering(
            img,
            args.output,
            preview=args.preview,
            exposure=args.exposure,
            force=args.force,
            inputs=inputs,
        )
        if args.preview:
            label_preview(args.preview, *figure_labels(args.figure))
        print(
            f"figure {args.figure}: {img.shape[1]}×{img.shape[0]} → {', '.join(written)}"
            f" ({time.perf_counter() - t0:.2f} s)"
        )
        return 0
    if not args.scene:
        raise UsageError("envmap shade needs SCENE (or --figure NAME / --gallery DIR)")
    if not (args.output or args.preview):
        raise UsageError("envmap shade needs -o OUT.exr and/or --preview OUT.png")
    from .. import load
    from ..shading import load_shading_scene, render
    from ..shading.scene_io import load_chain

    env = load(args.env) if args.env else None
    chain = load_chain(args.chain) if args.chain else None
    scene, opts = load_shading_scene(args.scene, env=env, chain=chain, negative=args.negative,
                                     specular_integral=args.specular_integral)
    r = render(scene, terms=opts["terms"], background=opts["background"], shadows=opts["shadows"])
    layers = None if args.no_layers else dict(r.layers)
    written = write_rendering(
        r.image,
        args.output,
        layers=layers,
        preview=args.preview,
        exposure=args.exposure,
        force=args.force,
        inputs=inputs,
    )
    cam = scene.camera
    print(
        f"shaded {os.path.basename(args.scene)}: {cam.width}×{cam.height}, "
        f"{cam.samples_per_axis}² samples per pixel, "
        f"{len(scene.shapes)} objects, {len(scene.lights)} lights"
        f"{', environment' if scene.environment is not None else ''} → {len(written)} files "
        f"({time.perf_counter() - t0:.2f} s)"
    )
    return 0


def _gallery(args: argparse.Namespace, t0: float) -> int:
    from ..shading.figures import FIGURES, figure, figure_labels
    from ..shading.output import label_preview, write_rendering

    os.makedirs(args.gallery, exist_ok=True)
    env = _environment(args)
    n = 0
    for name in FIGURES.names():
        variants = [("", None)]
        if env is not None and name != "envmap_vs_raytrace":
            variants.append(("_env", env))
        for suffix, e in variants:
            img = figure(name, e, args.size)
            path = os.path.join(args.gallery, f"{name}{suffix}.png")
            write_rendering(img, None, preview=path, exposure=args.exposure, force=True)
            label_preview(path, *figure_labels(name))
            n += 1
    print(f"wrote {n} figures to {args.gallery} ({time.perf_counter() - t0:.2f} s)")
    return 0
