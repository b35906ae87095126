"""``ddtv course from-gpx``: courses by distance from GPS routes."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from controller.cli.common import (
    EXIT_OK,
    _Parser,
)
from controller.data.errors import InputError


def add_course_commands(sub: Any) -> None:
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
