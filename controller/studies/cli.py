"""``ddtv study run|report``: the study commands (docs/studies.md).

Exit status: 0 every variant has its row (an unstable variant is a result, not a failure);
2 bad input (the study file's entry named, nothing run); 5 the scheduler cannot be reached
or has no workers.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from controller.data.errors import InputError
from controller.studies.model import Study, parse_study

EXIT_OK, EXIT_INPUT, EXIT_UNREACHED = 0, 2, 5


def load_study(path: str) -> Study:
    """The study file at ``path`` (YAML, or JSON when it ends in .json)."""
    file = Path(path)
    if not file.is_file():
        raise InputError(path, "(file)", "no such file")
    return parse_study(path, file.read_bytes())


def _count(option: str, most: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise InputError("command line", option, "must be a whole number") from None
        if not 1 <= n <= most:
            raise InputError("command line", option, f"must be between 1 and {most}")
        return n

    return parse


def cmd_study_run(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from controller.studies.runner import ClusterError, run_study

    if args.scheduler is not None and not args.scheduler.startswith(("tcp://", "tls://")):
        raise InputError("command line", "--scheduler", "must be tcp://HOST:PORT")
    study = load_study(args.study)
    try:
        outcome = run_study(
            study,
            Path(args.out),
            source=args.study,
            scheduler=args.scheduler,
            workers=args.workers,
            resume=args.resume,
            batch_size=args.batch_size,
            show_progress=not args.no_progress,
            on_start=_announce,
        )
    except ClusterError as err:
        print(f"ddtv study: {err}", file=sys.stderr)
        return EXIT_UNREACHED
    if args.json:
        json.dump(asdict(outcome), sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        statuses = ", ".join(f"{n} {s}" for s, n in sorted(outcome.statuses.items()))
        print(
            f"study {study.name}: {outcome.n_variants} variants ({statuses}); ran"
            f" {outcome.n_run} ({outcome.n_skipped} stored) in {outcome.wall_s:.1f} s on"
            f" {outcome.cluster}, {outcome.tasks} tasks; results in {outcome.out_dir}"
        )
    return EXIT_OK


def _announce(cluster: str, workers: int, dashboard: str | None, notes: Sequence[str]) -> None:
    """What the study runs on, on stderr before the bar."""
    print(f"ddtv study: cluster {cluster}, {workers} workers", file=sys.stderr)
    if dashboard:
        print(f"ddtv study: Dask dashboard {dashboard}", file=sys.stderr)
    for note in notes:
        print(f"ddtv study: {note}", file=sys.stderr)


def cmd_study_report(args: argparse.Namespace) -> int:
    from controller.studies.report import load_report, report_html
    from controller.studies.report_pdf import write_pdf

    out = Path(args.out)
    if out.suffix.lower() not in (".pdf", ".html"):
        raise InputError("command line", "--out", "must end in .pdf or .html")
    report = load_report(Path(args.dir))
    try:
        if out.suffix.lower() == ".pdf":
            write_pdf(report, out)
        else:
            out.write_text(report_html(report), encoding="utf-8")
    except OSError as err:
        raise InputError(str(out), "(file)", f"cannot write: {err.strerror}") from None
    print(f"report: {out}")
    return EXIT_OK


def add_study_parser(subparsers: Any) -> None:
    """``ddtv study run`` and ``ddtv study report`` on ``ddtv``'s subcommands."""
    study = subparsers.add_parser(
        "study", help="many batch simulations at once, on a Dask cluster (ddtv study run ...)"
    )
    actions = study.add_subparsers(dest="action", required=True)
    run = actions.add_parser("run", help="run every variant of a study file (YAML or JSON)")
    run.add_argument("study", metavar="STUDY.yaml", help="the study file (docs/studies.md)")
    run.add_argument("--out", required=True, metavar="DIR", help="results.parquet, study.json")
    where = run.add_mutually_exclusive_group()
    where.add_argument(
        "--scheduler", metavar="tcp://HOST:PORT", help="a running Dask scheduler's address"
    )
    where.add_argument(
        "--workers",
        type=_count("--workers", 1024),
        help="worker processes of the local cluster (default: one per core)",
    )
    run.add_argument(
        "--resume", action="store_true", help="run only the variants DIR has no results for"
    )
    run.add_argument(
        "--batch-size",
        type=_count("--batch-size", 100_000),
        default=None,
        metavar="N",
        help="variants a task (default: about 1 s of work a task)",
    )
    run.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    run.add_argument("--json", action="store_true", help="print how the study went as JSON")
    run.set_defaults(func=cmd_study_run)
    report = actions.add_parser(
        "report", help="a study's table, sensitivity ranking and plots (PDF or HTML)"
    )
    report.add_argument("dir", metavar="DIR", help="the study's directory (ddtv study run --out)")
    report.add_argument("--out", required=True, metavar="FILE.pdf|.html", help="the report")
    report.set_defaults(func=cmd_study_report)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise InputError("command line", self.prog, message)


def main(argv: Sequence[str] | None = None) -> int:
    """``ddtv study ...`` on its own (``python -m controller.studies.cli study run ...``),
    until ``ddtv`` registers :func:`add_study_parser`."""
    parser = _Parser(prog="ddtv")
    add_study_parser(parser.add_subparsers(dest="command", required=True, parser_class=_Parser))
    try:
        args = parser.parse_args(argv)
        return int(args.func(args))
    except InputError as err:
        print(f"ddtv: error: {err}", file=sys.stderr)
        return EXIT_INPUT


if __name__ == "__main__":
    raise SystemExit(main())
