"""Courses on the server: a course's profile against distance, for the console's plot."""

from __future__ import annotations

import numpy as np

from controller.data.course import Course
from server.schemas.cycles import CourseProfile, CourseSection


def elevation_m(course: Course) -> np.ndarray:
    """Elevation along the course (m, 0 at the start): the integral of sin(grade) ds, the
    grade linear between rows (the trapezoid rule on each segment)."""
    rise = np.sin(np.radians(course.slope_deg))
    steps = np.diff(course.s_m) * 0.5 * (rise[1:] + rise[:-1])
    return np.concatenate([[0.0], np.cumsum(steps)])


def sections(course: Course) -> list[CourseSection]:
    """The course's runs of one terrain, in order: from the row where it starts to the next
    section's start (the last ends at the course's end)."""
    codes = course.terrain_code
    starts = [0, *(int(i) + 1 for i in np.flatnonzero(np.diff(codes) != 0))]
    ends = [*starts[1:], course.n_rows - 1]
    return [
        CourseSection(
            s_from_m=float(course.s_m[a]),
            s_to_m=float(course.s_m[b]),
            terrain=course.terrains[int(codes[a])],
        )
        for a, b in zip(starts, ends, strict=True)
        if b > a or course.n_rows == 1
    ]


def course_profile_of(cycle_id: int, name: str, course: Course, points: int) -> CourseProfile:
    """``course`` decimated to about ``points`` rows (the first and last kept)."""
    step = max(1, course.n_rows // points)
    idx = np.arange(0, course.n_rows, step)
    if idx[-1] != course.n_rows - 1:
        idx = np.append(idx, course.n_rows - 1)
    slope = course.slope_deg[idx]
    names = course.terrain
    return CourseProfile(
        id=cycle_id,
        name=name,
        length_m=course.length_m,
        nominal_duration_s=course.nominal_duration_s(),
        rows=course.n_rows,
        s_m=course.s_m[idx].tolist(),
        elevation_m=elevation_m(course)[idx].tolist(),
        slope_deg=slope.tolist(),
        grade_pct=(100.0 * np.tan(np.radians(slope))).tolist(),
        v_target_kmh=course.v_target_kmh[idx].tolist(),
        curvature_1_m=(
            course.curvature_1_m[idx].tolist() if course.curvature_1_m is not None else None
        ),
        terrain=[names[int(i)] for i in idx],
        sections=sections(course),
    )
