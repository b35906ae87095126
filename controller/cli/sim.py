"""``ddtv simulate``, ``campaign``, ``coastdown-fit`` and ``validate-model``: the batch
simulator's commands."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from controller.cli.common import (
    EXIT_ABORTED,
    EXIT_OK,
    EXIT_UNSTABLE,
    _parse_windows,
)
from controller.control.records import LAWS
from controller.data.builtin import load_bench, load_cycle, load_profile
from controller.data.errors import InputError
from controller.io.cli_out import dump_json, print_summary
from controller.physics.eri import eri_breakdown
from controller.vocabulary import ControlLaw


def add_sim_commands(sub: Any) -> None:
    """``simulate``, ``coastdown-fit`` and ``campaign``."""
    sim = sub.add_parser("simulate", help="run a cycle on the simulated bench, print the analysis")
    sim.add_argument("--profile", required=True, help="built-in name or profile JSON file")
    sim.add_argument(
        "--cycle",
        required=True,
        help="built-in cycle (straight, slopes) or course (sand-hill), or a CSV (a course if"
        " its first column is s_m)",
    )
    sim.add_argument(
        "--terrain",
        default=None,
        help="built-in terrain (hard, dry-sand, ...) or terrain JSON file (default hard)",
    )
    sim.add_argument("--bench", default="paper", help="built-in name (paper, combined) or JSON")
    sim.add_argument("--controller", default=ControlLaw.SPEED_TRACKING.value, choices=list(LAWS))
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
    camp.add_argument("--controller", default=ControlLaw.SPEED_TRACKING.value, choices=list(LAWS))
    camp.add_argument("--json", action="store_true")
    camp.set_defaults(func=cmd_campaign)


def add_validate_command(sub: Any) -> None:
    """``validate-model``."""
    val = sub.add_parser(
        "validate-model", help="Section 6.2: replay recorded drive torques and compare bench speeds"
    )
    val.add_argument("--profile", required=True)
    val.add_argument("--recorded", required=True, help="recorded-run CSV (see README)")
    val.add_argument("--bench", default="paper")
    val.add_argument("--controller", default=ControlLaw.SPEED_TRACKING.value, choices=list(LAWS))
    val.add_argument("--json", action="store_true")
    val.set_defaults(func=cmd_validate_model)


TABLE2 = (("1", "20t", "straight"), ("2", "30t", "straight"), ("3", "30t", "slopes"))
"""The paper's Table 2 test groups: (group, profile, cycle)."""


def cmd_simulate(args: argparse.Namespace) -> int:
    from controller.data.course_run import load_run_ground
    from controller.io.csv_out import CsvSink
    from controller.sim.summarised import simulate_summary

    if args.initial_speed_kmh is not None and not abs(args.initial_speed_kmh) <= 150.0:
        raise InputError("command line", "--initial-speed-kmh", "must be a number within +-150")
    profile = load_profile(args.profile)
    bench = load_bench(args.bench)
    cycle, ground = load_run_ground(
        args.cycle, args.terrain, profile.drive_wheel_radius_m, bench.sample_rate_hz
    )
    windows = _parse_windows(args.windows) if args.windows else None
    sink = CsvSink(Path(args.out)) if args.out else None
    try:
        run, summary = simulate_summary(
            profile,
            bench,
            cycle,
            args.controller,
            ground=ground,
            initial_speed_kmh=args.initial_speed_kmh,
            paper_literal_eri=args.paper_literal_eri,
            windows=windows,
            sink=sink.write if sink else None,
        )
    finally:
        if sink:
            sink.close()
    if args.json:
        dump_json(summary, sys.stdout)
    else:
        print_summary(summary, sys.stdout)
    if run.status == "limit":
        print(f"ddtv simulate: {run.detail}", file=sys.stderr)
        return EXIT_ABORTED
    return EXIT_UNSTABLE if run.status == "unstable" else EXIT_OK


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
        if result.held_samples:
            print(
                f"  {result.held_samples} sample periods have no row: held through,"
                " only recorded samples compared"
            )
    return EXIT_UNSTABLE if result.status == "unstable" else EXIT_OK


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
