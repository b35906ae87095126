"""The terrains of one run: the controller's terrain rows, their run-data codes and names.

A run on one terrain has one row; a course has one row per terrain it names, in code order.
Row ``i`` is the controller state's ``terrain_index``; its code is what the run-data column
``terrain`` records (``controller.data.terrain``: built-ins 0-5, file terrains from 100).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from controller.data.course import Course
from controller.data.errors import InputError
from controller.data.terrain import (
    BUILTIN_TERRAINS,
    FIRST_FILE_TERRAIN_CODE,
    HARD,
    Terrain,
    terrain_code,
    terrain_names,
)


@dataclass(frozen=True)
class RunTerrains:
    """Per row: the terrain's name, run-data code and soil (None: hard ground)."""

    names: tuple[str, ...]
    codes: tuple[int, ...]
    soils: tuple[Terrain | None, ...]

    @property
    def soft(self) -> bool:
        """Whether the run needs the soft-soil model (any row a soil)."""
        return any(t is not None for t in self.soils)

    def row_of_code(self, code: int) -> int:
        return self.codes.index(code)

    def by_code(self) -> dict[int, Terrain | None]:
        """Each code's soil (None: hard)."""
        return dict(zip(self.codes, self.soils, strict=True))

    def as_dict(self) -> list[dict[str, Any]]:
        """The code-to-terrain table kept with the run's record."""
        return [
            {"code": c, "name": n, **({} if t is None else t.model_dump())}
            for n, c, t in zip(self.names, self.codes, self.soils, strict=True)
        ]


HARD_ONLY = RunTerrains((HARD,), (0,), (None,))


def single_terrain(terrain: Terrain | None) -> RunTerrains:
    """The table of a run on one terrain (None: hard); a file terrain takes code 100."""
    if terrain is None:
        return HARD_ONLY
    code = terrain_code(terrain.name)
    return RunTerrains(
        (terrain.name,), (FIRST_FILE_TERRAIN_CODE if code is None else code,), (terrain,)
    )


def course_terrains(course: Course, file_terrains: Mapping[str, Terrain]) -> RunTerrains:
    """The table of ``course``: every code it uses, in code order; a file terrain's soil from
    ``file_terrains`` by name (an :class:`InputError` if it is not there)."""
    names, codes, soils = [], [], []
    for code in sorted(course.terrains):
        name = course.terrains[code]
        soil: Terrain | None
        if name == HARD:
            soil = None
        elif name in BUILTIN_TERRAINS:
            soil = BUILTIN_TERRAINS[name]
        elif name in file_terrains:
            soil = file_terrains[name]
        else:
            known = ", ".join([*terrain_names(), *sorted(file_terrains)])
            raise InputError(course.name, "terrain", f"unknown terrain {name!r} (known: {known})")
        names.append(name)
        codes.append(code)
        soils.append(soil)
    return RunTerrains(tuple(names), tuple(codes), tuple(soils))


def terrain_from_spec(spec: str | dict[str, Any] | None, source: str = "start") -> Terrain | None:
    """A protocol ``terrain`` (None or ``hard``: hard; a built-in name; a terrain JSON
    object) as a :class:`Terrain`; a bad one is an :class:`InputError` naming the field."""
    from pydantic import ValidationError

    from controller.data.errors import from_validation_error

    if spec is None or spec == HARD:
        return None
    if isinstance(spec, str):
        if spec not in BUILTIN_TERRAINS:
            raise InputError(source, "terrain", f"unknown terrain {spec!r}")
        return BUILTIN_TERRAINS[spec]
    try:
        terrain = Terrain.model_validate(spec)
    except ValidationError as err:
        inner = from_validation_error("terrain", err)
        raise InputError(source, f"terrain.{inner.field}", inner.rule) from None
    if terrain.name in terrain_names():
        raise InputError(source, "terrain.name", f"{terrain.name!r} is a built-in terrain")
    return terrain
