"""The certificate of a bench verification: a PDF an engineer can file that says
which bench was verified, with what, by which software, and what each check measured
against its tolerance.

It holds the overall verdict, the identity (bench, bench parameter set, the controller's
model source, the server's software version, profile, controller, whether it was the daily
check only, the job's times, the runs it measured), a table of the checks (measured,
expected, tolerance, unit, PASS / FAIL, detail) and a bar chart of each check's error over
its tolerance with the pass line at 1. It reads a :class:`Certificate` made from the stored
job, nothing else.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from reportlab.platypus import Flowable  # type: ignore[import-untyped]

from server.reports.pdf_kit import (
    FAIL_COLOR,
    PASS_COLOR,
    build,
    figure,
    gap,
    heading,
    is_number,
    key_values,
    para,
    pass_cell,
    sig,
    table,
    text_of,
    verdict_box,
)

WIDTH_IN = 7.0
DPI = 150
BAR_CAP = 3.0
"""Bars are drawn up to this many tolerances (a check far out would flatten the rest; its
value is written on the bar)."""


@dataclass(frozen=True)
class Certificate:
    """What a verification certificate shows, from a completed verify job."""

    job_id: int
    bench: str
    passed: bool | None
    checks: Sequence[Mapping[str, Any]]
    bench_parameters: str
    model_source: str
    software_version: str
    profile: str
    controller: str
    daily: bool
    created_by: str
    created_at: str | None
    started_at: str | None
    ended_at: str | None
    runs: Sequence[int] = ()
    """The runs the checks measured, stored on the server (none: batch simulations)."""
    stopped: str = ""
    """Why the verification stopped before its last check (empty: it did not)."""
    extra: Mapping[str, Any] = field(default_factory=dict)


def error_ratio(check: Mapping[str, Any]) -> float:
    """``|measured - expected| / tolerance`` of a check (NaN when it was not measured)."""
    measured, expected, tolerance = (check.get(k) for k in ("measured", "expected", "tolerance"))
    if not (is_number(measured) and is_number(expected) and is_number(tolerance)):
        return math.nan
    tol = float(tolerance)  # type: ignore[arg-type]  # is_number: a finite int or float
    if tol <= 0:
        return math.nan
    return abs(float(measured) - float(expected)) / tol  # type: ignore[arg-type]


def _hex(color: Any) -> str:
    """A reportlab colour as matplotlib's ``#rrggbb``."""
    return "#" + str(color.hexval())[2:]


def checks_figure(checks: Sequence[Mapping[str, Any]]) -> bytes:
    """A horizontal bar per check: its error over its tolerance, the pass line at 1."""
    names = [str(c.get("name", "")) for c in checks]
    ratios = [error_ratio(c) for c in checks]
    height = max(1.6, 0.42 * len(checks) + 0.9)
    fig = Figure(figsize=(WIDTH_IN, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.grid(True, axis="x", linewidth=0.4, alpha=0.6)
    ax.tick_params(labelsize=8)
    ys = list(range(len(checks)))
    shown = [min(r, BAR_CAP) if math.isfinite(r) else 0.0 for r in ratios]
    colours = [_hex(PASS_COLOR if c.get("passed") else FAIL_COLOR) for c in checks]
    ax.barh(ys, shown, color=colours, height=0.6)
    for y, r in zip(ys, ratios, strict=True):
        label = f"{r:.3g}" if math.isfinite(r) else "not measured"
        ax.text(
            min(r, BAR_CAP) if math.isfinite(r) else 0.0, y, f" {label}", va="center", fontsize=7.5
        )
    ax.axvline(1.0, color="black", linewidth=1.0, linestyle="--")
    ax.text(1.0, -0.9, " pass line", fontsize=7.5, va="center")
    ax.set_yticks(ys, names, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlim(0.0, BAR_CAP * 1.15)
    ax.set_ylim(len(checks) - 0.4, -1.3)
    ax.set_xlabel("|measured - expected| / tolerance (pass: at most 1)", fontsize=9)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


def _value(value: Any, unit: str) -> str:
    return sig(value, 4, unit) if is_number(value) else "not measured"


def certificate_story(cert: Certificate) -> list[Flowable]:
    kind = "daily check" if cert.daily else "full verification"
    caption = (
        f"{len(cert.checks)} check{'s' if len(cert.checks) != 1 else ''},"
        f" {sum(1 for c in cert.checks if c.get('passed'))} passed"
    )
    story: list[Flowable] = [
        para(f"Bench verification certificate: {cert.bench}", "title"),
        para(f"Verification job {cert.job_id}, {kind} (40 CFR 1066 subpart C on a sprocket bench)"),
        gap(),
        verdict_box(cert.passed, caption),
        heading("Bench and software"),
        key_values(
            [
                ("Bench", cert.bench),
                ("Bench parameter set", cert.bench_parameters),
                ("Controller model source", cert.model_source),
                ("Software (server)", f"DDTV Bench {cert.software_version}"),
                ("Profile", cert.profile),
                ("Controller", cert.controller),
                ("Kind", kind),
                ("Requested by", cert.created_by),
                ("Queued", cert.created_at),
                ("Started", cert.started_at),
                ("Ended", cert.ended_at),
                (
                    "Runs measured",
                    f"runs {', '.join(map(str, cert.runs))} on the bench (stored with their data)"
                    if cert.runs
                    else "batch simulations of the simulated bench (no runs stored)",
                ),
                *([("Stopped", cert.stopped)] if cert.stopped else []),
                *[(str(k), v) for k, v in cert.extra.items()],
            ]
        ),
        heading("Checks"),
        table(
            [
                ["Check", "Measured", "Expected", "Tolerance", "Result", "Detail"],
                *[
                    [
                        text_of(c.get("name")),
                        _value(c.get("measured"), str(c.get("unit") or "")),
                        _value(c.get("expected"), str(c.get("unit") or "")),
                        "± " + _value(c.get("tolerance"), str(c.get("unit") or "")),
                        pass_cell(bool(c.get("passed"))),
                        text_of(c.get("detail") or ""),
                    ]
                    for c in cert.checks
                ],
            ],
            [0.2, 0.12, 0.1, 0.12, 0.08, 0.38],
        ),
        gap(),
    ]
    if cert.checks:
        story += [
            heading("Each check against its tolerance"),
            figure(checks_figure(cert.checks)),
        ]
    return story


def write_certificate_pdf(cert: Certificate, path: Path) -> None:
    """The certificate of ``cert`` at ``path``."""
    build(
        path,
        certificate_story(cert),
        title=f"DDTV Bench verification certificate: {cert.bench} (job {cert.job_id})",
        footer=(
            f"DDTV Bench {cert.software_version} verification certificate:"
            f" bench {cert.bench}, job {cert.job_id}"
        ),
    )
