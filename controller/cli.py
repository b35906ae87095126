"""The ``ddtv`` command line.

Exit status: 0 success; 2 bad input (one line on stderr naming the file, field and rule);
3 the run went unstable (reported in the output, not a crash); 6 a verification check failed
(``ddtv bench verify``).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from controller import __version__
from controller.control.records import LAWS
from controller.data.builtin import load_bench, load_cycle, load_profile
from controller.data.errors import InputError
from controller.io.cli_out import dump_json, print_summary
from controller.physics.eri import eri_breakdown
from controller.physics.steering import steering_breakdown
from controller.vocabulary import Pace

if TYPE_CHECKING:
    from controller.data.bench import BenchConfig
    from controller.hw.interface import BenchBackend
    from controller.sim.experiments import BenchIdentification, Experiment

EXIT_OK, EXIT_INPUT, EXIT_UNSTABLE, EXIT_ABORTED, EXIT_UNREACHED, EXIT_CHECK_FAILED = (
    0,
    2,
    3,
    4,
    5,
    6,
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise InputError("command line", self.prog, message)


def _parse_windows(text: str) -> list[tuple[float, float]]:
    windows = []
    for part in text.split(","):
        try:
            a, b = (float(x) for x in part.split("-"))
        except ValueError:
            raise InputError("--windows", part, "each window is START-END in seconds") from None
        if not b > a:
            raise InputError("--windows", part, "END must be after START")
        windows.append((a, b))
    return windows


def cmd_eri(args: argparse.Namespace) -> int:
    profile = load_profile(args.profile)
    breakdown = eri_breakdown(profile, paper_literal=args.paper_literal)
    steering = steering_breakdown(profile, paper_literal=args.paper_literal)
    if args.json:
        dump_json(breakdown.as_dict() | steering, sys.stdout)
        return EXIT_OK
    rows = [
        (
            "body",
            breakdown.body,
            "(m - 2 m_track) R^2" + ("" if not args.paper_literal else " [paper: m R^2]"),
        ),
        ("track front (per side)", breakdown.track_front, "2 m_f R^2 (1 - cos phi_A)"),
        ("track upper (per side)", breakdown.track_upper, "4 m_u R^2"),
        ("track rear (per side)", breakdown.track_rear, "2 m_r R^2 (1 - cos phi_D)"),
        ("track lower (per side)", breakdown.track_lower, "ground run at rest"),
        ("track (per side)", breakdown.track_side, "eq. (10)"),
        (
            "road wheels (per side)",
            breakdown.roadwheels_side,
            "eq. (12)" + (" [paper: r2^2/r1^2]" if args.paper_literal else ", (R/r1)^2"),
        ),
        ("total", breakdown.total, "eq. (13)"),
        ("per side (delta = 0.5)", breakdown.side, "eq. (20)"),
    ]
    print(f"ERI of {args.profile} at the drive wheels (kg m^2)")
    if steering:  # docs/physics.md §16.1
        rows += [
            ("yaw inertia I_z", steering["yaw_inertia"], "vehicle, about the vertical axis"),
            ("steering J_ll = J_rr", steering["steering_own"], "m_b R^2/4 + I_z R^2/B^2 + J_s"),
            ("steering J_lr", steering["steering_cross"], "m_b R^2/4 - I_z R^2/B^2"),
        ]
    for name, value, note in rows:
        print(f"  {name:<24} {value:>10.2f}   {note}")
    return EXIT_OK


def cmd_simulate(args: argparse.Namespace) -> int:
    from controller.analysis.summary import AnalysisSettings, summarise
    from controller.io.csv_out import CsvSink
    from controller.sim.run import simulate

    if args.initial_speed_kmh is not None and not abs(args.initial_speed_kmh) <= 150.0:
        raise InputError("command line", "--initial-speed-kmh", "must be a number within +-150")
    profile = load_profile(args.profile)
    bench = load_bench(args.bench)
    cycle = load_cycle(args.cycle, bench.sample_rate_hz)
    windows = _parse_windows(args.windows) if args.windows else None
    settings = AnalysisSettings(windows=windows) if windows else AnalysisSettings()
    sink = CsvSink(Path(args.out)) if args.out else None
    try:
        run = simulate(
            profile,
            bench,
            cycle,
            args.controller,
            initial_speed_kmh=args.initial_speed_kmh,
            paper_literal_eri=args.paper_literal_eri,
            sink=sink.write if sink else None,
            keep_rows=False,
            settings=settings,
        )
    finally:
        if sink:
            sink.close()
    summary = summarise(run, settings.windows)
    if args.json:
        dump_json(summary, sys.stdout)
    else:
        print_summary(summary, sys.stdout)
    return EXIT_UNSTABLE if run.status == "unstable" else EXIT_OK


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


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="ddtv",
        description="DDTV Bench: dynamic load emulation for "
        "dual-motor electric-drive tracked vehicles",
    )
    parser.add_argument("--version", action="version", version=f"ddtv {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    eri = sub.add_parser("eri", help="equivalent rotational inertia breakdown, eqs. (4)-(13)")
    eri.add_argument("profile", metavar="PROFILE", help="built-in name (20t, 30t) or JSON file")
    eri.add_argument("--json", action="store_true", help="print the breakdown as JSON")
    eri.add_argument(
        "--paper-literal",
        action="store_true",
        help="use the printed eqs. (5) and (12) instead of the corrected physics",
    )
    eri.set_defaults(func=cmd_eri)

    sim = sub.add_parser("simulate", help="run a cycle on the simulated bench, print the analysis")
    sim.add_argument("--profile", required=True, help="built-in name or profile JSON file")
    sim.add_argument("--cycle", required=True, help="built-in name (straight, slopes) or CSV")
    sim.add_argument("--bench", default="paper", help="built-in name (paper, combined) or JSON")
    sim.add_argument("--controller", default="speed-tracking", choices=list(LAWS))
    sim.add_argument("--out", metavar="OUT.csv", help="write every 500 Hz sample to OUT.csv")
    sim.add_argument("--json", action="store_true", help="print the analysis summary as JSON")
    sim.add_argument(
        "--initial-speed-kmh",
        type=float,
        default=None,
        help="start speed (default: first target speed; rest for replay)",
    )
    sim.add_argument(
        "--paper-literal-eri",
        action="store_true",
        help="emulate the inertia of the printed eqs. (5) and (12)",
    )
    sim.add_argument("--windows", help="Table 3 style windows, e.g. 3-4,20-21 (seconds)")
    sim.set_defaults(func=cmd_simulate)

    cd = sub.add_parser(
        "coastdown-fit", help="road-load coefficients A, B, C from a recorded coastdown CSV"
    )
    cd.add_argument("file", metavar="FILE.csv", help="columns t_s,v_kmh (a roll-out)")
    mass = cd.add_mutually_exclusive_group()
    mass.add_argument("--profile", help="take the effective mass from this profile (J_total / R^2)")
    mass.add_argument("--mass-kg", type=float, help="the effective mass (kg)")
    cd.add_argument("--json", action="store_true", help="print the fit as JSON")
    cd.set_defaults(func=cmd_coastdown_fit)

    camp = sub.add_parser("campaign", help="run the paper's Table 2 campaign and print mu")
    camp.add_argument("--bench", default="paper")
    camp.add_argument("--controller", default="speed-tracking", choices=list(LAWS))
    camp.add_argument("--json", action="store_true")
    camp.set_defaults(func=cmd_campaign)

    ctl = sub.add_parser(
        "controller",
        help="the controller worker: serve a server, or run one test (ddtv controller run ...)",
    )
    from controller.rt.cli import add_backend_arguments, add_run_arguments

    add_backend_arguments(ctl)
    ctl.add_argument("--server", help="campaign server websocket URL")
    ctl.add_argument("--token", help="the bench's access token (default: $DDTV_TOKEN)")
    ctl.add_argument("--runs-dir", default="runs", help="where run directories are written")
    ctl.add_argument("--name", default=None, help="this bench's name for the server")
    actions = ctl.add_subparsers(dest="action", parser_class=_Parser)
    add_run_arguments(actions)
    ctl.set_defaults(func=cmd_controller)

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
    ver.add_argument("--controller", default="speed-tracking", choices=list(LAWS))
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

    val = sub.add_parser(
        "validate-model", help="Section 6.2: replay recorded drive torques and compare bench speeds"
    )
    val.add_argument("--profile", required=True)
    val.add_argument("--recorded", required=True, help="recorded-run CSV (see README)")
    val.add_argument("--bench", default="paper")
    val.add_argument("--controller", default="speed-tracking", choices=list(LAWS))
    val.add_argument("--json", action="store_true")
    val.set_defaults(func=cmd_validate_model)

    _add_course_commands(sub)

    from server.cli import add_server_commands

    add_server_commands(sub)
    return parser


def _add_course_commands(sub: Any) -> None:
    """``ddtv course from-gpx``: a GPS route to a course CSV (docs/formats.md, "Courses")."""
    from controller.data.gpx import DEFAULT_SMOOTH_M, DEFAULT_V_KMH

    course = sub.add_parser("course", help="courses by distance (ddtv course from-gpx ...)")
    actions = course.add_subparsers(dest="action", required=True, parser_class=_Parser)
    gpx = actions.add_parser(
        "from-gpx", help="a GPS route (GPX) to a course CSV: distance, smoothed grade, speed"
    )
    gpx.add_argument("route", metavar="ROUTE.gpx", help="the GPX file (tracks, else routes)")
    gpx.add_argument("--out", required=True, metavar="COURSE.csv", help="the course to write")
    gpx.add_argument(
        "--smooth-m",
        type=float,
        default=DEFAULT_SMOOTH_M,
        help=f"window of the elevation's (and speed's) smoothing, m (default {DEFAULT_SMOOTH_M:g})",
    )
    speed = gpx.add_mutually_exclusive_group()
    speed.add_argument(
        "--v-kmh", type=float, help=f"constant target speed (default {DEFAULT_V_KMH:g} km/h)"
    )
    speed.add_argument(
        "--speed-from-time",
        action="store_true",
        help="target speed from the points' timestamps, smoothed over the same window",
    )
    gpx.add_argument("--terrain", default="hard", help="terrain of every row (default hard)")
    gpx.set_defaults(func=cmd_course_from_gpx)


def cmd_course_from_gpx(args: argparse.Namespace) -> int:
    from controller.data.course import course_csv
    from controller.data.gpx import DEFAULT_V_KMH, check_options, course_from_route, read_gpx

    v_kmh = None if args.speed_from_time else (DEFAULT_V_KMH if args.v_kmh is None else args.v_kmh)
    check_options(args.smooth_m, v_kmh, args.terrain)
    route = Path(args.route)
    if not route.is_file():
        raise InputError(args.route, "(file)", "no such file")
    points = read_gpx(args.route, route.read_bytes())
    course = course_from_route(args.route, points, args.smooth_m, v_kmh, args.terrain)
    try:
        Path(args.out).write_bytes(course_csv(course))
    except OSError as err:
        raise InputError(args.out, "(file)", f"cannot write: {err.strerror}") from None
    slope = course.slope_deg
    print(
        f"{args.out}: course of {course.length_m:.1f} m from {points.n_points} points,"
        f" {course.n_rows} rows, grade {slope.min():.2f} to {slope.max():.2f} deg,"
        f" nominal {course.nominal_duration_s():.0f} s"
    )
    return EXIT_OK


TABLE2 = (("1", "20t", "straight"), ("2", "30t", "straight"), ("3", "30t", "slopes"))
"""The paper's Table 2 test groups: (group, profile, cycle)."""


def cmd_campaign(args: argparse.Namespace) -> int:
    from controller.analysis.summary import summarise
    from controller.sim.run import simulate

    bench = load_bench(args.bench)
    results = []
    for group, profile_name, cycle_name in TABLE2:
        run = simulate(load_profile(profile_name), bench, load_cycle(cycle_name), args.controller)
        summary = summarise(run)
        summary["group"] = group
        results.append(summary)
    if args.json:
        dump_json(results, sys.stdout)
    else:
        print(f"Table 2 campaign on bench {bench.name}, controller {args.controller}")
        for s in results:
            sys.stdout.write(f"\nGroup {s['group']}: ")
            print_summary(s, sys.stdout)
    return EXIT_UNSTABLE if any(s["status"] == "unstable" for s in results) else EXIT_OK


def cmd_controller(args: argparse.Namespace) -> int:
    from controller.rt import cli as rt_cli

    if args.action == "run":
        return rt_cli.cmd_run(args)
    if args.action in ("stop", "estop"):
        return rt_cli.cmd_stop_file(args)
    from controller.worker.cli import run_controller

    return int(run_controller(args))


def cmd_coastdown_fit(args: argparse.Namespace) -> int:
    from controller.analysis.coastdown import fit_coastdown
    from controller.data.coastdown import load_coastdown

    if args.profile is not None:
        profile = load_profile(args.profile)
        mass_kg = eri_breakdown(profile).total / profile.drive_wheel_radius_m**2
    elif args.mass_kg is not None:
        if not (math.isfinite(args.mass_kg) and args.mass_kg > 0):
            raise InputError("command line", "--mass-kg", "must be a positive number")
        mass_kg = args.mass_kg
    else:
        raise InputError("command line", "--mass-kg", "give --mass-kg or --profile")
    rec = load_coastdown(Path(args.file))
    fit = fit_coastdown(rec.t_s, rec.speed_m_s, mass_kg)
    if args.json:
        dump_json(fit.as_dict(), sys.stdout)
        return EXIT_OK
    print(f"Coastdown fit of {args.file} ({fit.n_samples} samples, m_e {mass_kg:.1f} kg)")
    print(f"  A {fit.a_n:12.3f} +- {fit.a_se_n:.3f} N")
    print(f"  B {fit.b_n_s_m:12.4f} +- {fit.b_se_n_s_m:.4f} N s/m")
    print(f"  C {fit.c_n_s2_m2:12.5f} +- {fit.c_se_n_s2_m2:.5f} N s^2/m^2")
    print(
        f"  speed residual RMS {fit.residual_rms_kmh:.4f} km/h, "
        f"max {fit.residual_max_abs_kmh:.4f} km/h"
    )
    return EXIT_OK


def cmd_bench_identify(args: argparse.Namespace) -> int:
    import datetime as dt
    import json

    from controller.hw.dbc import can_resolution
    from controller.sim.experiments import identify_bench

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

    from controller.hw.sim_node import serve_standalone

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
    from controller.sim.verification import verify_bench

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


def cmd_validate_model(args: argparse.Namespace) -> int:
    from controller.data.recorded import load_recorded
    from controller.sim.validation import validate_model

    profile = load_profile(args.profile)
    bench = load_bench(args.bench)
    rec = load_recorded(Path(args.recorded), bench.sample_rate_hz)
    result = validate_model(
        profile,
        bench,
        rec.t_s,
        rec.slope_deg,
        rec.drive_torque_nm,
        rec.omega_rad_s,
        args.controller,
        source=args.recorded,
        turning=rec.turning,
    )
    doc: dict[str, Any] = result.as_dict()
    if args.json:
        dump_json(doc, sys.stdout)
    else:
        print(
            f"Model validation of {args.recorded} ({profile.name} on {bench.name}): {result.status}"
        )
        for side in ("left", "right"):
            f = doc[side]
            print(
                f"  {side:<5} RMSE {f['rmse_kmh']:.4f} km/h   max {f['max_abs_kmh']:.4f} km/h"
                f"   NRMSE {100 * f['nrmse']:.3f} %"
            )
    return EXIT_UNSTABLE if result.status == "unstable" else EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args))
    except InputError as err:
        print(f"ddtv: error: {err}", file=sys.stderr)
        return EXIT_INPUT
    except BrokenPipeError:
        return EXIT_OK


if __name__ == "__main__":
    raise SystemExit(main())
