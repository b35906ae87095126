"""First contents of a new database: the built-in profiles (``20t``, ``30t``), the Table 2
driving conditions (``straight``, ``slopes``) and the paper's Table 2 schedule. Seeding is
idempotent: what exists (by name) is left as it is, so an edited seed survives restarts."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from controller.data.builtin import builtin_cycle_csv, cycle_names, load_cycle, load_profile
from controller.data.cycle import Cycle as CoreCycle
from controller.data.profile import VehicleProfile
from controller.physics.eri import eri_breakdown
from server.criteria import TABLE2_CRITERIA
from server.db.models import Cycle, Profile, ProfileVersion, Schedule, ScheduleGroup

SEED_PROFILES = ("20t", "30t")
TABLE2_NAME = "Table 2 (paper)"
TABLE2_GROUPS = (
    ("Group 1: 20 t, straight line without slope", "20t", "straight"),
    ("Group 2: 30 t, straight line without slope", "30t", "straight"),
    ("Group 3: 30 t, straight line with slopes 4-20 deg", "30t", "slopes"),
)
CYCLE_DESCRIPTIONS = {
    "straight": "Table 2 groups 1-2: straight line without slope",
    "slopes": "Table 2 group 3: straight line with slopes of 4, 8, 12, 15, 18, 20 deg",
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
    db.flush()
    if db.scalars(select(Schedule).where(Schedule.name == TABLE2_NAME)).first() is None:
        schedule = Schedule(
            name=TABLE2_NAME,
            description="The paper's test contents (Sensors 2018, Table 2), on the combined bench.",
        )
        for position, (label, profile, cycle) in enumerate(TABLE2_GROUPS):
            p = db.scalars(select(Profile).where(Profile.name == profile)).first()
            c = db.scalars(select(Cycle).where(Cycle.name == cycle)).first()
            if p is None or c is None:
                continue  # a seed profile or cycle was deleted: leave the schedule out
            schedule.groups.append(
                ScheduleGroup(
                    position=position,
                    name=label,
                    profile_id=p.id,
                    cycle_id=c.id,
                    bench_parameters="combined",
                    controller="speed-tracking",
                    repetitions=1,
                    criteria=[c_.model_dump() for c_ in TABLE2_CRITERIA],
                )
            )
        db.add(schedule)
        added["schedules"].append(TABLE2_NAME)
    return added
