"""``python -m envmap`` — same as the ``envmap`` console script."""

from .cli import run

run()
