"""Terrains on the server: the built-in ones, those an operator uploaded, and what a run,
a schedule group and a course make of a terrain reference (docs/server.md, "Terrains").

A reference is a built-in terrain name (``hard``, ``dry-sand`` ...), the name of an uploaded
terrain, or (in ``POST /api/runs``) a terrain JSON object of the public format
(``controller.data.terrain``). A bad one is a 422 naming the field and the rule, before
anything is stored.
"""

from __future__ import annotations

import json
from collections.abc import Collection
from dataclasses import dataclass
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from controller.data.course import Course
from controller.data.errors import InputError
from controller.data.profile import VehicleProfile
from controller.data.terrain import HARD, parse_terrain, terrain_names
from controller.protocol import CycleSpec
from server.db.models import Cycle, Run, Schedule, ScheduleGroup
from server.db.models import Terrain as TerrainRow
from server.errors import from_input_error, unprocessable

COURSE_KIND = "course"
"""``cycles.kind`` of a course (a cycle CSV whose first column is ``s_m``)."""


@dataclass(frozen=True)
class RunTerrain:
    """A resolved terrain: its name, and the JSON of an uploaded (or inline) one."""

    name: str
    data: dict[str, Any] | None = None
    """The terrain JSON (None for a built-in: the worker knows it by name)."""

    @property
    def soft(self) -> bool:
        return self.name != HARD

    @property
    def start_value(self) -> str | dict[str, Any] | None:
        """Protocol ``start.terrain``: None for ``hard``, the name of another built-in, the
        JSON of an uploaded terrain."""
        if self.data is not None:
            return self.data
        return None if self.name == HARD else self.name


def uploaded(db: Session) -> dict[str, dict[str, Any]]:
    """The uploaded terrains' JSON by name."""
    return {t.name: t.data for t in db.scalars(select(TerrainRow).order_by(TerrainRow.name))}


def _unknown(ref: str, names: Collection[str]) -> str:
    known = ", ".join(terrain_names())
    extra = f"; uploaded: {', '.join(sorted(names))}" if names else ""
    return f"unknown terrain {ref!r} (built-in: {known}{extra})"


def resolve_terrain(
    db: Session, ref: str | dict[str, Any] | None, field: str = "terrain"
) -> RunTerrain:
    """``ref`` as a terrain: None is ``hard``; a name is a built-in or an uploaded terrain; an
    object is checked against the terrain format. 422 on ``field`` otherwise."""
    if ref is None:
        return RunTerrain(HARD)
    if isinstance(ref, dict):
        try:
            terrain = parse_terrain(field, json.dumps(ref).encode())
        except InputError as err:
            raise from_input_error(err, prefix=field) from None
        return RunTerrain(terrain.name, terrain.model_dump(mode="json"))
    if ref in terrain_names():
        return RunTerrain(ref)
    row = db.scalars(select(TerrainRow).where(TerrainRow.name == ref)).first()
    if row is None:
        raise unprocessable(field, _unknown(ref, uploaded(db)))
    return RunTerrain(row.name, row.data)


def check_tracks(profile: VehicleProfile, needs_soil: str | None, field: str) -> None:
    """A soft terrain (``needs_soil``: what needs it, for the message) needs the profile's
    ``tracks`` section: 422 on ``field`` naming it otherwise."""
    if needs_soil is not None and not profile.can_run_on_soil:
        raise unprocessable(
            field,
            f"{needs_soil} is soft ground: the profile {profile.name!r} needs a tracks section"
            ' (tracks: {"width_m", "contact_length_m"})',
        )


def course_soil(cycle: Cycle) -> str | None:
    """The first soft terrain a course's ``terrain`` column names, or None (a time cycle,
    or a course on hard ground only)."""
    if cycle.kind != COURSE_KIND:
        return None
    from controller.data.course import parse_course_csv

    names = [t.get("name", "") for t in cycle.terrains or []]
    course = parse_course_csv(cycle.name, cycle.csv, names)
    soft = [name for name in course.terrains.values() if name != HARD]
    return soft[0] if soft else None


def course_terrains(course: Course, available: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """The uploaded terrains ``course`` names, as JSON (kept with the course)."""
    used = set(course.terrains.values())
    return [available[name] for name in sorted(used) if name in available]


def terrain_in_use(db: Session, name: str) -> str | None:
    """What still names the uploaded terrain ``name`` by name: a schedule group (runs and
    courses keep a copy of its JSON)."""
    group = db.scalars(
        select(ScheduleGroup)
        .join(Schedule, ScheduleGroup.schedule_id == Schedule.id)
        .where(ScheduleGroup.terrain == name, Schedule.deleted_at.is_(None))
    ).first()
    if group is not None:
        return f"schedule {group.schedule.name!r} (group {group.name!r}) uses terrain {name!r}"
    return None


def run_terrain_name(run: Run) -> str:
    """The run's terrain name (``hard`` for a run from before terrains)."""
    return run.terrain or HARD


def cycle_spec(cycle: Cycle) -> CycleSpec:
    """Protocol ``start.cycle`` of ``cycle``: a built-in time cycle by name (the worker has
    it), anything else (an uploaded cycle, and every course: the worker reads a course from
    its CSV) as its CSV text."""
    if cycle.builtin and cycle.kind != COURSE_KIND:
        return CycleSpec(builtin=cycle.name)
    return CycleSpec(csv=cycle.csv.decode("utf-8"), name=cycle.name)


def start_terrain(run: Run) -> dict[str, Any]:
    """The terrain fields of the run's protocol ``start``: ``terrain`` (None = hard, a
    built-in name, or an uploaded terrain's JSON) and ``course_terrains`` (the uploaded
    terrains its course names). ``Start(..., **start_terrain(run))``."""
    terrain = RunTerrain(run_terrain_name(run), run.terrain_data)
    return {
        "terrain": terrain.start_value,
        "course_terrains": list(run.cycle.terrains or []),
    }
