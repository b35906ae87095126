"""The cycle sample by sample as the 500 Hz loop reads it: Python floats, read once before the
first tick (no numpy scalar per tick), the vehicle drive's demand of a sample, the row's
target columns, the start speeds of each side."""

from __future__ import annotations

import math

import numpy as np

from controller.data.cycle import Cycle
from controller.data.profile import VehicleProfile
from controller.data.signals import DEMAND_SPEED, DEMAND_TORQUE, DEMAND_ZERO
from controller.physics.steering import side_target_speeds_rad_s

Pair = tuple[float, float]
Demand = tuple[tuple[int, int], Pair]
"""The vehicle drive's demand: the mode per side (``DEMAND_*``) and the value per side."""

_ZERO_DEMAND: Demand = ((DEMAND_ZERO, DEMAND_ZERO), (0.0, 0.0))


class CycleSchedule:
    """``cycle``'s per-sample values for the loop (``profile``: the side target speeds of a
    turn, docs/physics.md §16)."""

    def __init__(self, profile: VehicleProfile, cycle: Cycle) -> None:
        self.n = cycle.n_samples
        self.slope_rad = [float(v) for v in np.radians(cycle.slope_deg)]
        self.slope_deg = [float(v) for v in cycle.slope_deg]
        self.target_rad_s: list[Pair] | None = None
        """Each side's target speed (rad/s) of a target cycle."""
        self.v_target_kmh: list[float] | None = None
        self.curvature_1_m: list[float] | None = None
        if cycle.v_target_kmh is not None:
            sides = side_target_speeds_rad_s(profile, cycle.v_target_kmh, cycle.curvature_1_m)
            self.target_rad_s = [(float(left), float(right)) for left, right in sides]
            self.v_target_kmh = [float(v) for v in cycle.v_target_kmh]
            self.curvature_1_m = (
                [float(c) for c in cycle.curvature_1_m]
                if cycle.curvature_1_m is not None
                else [0.0] * self.n
            )
        self.replay_nm: list[Pair] | None = (
            [(float(a), float(b)) for a, b in cycle.drive_torque_nm]
            if cycle.drive_torque_nm is not None
            else None
        )
        """Each side's drive torque (N m) of a replay cycle."""

    def index(self, sample: int) -> int:
        """The sample whose values ``sample`` uses: itself, clamped to the cycle."""
        return min(max(sample, 0), self.n - 1)

    def demand(self, sample: int, running: bool) -> Demand:
        """The vehicle drive's demand of ``sample``: the cycle's while running, else zero."""
        if running and 0 <= sample < self.n:
            if self.target_rad_s is not None:
                return (DEMAND_SPEED, DEMAND_SPEED), self.target_rad_s[sample]
            if self.replay_nm is not None:
                return (DEMAND_TORQUE, DEMAND_TORQUE), self.replay_nm[sample]
        return _ZERO_DEMAND

    def row_targets(self, index: int, running: bool) -> Pair:
        """A row's ``v_target_kmh`` and ``curvature_1_m`` at sample ``index``: the cycle's in
        a running row, NaN otherwise (and in a replay)."""
        if not running:
            return math.nan, math.nan
        v_target = self.v_target_kmh[index] if self.v_target_kmh is not None else math.nan
        curvature = self.curvature_1_m[index] if self.curvature_1_m is not None else math.nan
        return v_target, curvature

    def start_speeds(self, omega_rad_s: float) -> Pair:
        """Each side's start speed (rad/s) for a mean of ``omega_rad_s``: in a turn in the
        ratio of the cycle's first target speeds."""
        if self.target_rad_s is None:
            return omega_rad_s, omega_rad_s
        left, right = self.target_rad_s[0]
        mean = 0.5 * (left + right)
        if abs(mean) < 1e-9:  # a pivot turn, or at rest: the cycle's own
            return left, right
        return omega_rad_s * left / mean, omega_rad_s * right / mean
