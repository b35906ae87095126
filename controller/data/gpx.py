"""GPS routes (GPX) to courses: distance, smoothed grade and speed on a 1 m grid.

:func:`read_gpx` is the edge: it parses GPX text with gpxpy into :class:`RoutePoints`;
:func:`course_from_route` is the conversion, pure arithmetic on those points
(docs/formats.md, "Courses from GPX"):

1. Distance: the WGS84 geodesic step between consecutive points (geographiclib), summed; the
   points of every track segment in file order, one after the other (the step across a gap
   between segments counts); a file without track points gives its routes' points. Points
   that do not move (a zero step) are dropped.
2. Elevation resampled on that horizontal distance x at a uniform step of 1 m (linear
   interpolation; points without an elevation are bridged by it).
3. Grade: the slope of a least-squares straight line through the elevation over a window of
   ``smooth_m`` centred at each grid point (a Savitzky-Golay filter of order 1, its first
   derivative; within half a window of the ends, the end window's line). Raw GPS elevation
   carries about 1-2 m of noise (TERRAIN.md §5); differentiated over 1 m it would be all
   noise. The grade is clipped to the course format's +-45 deg.
4. Distance along the surface: s = integral of dx / cos(theta) with the smoothed grade, so a
   course's s is what the hull travels (the raw elevation would add its noise to every step).
5. Speed: a constant ``v_kmh``, or from the timestamps: time resampled on x like the
   elevation, the slope dt/dx taken over the same window, v = (ds/dx) / (dt/dx), clipped to
   the course format's 0-150 km/h.

Bad input is an :class:`InputError` naming the file and the rule; a route that yields a
course yields a valid one (it goes through :func:`controller.data.course.build_course`).
"""

from __future__ import annotations

import datetime as dt
import io
import math
import xml.etree.ElementTree as ET
from collections.abc import Collection, Iterable
from dataclasses import dataclass

import gpxpy
import gpxpy.gpx
import numpy as np
import numpy.typing as npt
from geographiclib.geodesic import Geodesic  # type: ignore[import-untyped]
from scipy.signal import savgol_filter

from controller.data.course import Course, build_course
from controller.data.cycle import MAX_SLOPE_DEG, MAX_SPEED_KMH
from controller.data.errors import InputError
from controller.data.terrain import HARD, terrain_names

FloatArray = npt.NDArray[np.float64]

DEFAULT_SMOOTH_M = 100.0
"""Default smoothing window (m): with 1-2 m of elevation noise on points 5-10 m apart it holds
the grade's noise near 1 deg RMS, and it keeps a hill of a few hundred metres (docs/formats.md,
"Accuracy")."""
DEFAULT_V_KMH = 20.0
"""Default constant target speed (km/h) when neither a speed nor ``--speed-from-time`` is
given."""
GRID_STEP_M = 1.0
"""Resampling step on distance (m)."""
MIN_SMOOTH_M = 2.0 * GRID_STEP_M
"""The narrowest window: three grid points."""


@dataclass(frozen=True)
class RoutePoints:
    """A route's points in order: degrees WGS84, elevation (m) and time (POSIX s), NaN where
    a point has none."""

    latitude_deg: FloatArray
    longitude_deg: FloatArray
    elevation_m: FloatArray
    time_s: FloatArray

    @property
    def n_points(self) -> int:
        return int(self.latitude_deg.shape[0])


def read_gpx(source: str, data: bytes) -> RoutePoints:
    """The points of GPX ``data``: every track segment's in file order, or, without track
    points, every route's. Not GPX, or no points: :class:`InputError` from ``source``."""
    _check_root(source, data)
    try:
        doc = gpxpy.parse(data.decode("utf-8-sig"))
    except (gpxpy.gpx.GPXException, ValueError) as err:  # UnicodeDecodeError is a ValueError
        raise InputError(source, "(document)", f"not GPX: {err}") from None
    points: list[gpxpy.gpx.GPXTrackPoint] | list[gpxpy.gpx.GPXRoutePoint] = [
        p for track in doc.tracks for segment in track.segments for p in segment.points
    ]
    if not points:
        points = [p for route in doc.routes for p in route.points]
    if not points:
        raise InputError(source, "(points)", "no track or route points (<trkpt>, <rtept>)")
    return RoutePoints(
        np.array([p.latitude for p in points], dtype=np.float64),
        np.array([p.longitude for p in points], dtype=np.float64),
        _or_nan(p.elevation for p in points),
        _or_nan(_posix_s(p.time) for p in points),
    )


def _check_root(source: str, data: bytes) -> None:
    """The document must be XML whose root element is ``gpx`` (gpxpy reads any XML)."""
    try:
        _, root = next(ET.iterparse(io.BytesIO(data), events=("start",)))
    except (ET.ParseError, StopIteration) as err:
        raise InputError(source, "(document)", f"not GPX: not XML ({err})") from None
    if root.tag.rpartition("}")[2] != "gpx":
        raise InputError(source, "(document)", f"not GPX: the root element is <{root.tag}>")


def _or_nan(values: Iterable[float | None]) -> FloatArray:
    return np.array([math.nan if v is None else v for v in values], dtype=np.float64)


def _posix_s(time: dt.datetime | None) -> float | None:
    if time is None:
        return None
    if time.tzinfo is None:  # GPX times are UTC
        time = time.replace(tzinfo=dt.UTC)
    return time.timestamp()


def check_options(
    smooth_m: float, v_kmh: float | None, terrain: str, file_terrains: Collection[str] = ()
) -> None:
    """The conversion's options, named as ``ddtv course from-gpx`` names them."""
    if not (math.isfinite(smooth_m) and smooth_m >= MIN_SMOOTH_M):
        raise InputError("command line", "--smooth-m", f"must be at least {MIN_SMOOTH_M:g} m")
    if v_kmh is not None and not (math.isfinite(v_kmh) and 0.0 < v_kmh <= MAX_SPEED_KMH):
        raise InputError("command line", "--v-kmh", f"must be > 0 and <= {MAX_SPEED_KMH:g}")
    if terrain not in terrain_names() and terrain not in file_terrains:
        known = ", ".join(terrain_names())
        raise InputError("command line", "--terrain", f"unknown terrain {terrain!r} ({known})")


def course_from_route(
    source: str,
    points: RoutePoints,
    smooth_m: float = DEFAULT_SMOOTH_M,
    v_kmh: float | None = DEFAULT_V_KMH,
    terrain: str = HARD,
    file_terrains: Collection[str] = (),
) -> Course:
    """The course of ``points``: grade and distance as above, target speed ``v_kmh``
    everywhere or, with ``v_kmh`` None, from the points' times; ``terrain`` on every row."""
    check_options(smooth_m, v_kmh, terrain, file_terrains)
    if v_kmh is None:
        _check_times(source, points.time_s)
    x_m = _horizontal_distance_m(points.latitude_deg, points.longitude_deg)
    moving = np.concatenate([[True], np.diff(x_m) > 0.0])
    x_m = x_m[moving]
    if x_m[-1] <= 0.0:
        raise InputError(source, "(route)", "zero length: every point is at the same place")
    grid = np.linspace(0.0, x_m[-1], math.ceil(x_m[-1] / GRID_STEP_M) + 1)
    elevation = points.elevation_m[moving]
    has_ele = np.isfinite(elevation)
    if np.count_nonzero(has_ele) < 2:
        raise InputError(
            source, "ele", "no elevation: at least 2 points at different places need <ele>"
        )
    z_m = np.interp(grid, x_m[has_ele], elevation[has_ele])
    grade = np.clip(windowed_slope(z_m, grid, smooth_m), -1.0, 1.0)  # tan(45 deg) = 1
    secant = np.sqrt(1.0 + grade * grade)  # ds / dx
    s_m = np.concatenate([[0.0], np.cumsum(np.diff(grid) * 0.5 * (secant[1:] + secant[:-1]))])
    if v_kmh is None:
        t_s = np.interp(grid, x_m, points.time_s[moving])
        pace_s_m = windowed_slope(t_s, grid, smooth_m)  # dt / dx
        with np.errstate(divide="ignore"):
            v = np.where(pace_s_m > 0.0, 3.6 * secant / pace_s_m, MAX_SPEED_KMH)
        speed = np.clip(v, 0.0, MAX_SPEED_KMH)
    else:
        speed = np.full(grid.shape, v_kmh)
    slope_deg = np.clip(np.degrees(np.arctan(grade)), -MAX_SLOPE_DEG, MAX_SLOPE_DEG)
    columns = {"s_m": s_m, "slope_deg": slope_deg, "v_target_kmh": speed}
    return build_course(source, columns, [terrain] * grid.shape[0], file_terrains)


def _check_times(source: str, time_s: FloatArray) -> None:
    missing = ~np.isfinite(time_s)
    if missing.any():
        raise InputError(
            source,
            "time",
            f"point {int(np.argmax(missing)) + 1} has no <time>: "
            "--speed-from-time needs a time on every point",
        )
    back = np.diff(time_s) < 0.0
    if back.any():
        point = int(np.argmax(back)) + 2
        raise InputError(source, "time", f"point {point}: time earlier than the point before")
    if time_s[-1] <= time_s[0]:
        raise InputError(source, "time", "the points' times do not advance")


def _horizontal_distance_m(latitude_deg: FloatArray, longitude_deg: FloatArray) -> FloatArray:
    """Cumulative WGS84 geodesic distance along the points (m), 0 at the first."""
    geod = Geodesic.WGS84
    steps = [
        float(geod.Inverse(a, b, c, d, Geodesic.DISTANCE)["s12"])
        for a, b, c, d in zip(
            latitude_deg[:-1], longitude_deg[:-1], latitude_deg[1:], longitude_deg[1:], strict=True
        )
    ]
    return np.concatenate([[0.0], np.cumsum(steps)])


def windowed_slope(values: FloatArray, grid_m: FloatArray, window_m: float) -> FloatArray:
    """d(values)/dx on the uniform ``grid_m``: at each point the slope of the least-squares
    line through the values within ``window_m`` centred on it (Savitzky-Golay, order 1,
    first derivative; the end windows' fits near the ends). A grid shorter than the window
    gets one line through all of it."""
    n = grid_m.shape[0]
    step_m = float(grid_m[1] - grid_m[0])
    samples = 2 * round(window_m / step_m / 2.0) + 1
    if samples > n:
        return np.full(n, np.polyfit(grid_m, values, 1)[0])
    slope: FloatArray = savgol_filter(values, samples, 1, deriv=1, delta=step_m, mode="interp")
    return slope
