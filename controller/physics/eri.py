"""Equivalent rotational inertia (ERI) of the vehicle at the drive wheels, eqs. (4)-(13).

Every term follows from kinetic-energy conservation, 1/2 m |v_part|^2 = 1/2 J_eri omega_r^2,
with v = omega_r R (R: drive-wheel radius).

Body, eqs. (4)-(5), corrected per docs/physics.md §3.2::

    J_body = (m - 2 m_track) R^2

The tracks' kinetic energy is counted in full by eqs. (6)-(10), so the body term must exclude
them; the paper's eq. (5) ``m R^2`` counts the track mass twice. Road-wheel translation stays
in the body mass; only their rotation is added by eq. (12).

Track runs (per side), eqs. (7)-(10), docs/physics.md §3.3: an element of the front run,
inclined at the approach angle phi_A, moves with the pull speed v along the run plus the
vehicle speed v, so |v|^2 = 2 v^2 (1 - cos phi_A); the upper run moves at 2 v; the ground
run is at rest::

    J_front = 2 m_f R^2 (1 - cos phi_A)    J_upper = 4 m_u R^2
    J_rear  = 2 m_r R^2 (1 - cos phi_D)    J_lower = 0

For a closed track whose run masses follow its geometry the sum is exactly 2 m_track R^2
(the test suite checks this property).

Road wheels (per side), eqs. (11)-(12), corrected per docs/physics.md §3.4: with
J_r = 1/2 m_r (r1^2 + r2^2) and v = omega_r R = omega_rw r1, energy conservation gives::

    J_rw = n_r 1/2 m_r (r1^2 + r2^2) (R / r1)^2

The paper prints the factor as r2^2 / r1^2, which is not what eq. (11) implies.
``paper_literal=True`` reproduces the printed eqs. (5) and (12) for comparison.

Total, eq. (13): J_total = J_body + 2 J_track + 2 J_rw; per side delta * J_total (eq. 20).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from controller.data.profile import VehicleProfile


@dataclass(frozen=True)
class EriBreakdown:
    """ERI at the drive wheels (kg m^2). Track and road-wheel values are per side."""

    body: float
    track_front: float
    track_upper: float
    track_rear: float
    track_lower: float
    track_side: float
    roadwheels_side: float
    total: float
    side: float

    def as_dict(self) -> dict[str, float]:
        """The public ``ddtv eri --json`` keys, values in kg m^2."""
        return asdict(self)


def eri_breakdown(
    profile: VehicleProfile, *, paper_literal: bool = False, delta: float = 0.5
) -> EriBreakdown:
    """ERI breakdown of ``profile``; ``side`` is ``delta * total`` (eq. 20, delta = 0.5)."""
    R = profile.drive_wheel_radius_m
    R2 = R * R
    track = profile.track
    body_mass_kg = profile.mass_kg if paper_literal else profile.mass_kg - 2.0 * track.total_kg
    body = body_mass_kg * R2

    front = 2.0 * track.front_kg * R2 * (1.0 - math.cos(math.radians(profile.approach_angle_deg)))
    upper = 4.0 * track.upper_kg * R2
    rear = 2.0 * track.rear_kg * R2 * (1.0 - math.cos(math.radians(profile.departure_angle_deg)))
    lower = 0.0
    track_side = front + upper + rear + lower

    rw = profile.roadwheels
    r1, r2 = rw.outer_radius_m, rw.inner_radius_m
    wheel_inertia_kg_m2 = 0.5 * rw.mass_kg * (r1 * r1 + r2 * r2)
    ratio = (r2 * r2) / (r1 * r1) if paper_literal else R2 / (r1 * r1)
    roadwheels_side = rw.count_per_side * wheel_inertia_kg_m2 * ratio

    total = body + 2.0 * track_side + 2.0 * roadwheels_side
    return EriBreakdown(
        body=body,
        track_front=front,
        track_upper=upper,
        track_rear=rear,
        track_lower=lower,
        track_side=track_side,
        roadwheels_side=roadwheels_side,
        total=total,
        side=delta * total,
    )
