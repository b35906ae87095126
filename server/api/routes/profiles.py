"""Vehicle profiles with their ERI breakdown; editing makes a new version, runs keep theirs."""

from __future__ import annotations

import math

from fastapi import APIRouter, Request
from sqlalchemy import select
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from controller.data.profile import VehicleProfile
from controller.physics.eri import eri_breakdown
from controller.physics.steering import steering_breakdown
from server.api.deps import DbDep, Operator, Viewer
from server.db.models import Profile, ProfileVersion, ScheduleGroup, utcnow
from server.errors import conflict, unprocessable
from server.resolve import by_ref, name_free
from server.schemas.base import stamp
from server.schemas.profiles import Eri, EriAndSteering, ProfilePublic
from server.seed import profile_version
from server.uploads import (
    BODY_RESPONSES,
    PROFILE_JSON_MAX_BYTES,
    end_read_transaction,
    json_body,
    json_openapi,
)

router = APIRouter(prefix="/api", tags=["profiles"])


def current(profile: Profile) -> ProfileVersion:
    return next(v for v in profile.versions if v.version == profile.current_version)


def profile_public(profile: Profile, version: ProfileVersion | None = None) -> ProfilePublic:
    v = version or current(profile)
    return ProfilePublic(
        id=profile.id,
        name=profile.name,
        version=v.version,
        current_version=profile.current_version,
        builtin=profile.builtin,
        eri=Eri.model_validate(v.eri),
        data=v.data,
        created_at=stamp(profile.created_at),
        updated_at=stamp(v.created_at),
    )


@router.get("/profiles")
def list_profiles(_: Viewer, db: DbDep) -> list[ProfilePublic]:
    rows = db.scalars(select(Profile).where(Profile.deleted_at.is_(None)).order_by(Profile.id))
    return [profile_public(p) for p in rows]


PROFILE_OPENAPI = json_openapi(VehicleProfile)


async def profile_body(request: Request) -> VehicleProfile:
    """The profile JSON of the request, read after its role check; one whose inertias come
    out infinite (finite but huge masses and lengths) is refused, naming them."""
    body = await json_body(request, VehicleProfile, PROFILE_JSON_MAX_BYTES, "profile JSON")
    values = {**eri_breakdown(body).as_dict(), **steering_breakdown(body)}
    infinite = [key for key, value in values.items() if not math.isfinite(value)]
    if infinite:
        rule = (
            f"gives an infinite {', '.join(infinite)} (kg m^2): its masses and lengths are"
            " too large for the equivalent rotational inertia"
        )
        raise unprocessable("profile", rule)
    return body


@router.post("/profiles", status_code=201, openapi_extra=PROFILE_OPENAPI, responses=BODY_RESPONSES)
async def create_profile(_: Operator, db: DbDep, request: Request) -> ProfilePublic:
    """A new profile from the profile JSON (the core's format, ``name`` included)."""
    await end_read_transaction(db)
    return await run_in_threadpool(_create_profile, db, await profile_body(request))


def _create_profile(db: Session, body: VehicleProfile) -> ProfilePublic:
    name_free(db, Profile, body.name, "profile")
    row = Profile(name=body.name, current_version=1)
    row.versions.append(profile_version(body, 1))
    db.add(row)
    db.flush()
    return profile_public(row)


@router.post("/eri", openapi_extra=PROFILE_OPENAPI, responses=BODY_RESPONSES)
async def eri(_: Viewer, db: DbDep, request: Request) -> EriAndSteering:
    """The ERI breakdown of a profile without saving it (kg m^2, eqs. 4-13), and with a
    ``steering`` section the 2 x 2 steering inertia (docs/physics.md §16.1)."""
    await end_read_transaction(db)
    return await run_in_threadpool(_eri, await profile_body(request))


def _eri(body: VehicleProfile) -> EriAndSteering:
    return EriAndSteering(**eri_breakdown(body).as_dict(), **steering_breakdown(body))


@router.get("/profiles/{ref}")
def read_profile(ref: str, _: Viewer, db: DbDep) -> ProfilePublic:
    return profile_public(by_ref(db, Profile, ref, "profile"))


@router.get("/profiles/{ref}/versions")
def profile_versions(ref: str, _: Viewer, db: DbDep) -> list[ProfilePublic]:
    profile = by_ref(db, Profile, ref, "profile")
    return [profile_public(profile, v) for v in profile.versions]


@router.put("/profiles/{ref}", openapi_extra=PROFILE_OPENAPI, responses=BODY_RESPONSES)
async def update_profile(ref: str, _: Operator, db: DbDep, request: Request) -> ProfilePublic:
    """A new version of the profile (runs that used an older one keep it)."""
    await end_read_transaction(db)
    return await run_in_threadpool(_update_profile, db, ref, await profile_body(request))


def _update_profile(db: Session, ref: str, body: VehicleProfile) -> ProfilePublic:
    profile = by_ref(db, Profile, ref, "profile")
    if body.name != profile.name:
        name_free(db, Profile, body.name, "profile", profile.id)
        profile.name = body.name
    latest = max(v.version for v in profile.versions)
    profile.versions.append(profile_version(body, latest + 1))
    profile.current_version = latest + 1
    profile.updated_at = utcnow()
    db.flush()
    return profile_public(profile)


@router.delete("/profiles/{ref}", status_code=204)
def delete_profile(ref: str, _: Operator, db: DbDep) -> None:
    """Hide the profile; runs that used it keep their version. Refused while a schedule
    group uses it."""
    profile = by_ref(db, Profile, ref, "profile")
    used = db.scalars(select(ScheduleGroup).where(ScheduleGroup.profile_id == profile.id)).first()
    if used is not None:
        raise conflict(f"schedule {used.schedule.name!r} uses profile {profile.name!r}")
    profile.deleted_at = utcnow()
    profile.name = f"{profile.name}~deleted-{profile.id}"
