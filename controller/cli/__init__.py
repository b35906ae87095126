"""The ``ddtv`` command line.

Exit status: 0 success; 2 bad input (one line on stderr naming the file, field and rule);
3 the run went unstable (reported in the output, not a crash); 4 a course not completed in
its time limit (``ddtv simulate``; a run aborted on a stop path); 6 a verification check
failed (``ddtv bench verify``). The commands live in this package's modules: ``sim``
(simulate, campaign, coastdown-fit, validate-model), ``bench`` (bench identify|verify,
sim-bench), ``course`` (course from-gpx); ``common`` holds what they share.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from controller import __version__
from controller.cli.bench import add_bench_commands
from controller.cli.common import EXIT_INPUT, EXIT_OK, _Parser
from controller.cli.course import add_course_commands
from controller.cli.sim import add_sim_commands, add_validate_command
from controller.data.builtin import load_profile
from controller.data.errors import InputError
from controller.io.cli_out import dump_json
from controller.physics.eri import eri_breakdown
from controller.physics.steering import steering_breakdown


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

    add_sim_commands(sub)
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

    add_bench_commands(sub)
    add_validate_command(sub)
    add_course_commands(sub)

    from controller.studies.cli import add_study_parser

    add_study_parser(sub)

    from server.cli import add_server_commands

    add_server_commands(sub)
    return parser


def cmd_controller(args: argparse.Namespace) -> int:
    from controller.rt import cli as rt_cli

    if args.action == "run":
        return rt_cli.cmd_run(args)
    if args.action in ("stop", "estop"):
        return rt_cli.cmd_stop_file(args)
    from controller.worker.cli import run_controller

    return int(run_controller(args))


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
