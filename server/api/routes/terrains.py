"""Terrains: the built-in soils and those an operator uploads (docs/server.md, "Terrains").

Included by the cycles router (``server.api.routes.cycles``): terrains go with courses.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter
from pydantic import ConfigDict, Field
from sqlalchemy import select

from controller.data.terrain import PARAMETERS, Terrain, list_terrains, terrain_names
from server.api.deps import DbDep, Operator, Viewer
from server.db.models import Terrain as TerrainRow
from server.errors import conflict, not_found, unprocessable
from server.schemas.base import stamp
from server.schemas.terrains import TerrainPublic
from server.terrains import terrain_in_use

router = APIRouter(tags=["terrains"])


class TerrainIn(Terrain):
    """``POST /api/terrains``: the public terrain JSON, and optionally a description."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    description: Annotated[str, Field(max_length=2000)] = ""


def terrain_public(row: TerrainRow) -> TerrainPublic:
    data: dict[str, Any] = row.data
    return TerrainPublic(
        name=row.name,
        code=None,
        description=row.description,
        soft=True,
        builtin=False,
        **{field: data[field] for field in PARAMETERS},
        created_at=stamp(row.created_at),
    )


def builtin_public() -> list[TerrainPublic]:
    return [TerrainPublic(**t, builtin=True, created_at=None) for t in list_terrains()]


@router.get("/terrains")
def list_all(_: Viewer, db: DbDep) -> list[TerrainPublic]:
    """The built-in terrains in code order (``hard`` first), then the uploaded ones by name."""
    rows = db.scalars(select(TerrainRow).order_by(TerrainRow.name))
    return [*builtin_public(), *(terrain_public(r) for r in rows)]


@router.post("/terrains", status_code=201)
def upload_terrain(body: TerrainIn, who: Operator, db: DbDep) -> TerrainPublic:
    """Store a terrain (the public terrain JSON); runs, schedule groups and courses may then
    name it. A built-in's name, or one already taken, is a 422 on ``name``."""
    if body.name in terrain_names():
        raise unprocessable("name", f"{body.name!r} is a built-in terrain: give it its own name")
    if db.scalars(select(TerrainRow).where(TerrainRow.name == body.name)).first() is not None:
        raise unprocessable("name", f"a terrain named {body.name!r} exists")
    data = Terrain.model_validate(body.model_dump(exclude={"description"})).model_dump(mode="json")
    row = TerrainRow(name=body.name, description=body.description, data=data, created_by=who.name)
    db.add(row)
    db.flush()
    return terrain_public(row)


def _row(db: DbDep, name: str) -> TerrainRow:
    row = db.scalars(select(TerrainRow).where(TerrainRow.name == name)).first()
    if row is None:
        raise not_found("uploaded terrain", name)
    return row


@router.get("/terrains/{name}")
def read_terrain(name: str, _: Viewer, db: DbDep) -> TerrainPublic:
    for t in builtin_public():
        if t.name == name:
            return t
    return terrain_public(_row(db, name))


@router.delete("/terrains/{name}", status_code=204)
def delete_terrain(name: str, _: Operator, db: DbDep) -> None:
    """Remove an uploaded terrain (runs and courses that used it keep a copy); 409 while a
    schedule group names it, or for a built-in."""
    if name in terrain_names():
        raise conflict("built-in terrains cannot be deleted")
    row = _row(db, name)
    used = terrain_in_use(db, name)
    if used is not None:
        raise conflict(used)
    db.delete(row)
