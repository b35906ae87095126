"""``ddtv bench identify|verify`` and ``ddtv sim-bench``: knowing the bench."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from controller import __version__
from controller.cli.common import (
    EXIT_ABORTED,
    EXIT_CHECK_FAILED,
    EXIT_OK,
    EXIT_UNREACHED,
    _Parser,
)
from controller.control.records import LAWS
from controller.data.builtin import load_bench, load_profile
from controller.data.errors import InputError
from controller.io.cli_out import dump_json
from controller.vocabulary import ControlLaw, Pace

if TYPE_CHECKING:
    from controller.data.bench import BenchConfig
    from controller.hw.interface import BenchBackend
    from controller.procedures.experiments import Experiment
    from controller.procedures.identification import BenchIdentification


def add_bench_commands(sub: Any) -> None:
    """``bench identify``, ``bench verify`` and ``sim-bench``."""
    bench_cmd = sub.add_parser(
        "bench", help="know the bench: identify its own dynamics (ddtv bench identify ...)"
    )
    bench_actions = bench_cmd.add_subparsers(dest="action", required=True, parser_class=_Parser)
    ident = bench_actions.add_parser(
        "identify",
        help="run the identification experiments and fit the bench's model per side",
    )
    ident.add_argument("--bench", required=True, help="built-in name or bench JSON")
    _add_bench_backend_arguments(
        ident,
        fast="the simulated plant, no bus",
        runs="each experiment a run of the 500 Hz loop over the bus",
        what="experiments'",
    )
    ident.add_argument(
        "--out", metavar="FILE", help="write the bench with its model section set to FILE"
    )
    ident.add_argument("--json", action="store_true", help="print the identification as JSON")
    ident.set_defaults(func=cmd_bench_identify)
    ver = bench_actions.add_parser(
        "verify",
        help="the verification checks labs run before they trust a test (exit 6: one failed)",
    )
    ver.add_argument("--bench", required=True, help="built-in name or bench JSON")
    ver.add_argument("--profile", required=True, help="the vehicle the bench emulates")
    ver.add_argument("--controller", default=ControlLaw.SPEED_TRACKING.value, choices=list(LAWS))
    ver.add_argument(
        "--daily", action="store_true", help="the daily check only (one short coastdown)"
    )
    _add_bench_backend_arguments(
        ver,
        fast="batch simulations, no bus",
        runs="each check's runs on the 500 Hz loop over the bus, the bench starting at rest",
        what="checks'",
    )
    ver.add_argument("--json", action="store_true", help="print the checks as JSON")
    ver.set_defaults(func=cmd_bench_verify)

    simb = sub.add_parser(
        "sim-bench",
        help="a simulated bench as a CAN node of its own on a ddtv_unix bus (until Ctrl-C)",
    )
    simb.add_argument(
        "--channel", required=True, metavar="DIR", help="the ddtv_unix bus: a directory"
    )
    simb.add_argument(
        "--bench", default="paper", help="its plant: built-in name or bench JSON (default paper)"
    )
    simb.add_argument(
        "--profile", default="20t", help="the test object whose drives it simulates (default 20t)"
    )
    simb.set_defaults(func=cmd_sim_bench)


def _add_bench_backend_arguments(
    p: argparse.ArgumentParser, *, fast: str, runs: str, what: str
) -> None:
    """``ddtv bench identify``/``verify``: where the runs go (--backend, --pace, --runs-dir
    and the CAN options); ``fast`` and ``runs`` say what pace fast and a bus pace do."""
    from controller.rt.cli import add_can_arguments

    p.add_argument(
        "--backend",
        default="sim",
        choices=["sim", "can"],
        help="sim: the simulated bench (its plant is the bench JSON's); can: real hardware",
    )
    p.add_argument(
        "--pace",
        choices=[str(pace) for pace in Pace],
        default=None,
        help=f"sim: fast (default: {fast}), lockstep or realtime ({runs}); can: realtime "
        "(the default)",
    )
    p.add_argument(
        "--runs-dir",
        default="runs",
        help=f"where the {what} run directories go, on a bus (default: runs)",
    )
    add_can_arguments(p)


def cmd_bench_identify(args: argparse.Namespace) -> int:
    import datetime as dt
    import json

    from controller.hw.dbc import can_resolution
    from controller.sim.procedures import identify_bench

    bench = load_bench(args.bench)
    pace = _bench_pace(args)

    def progress(i: int, n: int, experiment: Experiment) -> None:
        print(f"identify: experiment {i}/{n}: {experiment.name}", file=sys.stderr, flush=True)

    stamp = dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    if pace == Pace.FAST:
        result = identify_bench(bench, can_resolution(), progress)
    else:
        from controller.rt.cli import exit_code
        from controller.rt.experiments import ExperimentAbortedError

        try:
            result = _identify_on_bus(args, bench, pace, stamp, progress)
        except ExperimentAbortedError as err:
            # what was measured stays in the experiment's run directory; the bench is safe
            print(f"ddtv bench identify: {err}", file=sys.stderr)
            return exit_code(err.outcome) if err.outcome.reason is not None else EXIT_ABORTED
        except ConnectionError as err:  # the loop's process could not open the bench
            print(f"ddtv bench identify: the bench could not be opened: {err}", file=sys.stderr)
            return EXIT_UNREACHED
    source = (
        f"identified {stamp} by ddtv {__version__} bench identify"
        f" (backend {args.backend}, pace {pace}, bench {bench.name})"
    )
    doc = result.as_dict()
    if args.out:
        data = bench.model_dump(mode="json")
        data["model"] = result.model_section(source)
        Path(args.out).write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    if args.json:
        dump_json(doc, sys.stdout)
        return EXIT_OK
    print(f"Identification of bench {bench.name} ({args.backend}):")
    names = (
        ("inertia_kg_m2", "inertia", "kg m^2"),
        ("viscous_damping_nm_s_rad", "viscous damping", "N m s/rad"),
        ("coulomb_friction_nm", "Coulomb friction", "N m"),
        ("command_delay_samples", "command delay", "samples"),
        ("dynamometer_time_constant_s", "dynamometer time constant", "s"),
    )
    for side in ("left", "right"):
        values = doc["identified"][side]
        print(f"  {side}")
        for key, label, unit in names:
            v = values[key]
            print(f"    {label:<27} {v['value']:.6g} +- {v['standard_error']:.2g} {unit}")
    if args.out:
        print(f"  written: {args.out} (model section; plant unchanged)")
    return EXIT_OK


def _identify_on_bus(
    args: argparse.Namespace,
    bench: BenchConfig,
    pace: Pace,
    stamp: str,
    progress: Callable[[int, int, Experiment], None],
) -> BenchIdentification:
    """The experiments as runs of the 500 Hz loop on ``args.backend``, each in a directory
    of ``RUNS_DIR/identify-STAMP/`` (run file, CAN log, loop statistics)."""
    from controller.rt.experiments import identify_on_bench

    make_backend = _backend_factory(args, pace)
    record = Path(args.runs_dir) / f"identify-{stamp.replace(':', '')}"
    try:
        result = identify_on_bench(make_backend, bench, record, pace, progress)
    finally:
        print(f"identify: the experiments' runs are in {record}", file=sys.stderr, flush=True)
    return result


def cmd_sim_bench(args: argparse.Namespace) -> int:
    import logging

    from controller.hw.sim_process import serve_standalone

    bench, profile = load_bench(args.bench), load_profile(args.profile)
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s: %(message)s")
    print(
        f"simulated bench {bench.name} ({profile.name}'s drives) on ddtv_unix {args.channel};"
        " Ctrl-C ends it",
        file=sys.stderr,
        flush=True,
    )
    left = serve_standalone(args.channel, profile, bench)
    print(
        f"simulated bench ended: shaft speeds {left.omega_rad_s[0]:.4g}, "
        f"{left.omega_rad_s[1]:.4g} rad/s, dynamometer torque {left.dyno_torque_nm[0]:.4g}, "
        f"{left.dyno_torque_nm[1]:.4g} N m, drive status {left.status}, e-stop {left.estop}",
        file=sys.stderr,
    )
    return EXIT_OK


def _bench_pace(args: argparse.Namespace) -> Pace:
    """``--pace`` of ``bench identify|verify``: fast on the simulated bench by default, a bench
    on CAN at realtime only."""
    pace = Pace(args.pace) if args.pace else (Pace.REALTIME if args.backend == "can" else Pace.FAST)
    if args.backend == "can" and pace != Pace.REALTIME:
        raise InputError("--pace", str(pace), "a bench on CAN runs at realtime only")
    return pace


def _backend_factory(
    args: argparse.Namespace, pace: Pace, **extra: Any
) -> Callable[[Path], BenchBackend]:
    """A fresh ``args.backend`` per run (its CAN log in the run's directory); the options are
    checked up front."""
    from controller.hw.interface import open_backend
    from controller.rt.cli import can_options

    options = {**(can_options(args) if args.backend == "can" else {}), **extra}
    try:
        open_backend(args.backend, pace=pace, **options)
    except ValueError as err:
        raise InputError("command line", "--backend", str(err)) from None

    def make_backend(out_dir: Path) -> BenchBackend:
        return open_backend(args.backend, pace=pace, log_path=out_dir / "can.blf", **options)

    return make_backend


def cmd_bench_verify(args: argparse.Namespace) -> int:
    import datetime as dt

    from controller.hw.dbc import can_resolution
    from controller.sim.procedures import verify_bench

    bench, profile = load_bench(args.bench), load_profile(args.profile)
    pace = _bench_pace(args)

    def progress(i: int, n: int, name: str) -> None:
        print(f"verify: check {i}/{n}: {name}", file=sys.stderr, flush=True)

    if pace == Pace.FAST:
        doc = verify_bench(
            profile, bench, args.controller, can_resolution(), progress, daily_only=args.daily
        )
    else:
        from controller.rt.experiments import BenchRuns

        # the simulated bench starts each run at rest, as a real one: the spin-ups run too
        extra = {"start_at_rest": True} if args.backend == "sim" else {}
        stamp = dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H%M%SZ")
        record = Path(args.runs_dir) / f"verify-{stamp}"
        runs = BenchRuns(
            _backend_factory(args, pace, **extra), profile, bench, args.controller, record, pace
        )
        try:
            doc = verify_bench(
                profile,
                bench,
                args.controller,
                can_resolution(),
                progress,
                daily_only=args.daily,
                runs=runs,
            )
        except ConnectionError as err:  # the loop's process could not open the bench
            print(f"ddtv bench verify: the bench could not be opened: {err}", file=sys.stderr)
            return EXIT_UNREACHED
        finally:
            print(f"verify: the checks' runs are in {record}", file=sys.stderr, flush=True)
        doc["runs"] = [str(path) for path in runs.runs]
    if args.json:
        dump_json(doc, sys.stdout)
    else:
        print(f"Verification of bench {bench.name} emulating {profile.name} ({args.controller}):")
        for c in doc["checks"]:
            verdict = "pass" if c["passed"] else "FAIL"
            print(
                f"  {verdict}  {c['name']:<36} {c['measured']:.4g} {c['unit']}"
                f" (tolerance {c['tolerance']:g})"
            )
        if "stopped" in doc:
            print(f"the verification stopped: {doc['stopped']}")
        print("all checks passed" if doc["passed"] else "a check failed")
    if "stopped" in doc:  # what was measured stays in the runs' directories
        return EXIT_ABORTED if doc["safe_state"] else EXIT_UNREACHED
    return EXIT_OK if doc["passed"] else EXIT_CHECK_FAILED
