"""``ddtv controller``: the worker process, a standalone run, and stop/e-stop of a run.

    ddtv controller --server URL --token T [--bench NAME]     serve a campaign server
    ddtv controller run --bench sim --profile 30t --cycle slopes --out DIR [--pace fast]
    ddtv controller stop DIR | ddtv controller estop DIR      stop the run writing to DIR

A standalone run e-stops on SIGINT (Ctrl-C) and SIGTERM; its directory then holds what was
measured up to that point, marked with the reason.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from types import FrameType
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn

from controller.data.builtin import load_bench, load_profile
from controller.data.course_run import load_run_ground
from controller.data.errors import InputError
from controller.hw.interface import BACKENDS, open_backend
from controller.io.cli_out import dump_json, print_summary
from controller.rt.engine import ESTOP_FILE, STOP_FILE, Outcome, RunEngine
from controller.vocabulary import ControlLaw, Pace


def add_backend_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--bench",
        default="sim",
        choices=list(BACKENDS),
        help="bench backend: sim (simulated bench on a virtual CAN bus) or can",
    )
    add_can_arguments(p)


def add_can_arguments(p: argparse.ArgumentParser) -> None:
    """The ``can`` backend's options (python-can's interface, channel, bitrate, config)."""
    p.add_argument("--can-interface", help="python-can interface (socketcan, pcan, ...)")
    p.add_argument("--can-channel", help="python-can channel (can0, PCAN_USBBUS1, ...)")
    p.add_argument("--can-bitrate", type=int, default=1_000_000)
    p.add_argument("--can-config", help="python-can configuration file")


def backend_options(args: argparse.Namespace, pace: str, log_path: Path | None) -> dict[str, Any]:
    """Options of ``open_backend`` from the command line (CAN options only for ``can``)."""
    options: dict[str, Any] = {"pace": pace, "log_path": log_path}
    if args.bench == "can":
        options.update(can_options(args))
    return options


def can_options(args: argparse.Namespace) -> dict[str, Any]:
    """The ``can`` backend's options given on the command line (:func:`add_can_arguments`)."""
    options: dict[str, Any] = {}
    for key, attr in (
        ("interface", "can_interface"),
        ("channel", "can_channel"),
        ("bitrate", "can_bitrate"),
        ("config_file", "can_config"),
    ):
        value = getattr(args, attr, None)
        if value is not None:
            options[key] = value
    return options


def add_run_arguments(sub: Any) -> None:
    run = sub.add_parser("run", help="run one test standalone and write DIR")
    add_backend_arguments(run)
    run.add_argument("--profile", required=True, help="built-in name or profile JSON")
    run.add_argument(
        "--cycle",
        required=True,
        help="built-in cycle or course (sand-hill), or a CSV (a course if its first column is s_m)",
    )
    run.add_argument(
        "--terrain",
        default=None,
        help="built-in terrain (hard, dry-sand, ...) or terrain JSON file (default hard)",
    )
    run.add_argument(
        "--bench-params",
        default="paper",
        help="bench parameters: built-in name or bench JSON (default paper)",
    )
    run.add_argument(
        "--controller",
        default=str(ControlLaw.SPEED_TRACKING),
        choices=[str(law) for law in ControlLaw],
    )
    run.add_argument(
        "--pace",
        default=str(Pace.REALTIME),
        choices=[str(p) for p in Pace],
        help="realtime (500 Hz), lockstep (over the bus, frame for frame, as fast as it goes) "
        "or fast (the batch simulator; simulated bench only)",
    )
    run.add_argument("--initial-speed-kmh", type=float, default=None)
    run.add_argument("--out", required=True, metavar="DIR")
    run.add_argument("--json", action="store_true", help="print the summary as JSON")
    for name, help_text in (
        ("stop", "controlled stop of the run writing to DIR"),
        ("estop", "emergency stop of the run writing to DIR"),
    ):
        p = sub.add_parser(name, help=help_text)
        p.add_argument("dir", metavar="DIR")


def cmd_run(args: argparse.Namespace) -> int:
    profile = load_profile(args.profile)
    bench = load_bench(args.bench_params)
    cycle, ground = load_run_ground(
        args.cycle, args.terrain, profile.drive_wheel_radius_m, bench.sample_rate_hz
    )
    out = Path(args.out)
    pace = Pace(args.pace)
    try:
        backend = open_backend(args.bench, **backend_options(args, pace, out / "can.blf"))
    except ValueError as err:
        raise InputError("command line", "--pace", str(err)) from None
    engine = RunEngine(
        backend,
        profile,
        bench,
        cycle,
        out,
        law=args.controller,
        pace=args.pace,
        initial_speed_kmh=args.initial_speed_kmh,
        terrain=ground.terrains.soils[0] if ground.course is None else None,
        course=ground.course,
    )

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        engine.request_estop("e-stop", f"signal {signal.Signals(signum).name}")

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    progress = ProgressLine(engine) if not args.json else None
    try:
        outcome = engine.run()
    finally:
        if progress is not None:
            progress.close()
        for s, handler in previous.items():
            signal.signal(s, handler)
    summary = outcome.summary
    if args.json:
        dump_json(summary, sys.stdout)
    else:
        print(
            f"run {outcome.label}: {outcome.detail}; {outcome.samples} samples "
            f"({outcome.cycle_samples} of the cycle); safe state "
            f"{'reached' if outcome.safe_state else 'NOT confirmed'}; files in {out}"
        )
        if outcome.cycle_samples > 1:
            summary.setdefault("unstable_at_s", None)
            print_summary(summary, sys.stdout)
        ls = summary["loop_stats"]
        print(
            f"  loop     period error p99 {ls['period_error_p99_us']} us, p99.9 "
            f"{ls['period_error_p999_us']} us, max {ls['period_error_max_us']} us, "
            f"overruns {ls['overruns']}; compute p99 {ls['compute_p99_us']} us"
        )
    return exit_code(outcome)


class ProgressLine:
    """A live line on the terminal (stderr, only when it is one): run time out of the
    cycle's, the phase, and mu so far (raw |mu| <= 2 %)."""

    def __init__(self, engine: RunEngine, period_s: float = 0.2) -> None:
        self.engine = engine
        self.console = Console(stderr=True)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if self.console.is_terminal:
            self._thread = threading.Thread(
                target=self._run, args=(period_s,), name="progress", daemon=True
            )
            self._thread.start()

    def _run(self, period_s: float) -> None:
        h = self.engine.h
        total = (self.engine.cycle.n_samples - 1) * h
        with Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            TextColumn("{task.fields[time]}"),
            TextColumn("{task.fields[phase]}"),
            TextColumn("{task.fields[mu]}"),
            console=self.console,
            transient=True,
        ) as bar:
            task = bar.add_task("run", total=total, time="", phase="", mu="")
            while not self._stop.wait(period_s):
                p = self.engine.progress()
                t = min(p.k * h, total)
                mu = (
                    ""
                    if p.mu_within_2pct is None
                    else f"mu within 2 %: {100 * p.mu_within_2pct:.2f} %"
                )
                bar.update(
                    task, completed=t, time=f"{t:6.1f} / {total:.1f} s", phase=p.phase, mu=mu
                )

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)


def exit_code(outcome: Outcome) -> int:
    """0 completed, 4 aborted (stop paths), 5 failed or no safe state confirmed."""
    if outcome.status == "completed" and outcome.safe_state:
        return 0
    if outcome.status == "aborted" and outcome.safe_state:
        return 4
    return 5


def cmd_stop_file(args: argparse.Namespace) -> int:
    directory = Path(args.dir)
    if not (directory / "meta.json").is_file():
        raise InputError(str(directory), "DIR", "not a run directory (no meta.json)")
    name = ESTOP_FILE if args.action == "estop" else STOP_FILE
    (directory / name).touch()
    print(f"{args.action} requested for the run in {directory}")
    return 0
