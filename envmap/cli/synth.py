"""``envmap synth SCENE OUT --to PROJECTION --size N``: a probes_synth probe."""

from __future__ import annotations

import argparse
import os
import sys

HELP = "render a synthetic probe of a scene (built-in name or TOML/JSON file) to a file"


def _vec3(text: str) -> tuple[float, float, float]:
    try:
        v = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not X,Y,Z") from None
    if len(v) != 3:
        raise argparse.ArgumentTypeError(f"{text!r} is not X,Y,Z")
    return v  # type: ignore[return-value]


def add_arguments(p: argparse.ArgumentParser) -> None:
    from . import add_output_options
    from .names import registry

    # the snapshot's scene names: probes_synth imports numpy and the shading package
    names = ", ".join(registry("probes_synth.scenes:SCENES").names())
    p.add_argument("scene", metavar="SCENE", help=f"built-in scene ({names}) or a .toml/.json file")
    add_output_options(p, size_help="height in texels (default 256)")
    p.add_argument(
        "--samples-per-axis",
        type=int,
        default=4,
        metavar="K",
        help="K samples per texel axis, K² per texel in total (default %(default)s)",
    )
    p.add_argument(
        "--position",
        type=_vec3,
        default=(0.0, 0.0, 0.0),
        metavar="X,Y,Z",
        help="probe point in scene units (default 0,0,0)",
    )
    p.add_argument("--seed", type=int, default=0, help="sampling seed (default %(default)s)")


def load_any_scene(spec: str):
    """A built-in scene by name, else a scene file; errors name the file."""
    from probes_synth import SceneError, get_scene, load_scene, scene_names

    from ..errors import InputFileError

    if spec in scene_names():
        return get_scene(spec)
    if not os.path.exists(spec):
        import difflib

        from ..errors import UsageError

        close = difflib.get_close_matches(spec, scene_names(), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise UsageError(
            f"{spec}: not a built-in scene ({', '.join(scene_names())}) nor a file{hint}"
        )
    try:
        return load_scene(spec)
    except OSError as e:
        raise InputFileError(f"{spec}: cannot read: {e.strerror or e}") from None
    except SceneError as e:  # a bad scene file is a bad input file (exit 1)
        msg = str(e)
        raise InputFileError(msg if msg.startswith(spec) else f"{spec}: {msg}") from None


def run(args: argparse.Namespace) -> int:
    from .. import save
    from ..errors import UsageError

    args.size = 256 if args.size is None else args.size
    if args.size < 1 or args.samples_per_axis < 1:
        raise UsageError(
            f"--size and --samples-per-axis must be ≥ 1, got {args.size}, {args.samples_per_axis}"
        )
    from probes_synth import render_probe

    scene = load_any_scene(args.scene)
    em = render_probe(
        scene,
        args.to,
        args.size,
        position=args.position,
        samples_per_axis=args.samples_per_axis,
        seed=args.seed,
    )
    em = em.with_meta(provenance=(f"envmap synth {args.scene}",) + tuple(em.meta["provenance"]))
    save(em, args.output, layout=args.layout, force=args.force)
    print(
        f"{args.output}: {args.scene} → {em.projection.name}{list(em.shape)}, "
        f"flux {', '.join(f'{f:.4g}' for f in em.flux())}",
        file=sys.stdout,
    )
    return 0
