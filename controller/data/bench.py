"""Bench configuration: the load-emulation hardware, its controller and the simulated test object.

Bench JSON (public format; every section and field is optional except ``name``, defaults are
the paper's Table 1 bench)::

    {"name": "paper", "sample_rate_hz": 500, "substeps": 4, "seed": 0,
     "inertia": {"gearbox_kg_m2": 491.10, "dynamometer_kg_m2": 42.60, "shaft_kg_m2": 7.95},
     "damping_nm_s_rad": 27.0,
     "dynamometer": {"time_constant_s": 0.001, "torque_limit_nm": 40000,
                     "power_limit_w": 1200000},
     "delays": {"command_samples": 0, "measurement_samples": 0},
     "gains": {"bandwidth_rad_s": 50, "integral_ratio": 0.2,
               "kp_nm_s_rad": null, "ki_nm_rad": null, "kd_nm_s2_rad": 0,
               "derivative_filter_s": 0.004},
     "nonideal": {"torque_noise_nm": 0, "encoder_pulses_per_rev": 0,
                  "coulomb_friction_nm": 0, "viscous_friction_nm_s_rad": 0,
                  "true_inertia_factor": 1.0},
     "test_object": {"motor_torque_limit_nm": 666.667, "motor_power_limit_w": 400000,
                     "motor_time_constant_s": 0.01, "driver_kp_nm_s_rad": 4000,
                     "driver_ki_nm_rad": 3000},
     "divergence": {"speed_error_rad_s": 5.0, "command_activity_ratio": 0.1},
     "limits": {"shaft_speed_rad_s": {"warn": 60, "stop": 70, "estop": 80}, ...},
     "safety": {"stop_deceleration_rad_s2": 10, "feedback_timeout_s": 0.05, ...}}

All inertias, torques and damping are referred to the drive-wheel shaft (docs/physics.md §1.1),
so J_t = J_gb + J_D + J_c = 541.65 kg m^2 for the paper's bench. Default PID gains follow
docs/physics.md §8.4: Kp = J_t * bandwidth, Ki = integral_ratio * Kp * bandwidth.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from controller.vocabulary import SAMPLE_RATE_HZ

Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Samples = Annotated[int, Field(ge=0, le=500)]
"""A delay in samples (up to 1 s at 500 Hz)."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Inertia(_Strict):
    """Rotating parts of one bench side (kg m^2), at the drive-wheel shaft, eq. (21)."""

    gearbox_kg_m2: Positive = 491.10
    dynamometer_kg_m2: Positive = 42.60
    shaft_kg_m2: NonNegative = 7.95

    @property
    def total_kg_m2(self) -> float:
        """J_t = J_gb + J_D + J_c, eq. (22)."""
        return self.gearbox_kg_m2 + self.dynamometer_kg_m2 + self.shaft_kg_m2


class Dynamometer(_Strict):
    """Dynamometer torque response (eq. 23) and rating, at the drive-wheel shaft."""

    time_constant_s: NonNegative = 0.001
    torque_limit_nm: Positive = 40_000.0
    power_limit_w: Positive = 1_200_000.0


class Delays(_Strict):
    """Whole-sample transport delays (CAN and computation), docs/physics.md §5.4."""

    command_samples: Samples = 0
    measurement_samples: Samples = 0


class Gains(_Strict):
    """Speed-tracking PID gains. ``None`` means derived from J_t and the bandwidth."""

    bandwidth_rad_s: Positive = 50.0
    integral_ratio: NonNegative = 0.2
    kp_nm_s_rad: NonNegative | None = None
    ki_nm_rad: NonNegative | None = None
    kd_nm_s2_rad: NonNegative = 0.0
    derivative_filter_s: Positive = 0.004


class NonIdeal(_Strict):
    """Non-idealities of the real bench that the controller does not know about."""

    torque_noise_nm: NonNegative = 0.0
    """Standard deviation of each torque sensor's white noise (N m)."""
    encoder_pulses_per_rev: Annotated[int, Field(ge=0, le=10_000_000)] = 0
    """Speed-sensor resolution; 0 means an ideal speed sensor."""
    coulomb_friction_nm: NonNegative = 0.0
    viscous_friction_nm_s_rad: NonNegative = 0.0
    true_inertia_factor: Annotated[float, Field(gt=0.1, lt=10.0, allow_inf_nan=False)] = 1.0
    """True bench inertia divided by the J_t the controller uses."""


class TestObject(_Strict):
    """The simulated vehicle drive system on the bench: driver model and drive motors (eq. 18)."""

    motor_torque_limit_nm: Positive = 20_000.0 / 30.0
    motor_power_limit_w: Positive = 400_000.0
    motor_time_constant_s: NonNegative = 0.010
    driver_kp_nm_s_rad: NonNegative = 4000.0
    driver_ki_nm_rad: NonNegative = 3000.0


class Divergence(_Strict):
    """When a batch run is declared unstable (IMD beyond its limit, or a runaway)."""

    speed_error_rad_s: Positive = 5.0
    """|omega_t - omega_r| above this on either side."""
    command_activity_ratio: Positive = 0.1
    """Mean |T_D*[k] - T_D*[k-1]| over ~0.2 s above this fraction of the torque limit."""


class Threshold(_Strict):
    """Thresholds of one limited quantity: crossing ``warn`` raises a warning, ``stop`` a
    controlled stop, ``estop`` an emergency stop. ``None`` disables that level."""

    warn: NonNegative | None = None
    stop: NonNegative | None = None
    estop: NonNegative | None = None


class Limits(_Strict):
    """Safety limits of the bench, as data with units (absolute values, either side)."""

    shaft_speed_rad_s: Threshold = Threshold(warn=60.0, stop=70.0, estop=80.0)
    dyno_torque_nm: Threshold = Threshold(warn=38_000.0, stop=None, estop=45_000.0)
    dyno_power_w: Threshold = Threshold(warn=1_100_000.0, stop=1_200_000.0, estop=1_300_000.0)
    tracking_error_rad_s: Threshold = Threshold(warn=0.5, stop=2.0, estop=5.0)
    command_slope_nm_s: Threshold = Threshold(warn=None, stop=None, estop=5_000_000.0)
    """|dT_D*/dt| of the dynamometer command."""


class Safety(_Strict):
    """How the worker stops, and what it watches."""

    stop_deceleration_rad_s2: Positive = 10.0
    """Controlled stop: shaft deceleration (rad/s^2) within the dynamometer's limits."""
    stop_timeout_s: Positive = 30.0
    feedback_timeout_s: Positive = 0.05
    """No sensor frame for this long: lost CAN feedback, emergency stop."""
    drive_watchdog_s: Positive = 0.1
    """The drives' own command timeout (simulated drives honour it; real ones are set so)."""
    overrun_limit: Annotated[int, Field(ge=0)] = 50
    overrun_window: Annotated[int, Field(ge=1)] = 500
    """More than ``overrun_limit`` overruns within ``overrun_window`` ticks: controlled stop."""
    on_server_link_lost: Literal["finish", "stop"] = "stop"
    server_link_timeout_s: Positive = 2.0

    @model_validator(mode="after")
    def _burst_fits_window(self) -> Safety:
        if self.overrun_limit >= self.overrun_window:
            raise ValueError("overrun_limit: must be smaller than overrun_window")
        return self


class SideModel(_Strict):
    """What the controller assumes of one bench side (docs/physics.md §17)."""

    inertia_kg_m2: Positive
    """J_t of the side: gearbox, dynamometer and shaft together (kg m^2)."""
    viscous_damping_nm_s_rad: NonNegative
    """Total viscous damping, B plus any extra viscous loss (N m s/rad)."""
    coulomb_friction_nm: NonNegative = 0.0
    command_delay_samples: Samples = 0
    dynamometer_time_constant_s: NonNegative = 0.0


class BenchModel(_Strict):
    """The controller's model of the bench, per side, and where it comes from."""

    left: SideModel
    right: SideModel
    source: Annotated[str, Field(max_length=500)] = ""
    """Where the values come from, e.g. "identified 2026-12-16T10:00:00Z ..."."""

    def side(self, index: int) -> SideModel:
        return self.left if index == 0 else self.right


class BenchConfig(_Strict):
    """One bench: plant, controller settings, non-idealities and the simulated test object."""

    name: Annotated[str, Field(min_length=1, max_length=64)]
    sample_rate_hz: Annotated[float, Field(gt=0, le=20_000, allow_inf_nan=False)] = SAMPLE_RATE_HZ
    substeps: Annotated[int, Field(ge=1, le=64)] = 4
    seed: Annotated[int, Field(ge=0)] = 0
    inertia: Inertia = Inertia()
    damping_nm_s_rad: NonNegative = 27.0
    dynamometer: Dynamometer = Dynamometer()
    delays: Delays = Delays()
    gains: Gains = Gains()
    nonideal: NonIdeal = NonIdeal()
    test_object: TestObject = TestObject()
    divergence: Divergence = Divergence()
    limits: Limits = Limits()
    safety: Safety = Safety()
    model: BenchModel | None = None
    """What the controller assumes (None: the nominal plant values above, as the paper)."""

    @property
    def sample_time_s(self) -> float:
        return 1.0 / self.sample_rate_hz

    def controller_model(self) -> BenchModel:
        """The controller's model: the ``model`` section, or the nominal plant values
        (inertia, damping, no friction, no delay, no lag) when there is none."""
        if self.model is not None:
            return self.model
        nominal = SideModel(
            inertia_kg_m2=self.inertia.total_kg_m2,
            viscous_damping_nm_s_rad=self.damping_nm_s_rad,
        )
        return BenchModel(left=nominal, right=nominal, source="nominal plant values")

    @property
    def kp_nm_s_rad(self) -> float:
        g = self.gains
        return (
            g.kp_nm_s_rad
            if g.kp_nm_s_rad is not None
            else (self.inertia.total_kg_m2 * g.bandwidth_rad_s)
        )

    @property
    def ki_nm_rad(self) -> float:
        g = self.gains
        return (
            g.ki_nm_rad
            if g.ki_nm_rad is not None
            else (g.integral_ratio * self.kp_nm_s_rad * g.bandwidth_rad_s)
        )
