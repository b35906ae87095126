"""Driving cycles and their previews."""

from __future__ import annotations

from server.schemas.base import Answer, Number, Samples, sometimes


class CyclePublic(Answer):
    id: int
    name: str
    description: str
    builtin: bool
    kind: str
    sha256: str
    n_samples: int
    duration_s: Number
    created_at: str


class CyclePreview(Answer):
    """The cycle decimated for a plot: a speed cycle has ``v_target_kmh`` (and
    ``curvature_1_m`` if it turns), a cycle of drive torques ``T_d_l_Nm`` and ``T_d_r_Nm``."""

    id: int
    name: str
    kind: str
    t_s: Samples
    slope_deg: Samples
    v_target_kmh: Samples | None = sometimes("km/h (a speed cycle)")
    curvature_1_m: Samples | None = sometimes("1/m (a cycle that turns)")
    T_d_l_Nm: Samples | None = sometimes("N m (a cycle of drive torques)")
    T_d_r_Nm: Samples | None = sometimes("N m (a cycle of drive torques)")


class CourseSection(Answer):
    """A stretch of one terrain along a course."""

    s_from_m: Number
    s_to_m: Number
    terrain: str


class CourseProfile(Answer):
    """A course against distance (``GET /api/cycles/{ref}/course``), decimated for a plot:
    elevation (m, 0 at the start: the grade integrated along s), grade (deg and %), target
    speed, each row's terrain; and its terrain sections (from every row)."""

    id: int
    name: str
    length_m: Number
    nominal_duration_s: Number
    rows: int
    s_m: Samples
    elevation_m: Samples
    slope_deg: Samples
    grade_pct: Samples
    v_target_kmh: Samples
    curvature_1_m: Samples | None
    """1/m; None: the course has no curvature column."""
    terrain: list[str]
    sections: list[CourseSection]
