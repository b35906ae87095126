"""GPS routes to courses: the accuracy target on a synthetic route (part of the spec:
docs/formats.md, "Courses from GPX"), speed from timestamps, segments and routes, and each
bad input named."""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Sequence
from dataclasses import dataclass

import gpxpy.gpx
import numpy as np
import numpy.typing as npt
import pytest
from geographiclib.geodesic import Geodesic  # type: ignore[import-untyped]

from controller.data.course import Course
from controller.data.errors import InputError
from controller.data.gpx import (
    DEFAULT_SMOOTH_M,
    DEFAULT_V_KMH,
    RoutePoints,
    course_from_route,
    read_gpx,
)

FloatArray = npt.NDArray[np.float64]
START = dt.datetime(2026, 6, 1, 8, 0, tzinfo=dt.UTC)


@dataclass(frozen=True)
class Section:
    """A stretch of constant grade: horizontal length (m), grade (%), horizontal speed."""

    length_m: float
    grade_pct: float
    speed_m_s: float = 5.0


def route_points(
    sections: Sequence[Section], step_m: float = 5.0, noise_m: float = 0.0, seed: int = 0
) -> tuple[list[tuple[float, float]], FloatArray, FloatArray]:
    """Points ``step_m`` apart (geodesic, WGS84) along a gentle left curve (radius 5.7 km)
    from 47 N 8 E, with the sections' elevation plus Gaussian noise of ``noise_m`` RMS, and
    the time each is passed (s from the start)."""
    bounds = np.cumsum([0.0] + [s.length_m for s in sections])
    x = np.arange(0.0, bounds[-1] + 1e-9, step_m)
    rises = [s.length_m * s.grade_pct / 100.0 for s in sections]
    z = np.interp(x, bounds, np.cumsum([0.0, *rises]))
    z = z + np.random.default_rng(seed).normal(0.0, noise_m, x.shape)
    pace = np.array([1.0 / s.speed_m_s for s in sections])
    t = np.interp(x, bounds, np.cumsum([0.0, *(np.diff(bounds) * pace)]))
    lat, lon, azimuth = 47.0, 8.0, 10.0
    places = []
    for _ in x:
        places.append((lat, lon))
        step = Geodesic.WGS84.Direct(lat, lon, azimuth, step_m)
        lat, lon, azimuth = step["lat2"], step["lon2"], step["azi2"] - 0.05
    return places, z, t


def gpx_bytes(
    sections: Sequence[Section],
    noise_m: float = 0.0,
    seed: int = 0,
    times: bool = False,
    segments: int = 1,
    as_route: bool = False,
) -> bytes:
    """GPX of :func:`route_points`, written with gpxpy: one track of ``segments`` segments
    (split evenly) or, ``as_route``, one route."""
    places, z, t = route_points(sections, noise_m=noise_m, seed=seed)
    doc = gpxpy.gpx.GPX()
    if as_route:
        route = gpxpy.gpx.GPXRoute()
        doc.routes.append(route)
        for (lat, lon), ele in zip(places, z, strict=True):
            route.points.append(gpxpy.gpx.GPXRoutePoint(lat, lon, elevation=float(ele)))
        return doc.to_xml().encode()
    track = gpxpy.gpx.GPXTrack()
    doc.tracks.append(track)
    parts = np.array_split(np.arange(len(places)), segments)
    for part in parts:
        segment = gpxpy.gpx.GPXTrackSegment()
        track.segments.append(segment)
        for i in part:
            when = START + dt.timedelta(seconds=float(t[i])) if times else None
            lat, lon = places[i]
            segment.points.append(
                gpxpy.gpx.GPXTrackPoint(lat, lon, elevation=float(z[i]), time=when)
            )
    return doc.to_xml().encode()


def convert(data: bytes, **options: object) -> Course:
    return course_from_route("route.gpx", read_gpx("route.gpx", data), **options)  # type: ignore[arg-type]


def surface_bounds_m(sections: Sequence[Section]) -> FloatArray:
    """Section ends in distance along the surface (m): what the course's s measures."""
    return np.cumsum([0.0] + [s.length_m * math.hypot(1.0, s.grade_pct / 100.0) for s in sections])


def section_of(course: Course, sections: Sequence[Section]) -> npt.NDArray[np.intp]:
    bounds = surface_bounds_m(sections)
    return np.clip(np.searchsorted(bounds, course.s_m, side="right") - 1, 0, len(sections) - 1)


def away_from_changes(
    course: Course, sections: Sequence[Section], window_m: float
) -> npt.NDArray[np.bool_]:
    """Rows farther than half a window from every grade change (one window excluded)."""
    keep = np.ones(course.n_rows, dtype=bool)
    for b in surface_bounds_m(sections)[1:-1]:
        keep &= np.abs(course.s_m - b) > window_m / 2.0
    return keep


def true_slope_deg(sections: Sequence[Section]) -> FloatArray:
    return np.degrees(np.arctan([s.grade_pct / 100.0 for s in sections]))


# --- the accuracy target (spec) ---------------------------------------------------------------

TARGET_ROUTE = [Section(800.0, g) for g in (0.0, 6.0, -4.0, 10.0, 0.0)]
"""0, +6, -4, +10, 0 %, 800 m each: long enough that the smoothing's rounding of each grade
change (the closed form below) stays inside the section mean's 0.3 deg."""


def test_the_accuracy_target_on_a_noisy_synthetic_route() -> None:
    # points 5 m apart, elevation with 1.5 m RMS of Gaussian noise, the default window
    course = convert(gpx_bytes(TARGET_ROUTE, noise_m=1.5, seed=2026))
    truth = true_slope_deg(TARGET_ROUTE)
    section = section_of(course, TARGET_ROUTE)
    for i, true_deg in enumerate(truth):
        mean_deg = course.slope_deg[section == i].mean()
        assert abs(mean_deg - true_deg) <= 0.3, (i, mean_deg, true_deg)
    away = away_from_changes(course, TARGET_ROUTE, DEFAULT_SMOOTH_M)
    error = course.slope_deg - truth[section]
    assert math.sqrt(np.mean(error[away] ** 2)) <= 1.0
    true_length_m = surface_bounds_m(TARGET_ROUTE)[-1]
    assert abs(course.length_m / true_length_m - 1.0) <= 0.005
    # a row every metre over the ground, at the default speed and terrain
    assert course.n_rows == 4001
    np.testing.assert_array_equal(course.v_target_kmh, DEFAULT_V_KMH)
    assert course.terrains == {0: "hard"}


def test_without_noise_the_grade_is_exact_away_from_the_changes() -> None:
    course = convert(gpx_bytes(TARGET_ROUTE))
    truth = true_slope_deg(TARGET_ROUTE)[section_of(course, TARGET_ROUTE)]
    away = away_from_changes(course, TARGET_ROUTE, DEFAULT_SMOOTH_M + 4.0)
    np.testing.assert_allclose(course.slope_deg[away], truth[away], atol=1e-6)
    length_m = surface_bounds_m(TARGET_ROUTE)[-1]
    # shorter by 0.28 m: the smoothed grade is rounded at the changes
    assert course.length_m == pytest.approx(length_m, rel=1e-4)


def test_the_smoothing_rounds_each_grade_change_by_the_closed_form() -> None:
    # The grade is the slope of a least-squares line over the window W: integrated, the
    # elevation smoothed with a parabolic kernel, which at a change of grade dg is off by
    # dg * 3 W / 32 (9.4 m x dg at W = 100 m). A section of length L between changes dg_a
    # and dg_b therefore has its mean grade off by (dg_b - dg_a) * 3 W / 32 / L: with
    # sections of 400 m the -4 % one between +6 % and +10 % is off by 0.56 % (0.32 deg).
    sections = [Section(400.0, g) for g in (0.0, 6.0, -4.0, 10.0, 0.0)]
    course = convert(gpx_bytes(sections))
    x_m = np.linspace(0.0, 2000.0, course.n_rows)  # the rows: a uniform grid over the ground
    grades = [s.grade_pct / 100.0 for s in sections]
    reach_m = 3.0 * DEFAULT_SMOOTH_M / 32.0
    for i in range(1, len(sections) - 1):
        rows = (x_m > 400.0 * i) & (x_m < 400.0 * (i + 1))
        mean = np.tan(np.radians(course.slope_deg[rows])).mean()
        inside = (grades[i - 1] - grades[i]) + (grades[i + 1] - grades[i])
        assert mean - grades[i] == pytest.approx(inside * reach_m / 400.0, rel=0.02)
    section = section_of(course, sections)
    minus_4 = course.slope_deg[section == 2].mean() - true_slope_deg(sections)[2]
    assert minus_4 == pytest.approx(0.32, abs=0.01)


# --- speed from the timestamps ---------------------------------------------------------------


def test_speed_from_time_at_a_known_speed() -> None:
    flat = [Section(600.0, 0.0, speed_m_s=5.0)]
    course = convert(gpx_bytes(flat, times=True), v_kmh=None)
    np.testing.assert_allclose(course.v_target_kmh, 18.0, rtol=1e-6)


def test_speed_from_time_changes_where_the_vehicle_does() -> None:
    sections = [Section(500.0, 0.0, speed_m_s=5.0), Section(500.0, 0.0, speed_m_s=10.0)]
    course = convert(gpx_bytes(sections, noise_m=1.5, times=True), v_kmh=None)
    away = away_from_changes(course, sections, DEFAULT_SMOOTH_M)
    expected = np.array([18.0, 36.0])[section_of(course, sections)]
    # (the noisy grade's secant: ds/dx a little above 1)
    np.testing.assert_allclose(course.v_target_kmh[away], expected[away], rtol=1e-3)
    between = course.v_target_kmh[~away]
    assert between.min() >= 18.0 * 0.999 and between.max() <= 36.0 * 1.001


def test_speed_from_time_is_along_the_surface() -> None:
    # 5 m/s over the ground on a 10 % grade: sqrt(1.01) x 18 km/h along the slope
    course = convert(gpx_bytes([Section(400.0, 10.0)], times=True), v_kmh=None)
    np.testing.assert_allclose(course.v_target_kmh, 18.0 * math.sqrt(1.01), rtol=1e-6)


def test_speed_from_time_is_clipped_to_the_format() -> None:
    course = convert(gpx_bytes([Section(400.0, 0.0, speed_m_s=100.0)], times=True), v_kmh=None)
    np.testing.assert_array_equal(course.v_target_kmh, 150.0)


# --- the route's shape ------------------------------------------------------------------------


def test_segments_are_concatenated_and_a_route_reads_like_a_track() -> None:
    sections = [Section(300.0, 0.0), Section(300.0, 8.0)]
    one = convert(gpx_bytes(sections, noise_m=1.0, seed=3))
    for data in (
        gpx_bytes(sections, noise_m=1.0, seed=3, segments=3),
        gpx_bytes(sections, noise_m=1.0, seed=3, as_route=True),
    ):
        other = convert(data)
        np.testing.assert_allclose(other.s_m, one.s_m, rtol=1e-12)
        np.testing.assert_allclose(other.slope_deg, one.slope_deg, rtol=1e-9, atol=1e-12)


def test_options_constant_speed_terrain_and_window() -> None:
    data = gpx_bytes([Section(300.0, 4.0)])
    course = convert(data, v_kmh=12.5, terrain="snow", smooth_m=20.0)
    np.testing.assert_array_equal(course.v_target_kmh, 12.5)
    assert set(course.terrain) == {"snow"}
    np.testing.assert_allclose(course.slope_deg, math.degrees(math.atan(0.04)), atol=1e-6)
    mine = convert(data, terrain="my-sand", file_terrains={"my-sand"})
    assert mine.terrains == {100: "my-sand"}


def test_a_route_shorter_than_the_window_gets_one_grade() -> None:
    course = convert(gpx_bytes([Section(30.0, 5.0)]))
    assert course.length_m == pytest.approx(30.0 * math.hypot(1.0, 0.05))
    np.testing.assert_allclose(course.slope_deg, math.degrees(math.atan(0.05)), atol=1e-9)


def test_the_grade_is_clipped_to_the_format() -> None:
    # a 200 % wall over 40 m, seen through a 2 m window
    course = convert(gpx_bytes([Section(100.0, 0.0), Section(40.0, 200.0)]), smooth_m=2.0)
    assert course.slope_deg.max() == 45.0


def test_points_that_do_not_move_are_dropped() -> None:
    points = RoutePoints(
        np.array([47.0, 47.0, 47.001, 47.001]),
        np.array([8.0, 8.0, 8.0, 8.0]),
        np.array([400.0, 999.0, 411.1, 411.1]),
        np.full(4, math.nan),
    )
    course = course_from_route("r.gpx", points)
    run_m = course.length_m / math.hypot(1.0, course.slope_deg_at(0.0) / 45.0)
    assert 100.0 < run_m < 115.0  # 0.001 deg of latitude: 111.2 m
    assert math.tan(math.radians(course.slope_deg[0])) == pytest.approx(11.1 / 111.2, rel=0.01)


# --- bad input, each rule named ----------------------------------------------------------------

GOOD = gpx_bytes([Section(100.0, 2.0)])


def no_elevation(data: bytes) -> bytes:
    return data.replace(b"<ele>", b"<!--").replace(b"</ele>", b"-->")


BAD_GPX = {
    "not XML": (b"lat,lon\n47,8\n", "(document)", "not GPX: not XML"),
    "not UTF-8": (b"<gpx>\xff\xfe</gpx>", "(document)", "not GPX"),
    "another XML document": (b"<html><body/></html>", "(document)", "not GPX: the root element"),
    "no points": (
        b'<gpx version="1.1" creator="t"><trk><trkseg/></trk></gpx>',
        "(points)",
        "no track or route points",
    ),
    "no elevation": (no_elevation(GOOD), "ele", "no elevation"),
    "zero length": (
        b'<gpx version="1.1" creator="t"><trk><trkseg><trkpt lat="47" lon="8"><ele>1</ele>'
        b'</trkpt><trkpt lat="47" lon="8"><ele>2</ele></trkpt></trkseg></trk></gpx>',
        "(route)",
        "zero length",
    ),
}


@pytest.mark.parametrize("case", list(BAD_GPX))
def test_each_bad_route_names_the_rule(case: str) -> None:
    data, field, rule = BAD_GPX[case]
    with pytest.raises(InputError) as info:
        convert(data)
    assert (info.value.source, info.value.field) == ("route.gpx", field)
    assert info.value.rule.startswith(rule), info.value.rule
    assert "\n" not in str(info.value)


def test_speed_from_time_needs_a_time_on_every_point() -> None:
    with pytest.raises(InputError, match=r"route\.gpx: time: point 1 has no <time>"):
        convert(GOOD, v_kmh=None)


def test_speed_from_time_needs_times_that_advance() -> None:
    timed = gpx_bytes([Section(100.0, 2.0)], times=True)
    first, second = b"08:00:00Z", b"08:00:01Z"
    swapped = timed.replace(second, b"07:59:59Z", 1)
    with pytest.raises(InputError, match="time: point 2: time earlier than the point before"):
        convert(swapped, v_kmh=None)
    frozen = gpx_bytes([Section(10.0, 0.0)], times=True)
    for t in (b"08:00:01Z", b"08:00:02Z"):
        frozen = frozen.replace(t, first)
    with pytest.raises(InputError, match="time: the points' times do not advance"):
        convert(frozen, v_kmh=None)


@pytest.mark.parametrize(
    ("options", "field", "rule"),
    [
        ({"smooth_m": 1.0}, "--smooth-m", "must be at least 2 m"),
        ({"smooth_m": math.nan}, "--smooth-m", "must be at least 2 m"),
        ({"v_kmh": 0.0}, "--v-kmh", "must be > 0 and <= 150"),
        ({"v_kmh": 151.0}, "--v-kmh", "must be > 0 and <= 150"),
        ({"terrain": "mud"}, "--terrain", "unknown terrain 'mud'"),
    ],
)
def test_bad_options_are_named(options: dict[str, object], field: str, rule: str) -> None:
    with pytest.raises(InputError) as info:
        convert(GOOD, **options)
    assert (info.value.source, info.value.field) == ("command line", field)
    assert info.value.rule.startswith(rule)
