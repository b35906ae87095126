"""Vehicle profiles and their ERI breakdown."""

from __future__ import annotations

from server.schemas.base import Answer, Document, Number, sometimes


class Eri(Answer):
    """The ERI breakdown (kg m^2, eqs. 4-13; track and road-wheel values per side): the keys
    of ``ddtv eri --json``."""

    body: Number
    track_front: Number
    track_upper: Number
    track_rear: Number
    track_lower: Number
    track_side: Number
    roadwheels_side: Number
    total: Number
    side: Number


class EriAndSteering(Eri):
    """The ERI breakdown and, of a profile with a steering section, the 2 x 2 steering
    inertia (kg m^2, docs/physics.md §16.1)."""

    yaw_inertia: Number | None = sometimes("I_z (with a steering section)")
    steering_own: Number | None = sometimes("J_ll = J_rr (with a steering section)")
    steering_cross: Number | None = sometimes("J_lr (with a steering section)")


class ProfilePublic(Answer):
    id: int
    name: str
    version: int
    current_version: int
    builtin: bool
    eri: Eri
    data: Document
    """The profile JSON (the core's format)."""
    created_at: str
    updated_at: str
    """When this version was made."""
