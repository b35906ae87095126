"""First contents of a new database: the built-in profiles (``20t``, ``30t``), the built-in
cycles (Table 2's ``straight`` and ``slopes``, and ``turns`` and ``pivot``) and courses
(``sand-hill``), the paper's
Table 2 schedule and the ``Steering`` schedule. Seeding is
idempotent: what exists (by name) is left as it is, so an edited seed survives restarts."""

from __future__ import annotations

from importlib import resources
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from controller.data.builtin import (
    builtin_cycle_csv,
    course_names,
    cycle_names,
    load_course,
    load_cycle,
    load_profile,
)
from controller.data.course import Course as CoreCourse
from controller.data.cycle import Cycle as CoreCycle
from controller.data.profile import VehicleProfile
from controller.physics.eri import eri_breakdown
from controller.vocabulary import ControlLaw
from server.criteria import PIVOT_CRITERIA, TABLE2_CRITERIA, TURNS_CRITERIA, Criterion
from server.db.models import Cycle, Profile, ProfileVersion, Schedule, ScheduleGroup
from server.terrains import COURSE_KIND, course_terrains

SEED_PROFILES = ("20t", "30t")
TABLE2_NAME = "Table 2 (paper)"
TABLE2_GROUPS = (
    ("Group 1: 20 t, straight line without slope", "20t", "straight"),
    ("Group 2: 30 t, straight line without slope", "30t", "straight"),
    ("Group 3: 30 t, straight line with slopes 4-20 deg", "30t", "slopes"),
)
STEERING_NAME = "Steering"
STEERING_GROUPS = (
    ("Turns: 20 t, 30 m and 15 m left and right, lane change", "20t", "turns", TURNS_CRITERIA),
    ("Turns: 30 t, 30 m and 15 m left and right, lane change", "30t", "turns", TURNS_CRITERIA),
    (
        "Pivot: 20 t, about the standing inner track, from standstill",
        "20t",
        "pivot",
        PIVOT_CRITERIA,
    ),
)
CYCLE_DESCRIPTIONS = {
    "straight": "Table 2 groups 1-2: straight line without slope",
    "slopes": "Table 2 group 3: straight line with slopes of 4, 8, 12, 15, 18, 20 deg",
    "turns": "Skid steering: steady turns at 30 m and 15 m, left and right, then a lane change",
    "pivot": "Skid steering: pivot turns about the standing inner track, from standstill",
    "sand-hill": "Course, 1.5 km: hard road, dry sand, a 12 % sand climb, snow, hard road",
}


def profile_version(profile: VehicleProfile, version: int) -> ProfileVersion:
    return ProfileVersion(
        version=version,
        data=profile.model_dump(mode="json"),
        eri=eri_breakdown(profile).as_dict(),
    )


def cycle_row(
    name: str, data: bytes, cycle: CoreCycle, builtin: bool, description: str = ""
) -> Cycle:
    return Cycle(
        name=name,
        description=description,
        builtin=builtin,
        csv=data,
        sha256=cycle.sha256,
        kind=cycle.kind,
        n_samples=cycle.n_samples,
        duration_s=cycle.duration_s,
    )


def course_row(
    name: str,
    data: bytes,
    course: CoreCourse,
    available: dict[str, dict[str, Any]],
    builtin: bool,
    description: str = "",
) -> Cycle:
    """A course as a cycle row (kind ``course``): its rows, its nominal duration, and the
    uploaded terrains (``available``, by name) its ``terrain`` column names."""
    return Cycle(
        name=name,
        description=description,
        builtin=builtin,
        csv=data,
        sha256=course.sha256,
        kind=COURSE_KIND,
        n_samples=course.n_rows,
        duration_s=course.nominal_duration_s(),
        terrains=course_terrains(course, available),
    )


def seed(db: Session) -> dict[str, Any]:
    """Add whatever of the seed is missing; returns what was added."""
    added: dict[str, list[str]] = {"profiles": [], "cycles": [], "schedules": []}
    for name in SEED_PROFILES:
        if db.scalars(select(Profile).where(Profile.name == name)).first() is None:
            row = Profile(name=name, builtin=True, current_version=1)
            row.versions.append(profile_version(load_profile(name), 1))
            db.add(row)
            added["profiles"].append(name)
    for name in cycle_names():
        if db.scalars(select(Cycle).where(Cycle.name == name)).first() is None:
            db.add(
                cycle_row(
                    name,
                    builtin_cycle_csv(name),
                    load_cycle(name),
                    True,
                    CYCLE_DESCRIPTIONS.get(name, ""),
                )
            )
            added["cycles"].append(name)
    for name in course_names():
        if db.scalars(select(Cycle).where(Cycle.name == name)).first() is None:
            course = load_course(name)
            data = (
                resources.files("controller.data") / "builtin/courses" / f"{name}.csv"
            ).read_bytes()
            description = CYCLE_DESCRIPTIONS.get(name, "")
            db.add(course_row(name, data, course, {}, True, description))
            added["cycles"].append(name)
    db.flush()
    table2 = [(label, p, c, TABLE2_CRITERIA) for label, p, c in TABLE2_GROUPS]
    for name, description, groups in (
        (
            TABLE2_NAME,
            "The paper's test contents (Sensors 2018, Table 2), on the combined bench.",
            table2,
        ),
        (
            STEERING_NAME,
            "Skid steering (beyond the paper): turns and a pivot turn, on the combined bench.",
            list(STEERING_GROUPS),
        ),
    ):
        if _seed_schedule(db, name, description, groups):
            added["schedules"].append(name)
    return added


def _seed_schedule(
    db: Session,
    name: str,
    description: str,
    groups: list[tuple[str, str, str, list[Criterion]]],
) -> bool:
    """Add the schedule ``name`` unless it exists; a group whose seed profile or cycle was
    deleted is left out."""
    if db.scalars(select(Schedule).where(Schedule.name == name)).first() is not None:
        return False
    schedule = Schedule(name=name, description=description)
    for position, (label, profile, cycle, criteria) in enumerate(groups):
        p = db.scalars(select(Profile).where(Profile.name == profile)).first()
        c = db.scalars(select(Cycle).where(Cycle.name == cycle)).first()
        if p is None or c is None:
            continue
        schedule.groups.append(
            ScheduleGroup(
                position=position,
                name=label,
                profile_id=p.id,
                cycle_id=c.id,
                bench_parameters="combined",
                controller=ControlLaw.SPEED_TRACKING,
                repetitions=1,
                criteria=[c_.model_dump() for c_ in criteria],
            )
        )
    db.add(schedule)
    return True
