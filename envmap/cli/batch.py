"""``envmap batch`` (being built)."""

from __future__ import annotations

import argparse

from ..errors import UsageError

HELP = "(being built)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    pass


def run(args: argparse.Namespace) -> int:
    raise UsageError("envmap batch: not built yet")
