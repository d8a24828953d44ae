"""Options of batch steps: typed parsers shared by the command line and SPEC.toml.

An :class:`Option` names a step option (TOML key ``name``, CLI flag ``--name-with-dashes``)
and the parser that turns a string or TOML value into the typed value, raising
``ValueError`` (or envmap's ``UsageError`` for registry names) on a bad one.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ..errors import UsageError

if TYPE_CHECKING:
    from .steps import Step

__all__ = ["Option", "parse_options"]


def _registry_name(module: str, attr: str) -> Callable[[Any], str]:
    def parse(v: Any) -> str:
        import importlib

        reg = getattr(importlib.import_module(module), attr)
        return reg.canonical(str(v))

    return parse


def _int_ge1(v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, str)):
        raise ValueError(f"needs an integer, got {v!r}")
    n = int(v)
    if n < 1:
        raise ValueError(f"must be ≥ 1, got {n}")
    return n


def _int_ge0(v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, str)):
        raise ValueError(f"needs an integer, got {v!r}")
    n = int(v)
    if n < 0:
        raise ValueError(f"must be ≥ 0, got {n}")
    return n


def _float(v: Any) -> float:
    if isinstance(v, bool):
        raise ValueError(f"needs a number, got {v!r}")
    return float(v)


def _bool(v: Any) -> bool:
    if isinstance(v, bool):
        return v
    s = str(v).strip().lower()
    if s in ("1", "true", "yes", "on"):
        return True
    if s in ("0", "false", "no", "off"):
        return False
    raise ValueError(f"needs true or false, got {v!r}")


def _ext(v: Any) -> str:
    from ..hdr.formats import format_for_path

    e = str(v).strip().lower().lstrip(".")
    format_for_path(f"x.{e}")  # UsageError listing the valid extensions
    return e


def _rotation(v: Any) -> str:
    parts = [p for p in str(v).replace(" ", "").split(",") if p]
    if len(parts) != 3:
        raise ValueError(f"needs YAW,PITCH,ROLL in degrees, got {v!r}")
    [float(p) for p in parts]
    return ",".join(parts)


def _choice(*names: str) -> Callable[[Any], str]:
    def parse(v: Any) -> str:
        s = str(v).strip().lower()
        if s not in names:
            raise ValueError(f"must be one of {', '.join(names)}, got {v!r}")
        return s

    return parse


@dataclass(frozen=True)
class Option:
    """One option of a step: name (TOML key; CLI flag ``--name-with-dashes``), parser
    (raises ``ValueError``/``UsageError`` on a bad value), default, help."""

    name: str
    parse: Callable[[Any], Any]
    default: Any = None
    help: str = ""
    required: bool = False

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")


def parse_options(step: Step, given: Mapping[str, Any]) -> dict[str, Any]:
    """Validate ``given`` (names with ``_`` or ``-``) against ``step``; fill defaults.

    Raises
    ------
    UsageError
        An option the step does not have (with the valid ones), a bad value, or a
        missing required option.
    """
    known = {o.name: o for o in step.options}
    out: dict[str, Any] = {}
    for key, value in given.items():
        name = str(key).replace("-", "_")
        opt = known.get(name)
        if opt is None:
            valid = ", ".join(o.name for o in step.options)
            raise UsageError(f"batch {step.name}: unknown option {key!r} (valid: {valid})")
        if value is None:
            continue
        try:
            out[name] = opt.parse(value)
        except (ValueError, TypeError) as e:
            raise UsageError(f"batch {step.name}: option {name}: {e}") from None
    for o in step.options:
        if o.name not in out:
            if o.required:
                raise UsageError(f"batch {step.name}: option {o.name} ({o.flag}) is required")
            out[o.name] = o.default
    return out
