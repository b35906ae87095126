"""A course as a run drives it: the table the sample loop looks up at the hull's distance,
the terrains it names, and the time limit (TERRAIN.md §5, docs/formats.md "Courses").

The run's "cycle" of a course is only its clock: samples up to the limit, 3x the course's
nominal duration; the slope, target and terrain of every sample come from the course at
the distance the emulated hull has travelled. The run ends ``completed`` when the hull
reaches the last ``s_m``, or at the limit with reason ``limit`` (:func:`stuck_detail`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.data.course import Course
from controller.data.cycle import Cycle
from controller.data.errors import InputError
from controller.data.run_terrain import HARD_ONLY, RunTerrains, course_terrains, single_terrain
from controller.data.terrain import Terrain

FloatArray = npt.NDArray[np.float64]

K_S, K_SLOPE, K_OMEGA, K_CURV, K_ROW, K_VKMH = range(6)
N_COURSE = 6
"""Columns of the loop's course table: s (m), slope (rad), target sprocket speed v / R
(rad/s), curvature (1/m), the terrain's row (``terrain_index``), target speed (km/h)."""
LIMIT_FACTOR = 3.0
"""A course run ends at this many times the course's nominal duration (reason ``limit``)."""
NO_COURSE: FloatArray = np.zeros((0, N_COURSE))
"""The table of a run that is no course."""


@dataclass(frozen=True)
class CourseRun:
    """``course`` ready to run: its terrains' table, the loop's lookup table, the clock."""

    course: Course
    terrains: RunTerrains
    table: FloatArray
    cycle: Cycle

    @property
    def limit_s(self) -> float:
        return self.cycle.duration_s

    def stuck_detail(self, s_m: float, v_kmh: float) -> str:
        """Where a course run stood when its time ran out."""
        slope = float(self.course.slope_deg_at(float(s_m)))
        terrain = self.course.terrain_at(float(s_m))
        return (
            f"course not completed within {self.limit_s:.0f} s (3x nominal): stuck at"
            f" s = {s_m:.1f} m of {self.course.length_m:.1f} m, slope {slope:.2f} deg,"
            f" terrain {terrain}, hull {v_kmh:.2f} km/h"
        )


def course_run(
    course: Course,
    radius_m: float,
    sample_rate_hz: float,
    file_terrains: Mapping[str, Terrain] | None = None,
) -> CourseRun:
    """Everything a run of ``course`` needs (``radius_m`` the drive wheel's; file terrains
    by name for a course that names them)."""
    terrains = course_terrains(course, file_terrains or {})
    rows = np.array([terrains.row_of_code(int(c)) for c in course.terrain_code], dtype=float)
    curvature = (
        np.zeros(course.n_rows)
        if course.curvature_1_m is None
        else np.asarray(course.curvature_1_m)
    )
    table = np.column_stack(
        [
            course.s_m,
            np.radians(course.slope_deg),
            course.v_target_kmh / 3.6 / radius_m,
            curvature,
            rows,
            course.v_target_kmh,
        ]
    )
    limit_s = LIMIT_FACTOR * course.nominal_duration_s()
    h = 1.0 / sample_rate_hz
    n = max(math.ceil(limit_s / h) + 1, 2)
    t_s = np.arange(n, dtype=np.float64) * h
    first_v = float(course.v_target_kmh[0])
    cycle = Cycle(
        name=course.name,
        t_s=t_s,
        slope_deg=np.full(n, float(course.slope_deg[0])),
        v_target_kmh=np.full(n, first_v),
        sha256=course.sha256,
    )
    return CourseRun(course, terrains, np.ascontiguousarray(table), cycle)


@dataclass(frozen=True)
class Ground:
    """What a run drives on: its terrains' table and, for a course, the course."""

    terrains: RunTerrains
    course: CourseRun | None = None

    @classmethod
    def of(cls, terrain: Terrain | None = None, course: CourseRun | None = None) -> Ground:
        """A course's ground (its terrains), else one terrain's (None: hard)."""
        if course is not None:
            return cls(course.terrains, course)
        return cls(single_terrain(terrain))

    @property
    def table(self) -> FloatArray:
        """The loop's course table (none: no course)."""
        return NO_COURSE if self.course is None else self.course.table


HARD_GROUND = Ground(HARD_ONLY)
"""Hard ground, no course: today's runs."""


def load_run_ground(
    cycle_ref: str, terrain_ref: str | None, radius_m: float, sample_rate_hz: float
) -> tuple[Cycle, Ground]:
    """What ``--cycle`` and ``--terrain`` name: a cycle and its terrain (a built-in name or
    a terrain JSON file; None: hard), or a course (a built-in course, or a CSV whose first
    column is ``s_m``) with the terrain files it names (``--terrain`` then only a terrain
    JSON file). Bad input is an :class:`InputError` naming the option's field."""
    from pathlib import Path

    from controller.data.builtin import course_names, load_course, load_cycle
    from controller.data.course import is_course
    from controller.data.terrain import BUILTIN_TERRAINS, HARD, load_terrain

    path = Path(cycle_ref)
    header = ""
    if cycle_ref not in course_names() and path.is_file():
        with path.open("rb") as f:
            header = f.readline().decode("utf-8-sig", errors="replace")
    if cycle_ref in course_names() or (header and is_course(header)):
        files: dict[str, Terrain] = {}
        if terrain_ref is not None and terrain_ref not in (HARD, *BUILTIN_TERRAINS):
            file_terrain = load_terrain(terrain_ref)
            assert file_terrain is not None
            files[file_terrain.name] = file_terrain
        elif terrain_ref is not None:
            raise InputError(
                "--terrain",
                terrain_ref,
                "a course names its terrains row by row (a terrain"
                " JSON file it names may be given)",
            )
        course = load_course(cycle_ref, files)
        run = course_run(course, radius_m, sample_rate_hz, files)
        return run.cycle, Ground.of(course=run)
    cycle = load_cycle(cycle_ref, sample_rate_hz)
    terrain = None if terrain_ref is None else load_terrain(terrain_ref)
    return cycle, Ground.of(terrain)
