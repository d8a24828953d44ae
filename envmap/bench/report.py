"""Outputs of a suite run: ``bench.json`` (everything), ``bench.csv`` (one row per
measurement), ``bench.md`` (summary tables) and one PNG per chart — all written
atomically together (:func:`envmap.hdr.atomic._write_atomically`)."""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path
from typing import Any

from ..hdr.atomic import _text_job, _write_atomically
from .core import Chart, SectionResult, pareto_front
from .machine import machine_summary
from .timing import _clean_floats, _jsonable


def to_json(record: dict[str, Any]) -> str:
    """Strict JSON (NaN/inf → null, numpy values converted)."""
    plain = json.loads(json.dumps(record, default=_jsonable))
    return json.dumps(_clean_floats(plain), indent=2, allow_nan=False, ensure_ascii=False) + "\n"


def to_csv(sections: list[SectionResult]) -> str:
    """Every row of every section; the columns are the union of the rows' scalar keys."""
    rows = [{"section": s.name, **r} for s in sections for r in s.rows]
    cols: list[str] = []
    for r in rows:
        for k, v in r.items():
            if k not in cols and not isinstance(v, (dict, list, tuple)):
                cols.append(k)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: r.get(k, "") for k in cols})
    return buf.getvalue()


def to_markdown(record: dict[str, Any], sections: list[SectionResult], charts: list[str]) -> str:
    """The run's summary: command, machine, date, then each section's tables and notes."""
    out = [
        "# envmap benchmark suite",
        "",
        f"Command: `{record['command_line']}`  ",
        f"Date: {record['date']}; total {record['total_seconds']:.0f} s; "
        f"scale {record['config']['scale']:g}, {record['config']['repeats']} timed runs "
        "per measurement after a warm-up (medians).",
        "",
        "```",
        machine_summary(record["machine"]),
        "```",
    ]
    for s in sections:
        out += ["", f"## {s.name} ({s.seconds:.0f} s)", ""]
        for t in s.tables:
            out += [t, ""]
        for n in s.notes:
            out.append(f"* {n}")
        names = [c.name for c in s.charts]
        if names:
            out += ["", "Charts: " + ", ".join(f"`{n}.png`" for n in names)]
    if charts:
        out += ["", "Charts written: " + ", ".join(charts)]
    return "\n".join(out) + "\n"


def _log_ticks(ax) -> None:  # type: ignore[no-untyped-def]
    """Labelled ticks at 1, 2 and 5 × each power of ten on both log axes (matplotlib
    labels only the powers, which leaves an axis spanning less than a decade bare)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0), numticks=30))
        axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        axis.set_minor_formatter(NullFormatter())


def _draw(chart: Chart, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5.0), dpi=110)
    allpts: list[tuple[float, float]] = []
    colours = plt.get_cmap("tab20").colors if len(chart.series) > 10 else [None] * 10
    markers = "osD^v<>ph*"
    for i, (label, pts) in enumerate(chart.series.items()):
        good = [(x, y, t) for x, y, t in pts if x > 0 and y > 0]
        if not good:
            continue
        xs, ys = [p[0] for p in good], [p[1] for p in good]
        style = markers[i % len(markers)] + ("-" if chart.lines else "")
        line = ax.plot(xs, ys, style, label=label, ms=5, alpha=0.85,
                       color=colours[i % len(colours)])  # fmt: skip
        for x, y, t in good:  # each point's own label (e.g. its exponent h)
            if t:
                ax.annotate(t, (x, y), textcoords="offset points", xytext=(3, 3), fontsize=6,
                            color=line[0].get_color(), alpha=0.9)  # fmt: skip
        allpts += list(zip(xs, ys, strict=True))
    for x, y in chart.marked:
        ax.plot([x], [y], "o", ms=12, mfc="none", mec="k", mew=1.5)
    if chart.marked:
        ax.plot([], [], "o", ms=10, mfc="none", mec="k", label="planner's choice")
    if chart.pareto:
        front = pareto_front(allpts)
        if len(front) > 1:
            ax.step(
                *zip(*front, strict=True),
                where="post",
                color="k",
                lw=1,
                ls="--",
                label="Pareto front",
            )
    ax.set_xscale("log")
    ax.set_yscale("log")
    _log_ticks(ax)
    ax.set_xlabel(chart.xlabel)
    ax.set_ylabel(chart.ylabel)
    ax.set_title(chart.title, fontsize=10)
    ax.grid(True, which="both", alpha=0.25)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, format="png")
    plt.close(fig)


def write_outputs(
    out: str | os.PathLike, record: dict[str, Any], sections: list[SectionResult], charts: bool
) -> list[Path]:
    """Write JSON, CSV, Markdown (and PNG charts) into ``out``; returns the paths."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    jobs = []
    names: list[str] = []
    if charts:
        for s in sections:
            for c in s.charts:
                names.append(f"{c.name}.png")
                jobs.append((str(d / f"{c.name}.png"), lambda tmp, c=c: _draw(c, tmp)))
    jobs += [
        (str(d / "bench.json"), _text_job(to_json(record))),
        (str(d / "bench.csv"), _text_job(to_csv(sections))),
        (str(d / "bench.md"), _text_job(to_markdown(record, sections, names))),
    ]
    _write_atomically(jobs)
    return [Path(p) for p, _ in jobs]
