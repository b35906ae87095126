"""Vehicle profile: the emulated DDTV (Table 1; running-gear defaults: docs/physics.md §3.6).

Profile JSON (public format)::

    {"name": "30t", "mass_kg": 30000, "drive_wheel_radius_m": 0.286,
     "frontal_area_m2": 4.84, "drag_coefficient": 1.0, "air_density_kg_m3": 1.22,
     "rolling_resistance": 0.05, "approach_angle_deg": 28.3, "departure_angle_deg": 30.1,
     "wheel_reducer_ratio": 30,
     "track": {"front_kg": 152.3, "upper_kg": 731.2, "rear_kg": 144.0, "lower_kg": 472.5},
     "roadwheels": {"count_per_side": 6, "mass_kg": 110, "outer_radius_m": 0.33,
                    "inner_radius_m": 0.22},
     "steering": {"track_contact_length_m": 3.6, "tread_m": 2.55,
                  "lateral_resistance_max": 0.7, "yaw_inertia_kg_m2": null},
     "tracks": {"width_m": 0.55, "contact_length_m": 3.6}}

``mass_kg`` is the whole vehicle including both tracks; track masses are per side.
``steering`` is optional (docs/physics.md §16): without it the vehicle drives straight exactly
as before; ``yaw_inertia_kg_m2: null`` takes the default of
``controller.physics.steering.default_yaw_inertia_kg_m2``. ``tracks`` is optional too
(docs/physics.md §18): each track's width and length on the ground, which a soft terrain
needs (:attr:`VehicleProfile.can_run_on_soil`); on hard ground it is not used. With
``steering``, ``steering.track_contact_length_m`` must equal ``tracks.contact_length_m``.
"""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)

Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class TrackMasses(_Strict):
    """Mass of each run of one track (kg, per side). Fig. 2: front, upper, rear, lower."""

    front_kg: NonNegative
    upper_kg: NonNegative
    rear_kg: NonNegative
    lower_kg: NonNegative

    @property
    def total_kg(self) -> float:
        return self.front_kg + self.upper_kg + self.rear_kg + self.lower_kg


class RoadWheels(_Strict):
    """Road wheels of one side: ring-shaped, eq. (11)."""

    count_per_side: Annotated[int, Field(ge=0, le=20)]
    mass_kg: NonNegative
    outer_radius_m: Positive
    inner_radius_m: NonNegative

    @model_validator(mode="after")
    def _inner_below_outer(self) -> RoadWheels:
        if self.inner_radius_m >= self.outer_radius_m:
            raise ValueError("inner_radius_m: must be smaller than outer_radius_m (r2 < r1)")
        return self


class Steering(_Strict):
    """Skid-steering parameters (docs/physics.md §16; STEERING.md's symbols L, B, mu_max, I_z)."""

    track_contact_length_m: Positive
    """L: length of each track on the ground (m)."""
    tread_m: Positive
    """B: distance between the two tracks' centre lines (m)."""
    lateral_resistance_max: Annotated[float, Field(gt=0, le=1.5, allow_inf_nan=False)]
    """mu_max: Nikitin's lateral resistance coefficient at a turning radius of B / 2."""
    yaw_inertia_kg_m2: Positive | None = None
    """I_z: yaw moment of inertia of the vehicle (kg m^2); None: the documented default."""
    high_speed_correction: bool = False
    """Wong's high-speed factor on the turning moment (docs/physics.md §16.2): off by default."""


class Tracks(_Strict):
    """Each track's contact patch on the ground (docs/physics.md §18.2: b and l), for soil."""

    width_m: Annotated[float, Field(gt=0, le=2.0, allow_inf_nan=False)]
    """b: width of one track (m)."""
    contact_length_m: Annotated[float, Field(gt=0, le=10.0, allow_inf_nan=False)]
    """l: length of one track on the ground (m); ``steering.track_contact_length_m`` too."""


class RoadLoad(_Strict):
    """The road load as coastdown coefficients (docs/physics.md §2.5):
    F = A sgn(v) cos(theta) + B v + C v |v| + m g sin(theta), the signs of eq. (2)."""

    a_n: NonNegative
    """A (N): the constant part (rolling resistance on the flat)."""
    b_n_s_m: NonNegative
    """B (N s/m): the part proportional to speed."""
    c_n_s2_m2: NonNegative
    """C (N s^2/m^2): the part proportional to the speed squared (aerodynamic)."""


PHYSICAL_ROAD_LOAD = (
    "frontal_area_m2",
    "drag_coefficient",
    "air_density_kg_m3",
    "rolling_resistance",
)
"""The profile fields eq. (2) takes the road load from when there is no ``road_load``."""


class VehicleProfile(_Strict):
    """Parameters of the emulated vehicle (Table 1). Units in the field names."""

    name: Annotated[str, Field(min_length=1, max_length=64)]
    mass_kg: Positive
    drive_wheel_radius_m: Positive
    frontal_area_m2: Positive | None = None
    """A (m^2); with the next three, required unless ``road_load`` is given."""
    drag_coefficient: NonNegative | None = None
    air_density_kg_m3: NonNegative | None = None
    rolling_resistance: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)] | None = None
    approach_angle_deg: float
    departure_angle_deg: float
    wheel_reducer_ratio: Positive
    track: TrackMasses
    roadwheels: RoadWheels
    steering: Steering | None = None
    road_load: RoadLoad | None = None
    """Coastdown coefficients used instead of ``rolling_resistance`` and the drag fields for
    the road load: with them those four may be left out (given, they stay validated, and
    unused for the road load)."""
    tracks: Tracks | None = None
    """The tracks' contact patch: needed on a soft terrain only (docs/physics.md §18)."""

    @field_validator("approach_angle_deg", "departure_angle_deg")
    @classmethod
    def _angle_range(cls, value: float) -> float:
        if not (math.isfinite(value) and 0.0 < value < 90.0):
            raise ValueError("angle must be between 0 and 90 degrees (exclusive)")
        return value

    @field_validator("tracks")
    @classmethod
    def _one_contact_length(cls, value: Tracks | None, info: ValidationInfo) -> Tracks | None:
        # declared after ``steering``, so a valid steering section is in info.data
        steering = info.data.get("steering")
        if (
            value is not None
            and isinstance(steering, Steering)
            and steering.track_contact_length_m != value.contact_length_m
        ):
            raise ValueError(
                "contact_length_m: must equal steering.track_contact_length_m"
                f" ({value.contact_length_m:g} m given, {steering.track_contact_length_m:g} m"
                " there): the same track on the same ground"
            )
        return value

    @model_validator(mode="after")
    def _road_load_given(self) -> VehicleProfile:
        if self.road_load is None:
            missing = [name for name in PHYSICAL_ROAD_LOAD if getattr(self, name) is None]
            if missing:
                raise ValueError(
                    f"{missing[0]}: required unless road_load gives the coastdown"
                    f" coefficients (missing: {', '.join(missing)})"
                )
        return self

    @model_validator(mode="after")
    def _body_mass_positive(self) -> VehicleProfile:
        if self.mass_kg <= 2.0 * self.track.total_kg:
            raise ValueError("mass_kg: must exceed the mass of both tracks (2 x track total)")
        return self

    @property
    def can_run_on_soil(self) -> bool:
        """Whether the profile can drive on a soft terrain: it needs its ``tracks`` section
        (docs/physics.md §18.2); on ``hard`` ground every profile can."""
        return self.tracks is not None

    @property
    def drag_area_m2(self) -> float | None:
        """C_D * A (m^2); None when the profile leaves them out (it has ``road_load``)."""
        if self.drag_coefficient is None or self.frontal_area_m2 is None:
            return None
        return self.drag_coefficient * self.frontal_area_m2
