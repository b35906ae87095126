"""The verification checks a lab runs before it trusts a test (40 CFR 1066 subpart C;
docs/physics.md §17.4), each measured from the runs a :class:`~controller.procedures.runs.
CheckRuns` gives.

Adapted to a sprocket bench, per side: roll speed -> R omega, roll force -> T / R. Each check
gives a :class:`Check`; the worse side is the one reported. On a bench the runs that start at
speed begin with a spin-up and the speed check's independent reference is the speed the drives
report (``omega_drive``: their own encoders); in the batch simulation, the true shaft speed.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.integrate import quad

from controller.data.bench import BenchConfig
from controller.data.cycle import Cycle, validate_cycle
from controller.data.profile import VehicleProfile
from controller.data.rundata import COL
from controller.physics.constants import GRAVITY_M_S2, SIGN_SPEED_M_S
from controller.physics.eri import eri_breakdown
from controller.physics.road_load import road_load_force_n, road_terms
from controller.procedures.experiments import PARASITIC, RESPONSE
from controller.procedures.runs import CheckNotMeasuredError, CheckRuns

FloatArray = npt.NDArray[np.float64]

ROLL_FORCE_TOLERANCE_N = 9.0
"""1066.255 / 1066.270: 9 N at the roll (here at the sprocket: T / R)."""
RESPONSE_LIMIT_S = 0.100
"""1066.245: settle within +-10 % of the final value in under 100 ms."""
SPEED_TOLERANCE_M_S = 0.02
"""1066.235: speed within 0.02 m/s of the independent reference."""


@dataclass(frozen=True)
class Check:
    name: str
    measured: float
    expected: float
    tolerance: float
    unit: str
    passed: bool
    detail: str

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _replay(name: str, seconds: float, torque_nm: float, rate_hz: float) -> Cycle:
    n = round(seconds * rate_hz) + 1
    return validate_cycle(
        name,
        {
            "t_s": np.arange(n, dtype=np.float64) / rate_hz,
            "slope_deg": np.zeros(n),
            "T_d_l_Nm": np.full(n, torque_nm),
            "T_d_r_Nm": np.full(n, torque_nm),
        },
        rate_hz,
    )


def _target(name: str, t_s: FloatArray, v_kmh: FloatArray, rate_hz: float) -> Cycle:
    return validate_cycle(
        name, {"t_s": t_s, "slope_deg": np.zeros(t_s.shape[0]), "v_target_kmh": v_kmh}, rate_hz
    )


class Verifier:
    """The checks of one bench emulating one profile (with the control law ``runs`` runs
    it with); their runs go to ``runs``."""

    def __init__(self, profile: VehicleProfile, bench: BenchConfig, runs: CheckRuns) -> None:
        self.profile, self.bench, self.runs = profile, bench, runs
        self.rate = bench.sample_rate_hz
        self.h = bench.sample_time_s
        self.r = profile.drive_wheel_radius_m
        self.j_side = eri_breakdown(profile).total / 2.0  # what each side must emulate

    def _rows(self, cycle: Cycle, initial_speed_kmh: float | None) -> FloatArray:
        rows = self.runs.cycle(cycle.name, cycle, initial_speed_kmh)
        if rows.shape[0] < cycle.n_samples:
            raise CheckNotMeasuredError(
                f"the run gave {rows.shape[0]} of the cycle's {cycle.n_samples} samples"
            )
        return rows

    def _flat_road_force_n(self, speed_m_s: Any) -> Any:
        """F_R (N) of the profile on the flat at ``speed_m_s`` (a number or an array)."""
        road = road_terms(self.profile)
        return road_load_force_n(
            speed_m_s,
            0.0,
            self.profile.mass_kg,
            road.rolling_resistance,
            road.drag_area_m2,
            road.air_density_kg_m3,
            GRAVITY_M_S2,
            SIGN_SPEED_M_S,
            road.linear_n_s_m,
        )

    def _side_road_load_nm(self, omega_rad_s: FloatArray) -> FloatArray:
        return np.asarray(self._flat_road_force_n(self.r * omega_rad_s) * self.r / 2.0)

    # --- checks ------------------------------------------------------------------------

    def speed(self) -> Check:
        """1066.235: steady speeds across the range, the speed sensor against an independent
        reference (the simulation's true shaft speed; on a bench the drives' encoders)."""
        worst, detail = 0.0, []
        for v_kmh in (10.0, 30.0, 50.0):
            t = np.arange(round(4.0 * self.rate) + 1) / self.rate
            rows = self._rows(_target("speed", t, np.full(t.shape[0], v_kmh), self.rate), v_kmh)
            tail = rows[rows[:, COL["t_s"]] >= 2.0]
            for side in "lr":
                err = self.r * (
                    tail[:, COL[f"omega_meas_{side}_rad_s"]]
                    - tail[:, COL[f"omega_act_{side}_rad_s"]]
                )
                if not np.isfinite(err).all():
                    raise CheckNotMeasuredError(
                        "no independent speed reference (the run has no drive speeds)"
                    )
                worst = max(worst, float(np.max(np.abs(err))))
            detail.append(f"{v_kmh:g} km/h")
        return Check(
            "speed accuracy",
            worst,
            0.0,
            SPEED_TOLERANCE_M_S,
            "m/s",
            worst <= SPEED_TOLERANCE_M_S,
            f"max |R (omega_meas - omega_ref)| at {', '.join(detail)}, both sides;"
            f" omega_ref {self.runs.speed_reference}",
        )

    def response(self) -> Check:
        """1066.245: a step in the dynamometer's torque command; the time until its torque
        stays within +-10 % of the final value."""
        (lead_s, _), (_, step_nm) = RESPONSE.schedule
        rec = self.runs.experiment(RESPONSE)
        k0 = round(lead_s * self.rate)
        worst = 0.0
        for side in (0, 1):
            torque = rec.reported_nm[k0:, side]
            outside = np.flatnonzero(np.abs(torque - step_nm) > 0.1 * abs(step_nm))
            settle = (int(outside[-1]) + 1) * self.h if outside.size else 0.0
            worst = max(worst, settle)
        return Check(
            "response time to a load-torque step",
            worst,
            0.0,
            RESPONSE_LIMIT_S,
            "s",
            worst < RESPONSE_LIMIT_S,
            f"command step 0 -> {step_nm:g} N m; time until the reported torque stays within"
            " +-10 % of it",
        )

    def inertia(self) -> Check:
        """1066.250: constant drive torques (accelerating and braking at three rates each),
        the emulated inertia per side I = int (T_d - T_R / 2) dt / (omega(t2) - omega(t1))
        between 0.5 s and 2.5 s, against J_total / 2 of the profile."""
        errors = []
        for torque in (3000.0, 6000.0, 9000.0, -3000.0, -6000.0, -9000.0):
            start_kmh = 10.0 if torque > 0 else 45.0
            rows = self._rows(_replay("inertia", 3.0, torque, self.rate), start_kmh)
            t = rows[:, COL["t_s"]]
            window = (t >= 0.5) & (t <= 2.5)
            for side in "lr":
                w = rows[window, COL[f"omega_meas_{side}_rad_s"]]
                net = rows[window, COL[f"T_d_meas_{side}_Nm"]] - self._side_road_load_nm(w)
                impulse = float(np.sum(net[:-1] * np.diff(t[window])))  # the rows' true dt
                errors.append(impulse / float(w[-1] - w[0]) / self.j_side - 1.0)
        e = np.array(errors) * 100.0
        worst, mean = float(np.max(np.abs(e))), float(np.mean(e))
        return Check(
            "emulated base inertia",
            worst,
            0.0,
            1.0,
            "%",
            worst <= 1.0 and abs(mean) <= 0.2,
            f"I = F dt / dv per side at 6 rates against J_total / 2 = {self.j_side:.2f} kg m^2;"
            f" each within 1.0 %, mean within 0.2 % (mean {mean:+.3f} %)",
        )

    def parasitic(self) -> Check:
        """1066.255: the bench's own loss curve from a coastdown with the dynamometer torque
        off, -J dw/dt with the controller's inertia, against the loss the controller assumes
        (B omega + T_c of its model); a point off by more than 9 N at the sprocket fails, and
        a negative loss."""
        rec = self.runs.experiment(PARASITIC)
        model = self.bench.controller_model()
        k0 = round((PARASITIC.schedule[0][0] + 0.5) * self.rate)  # 0.5 s into the coast
        half = round(0.25 * self.rate)
        worst, negative = 0.0, False
        for side in (0, 1):
            m = model.side(side)
            w = rec.speed_rad_s[k0:, side]
            for speed in (30.0, 20.0, 10.0, 5.0):
                k = int(np.argmin(np.abs(w - speed)))
                if not half <= k < w.shape[0] - half or abs(w[k] - speed) > 1.0:
                    continue
                slope = float(
                    np.polyfit(np.arange(-half, half + 1) * self.h, w[k - half : k + half + 1], 1)[
                        0
                    ]
                )
                loss = -m.inertia_kg_m2 * slope
                expected = m.viscous_damping_nm_s_rad * w[k] + m.coulomb_friction_nm
                negative |= loss < 0
                worst = max(worst, abs(loss - expected) / self.r)
        return Check(
            "parasitic loss",
            worst,
            0.0,
            ROLL_FORCE_TOLERANCE_N,
            "N",
            worst <= ROLL_FORCE_TOLERANCE_N and not negative,
            "coastdown of the bench itself at 30, 20, 10, 5 rad/s, both sides: the loss against"
            " the controller's model (B omega + T_c), as a force at the sprocket T / R",
        )

    def acceleration(self) -> Check:
        """1066.265: the vehicle accelerates and decelerates at fixed rates (the driver follows
        speed ramps of 0.5 and 1.0 m/s^2); over the middle of each ramp the bench shaft's
        acceleration against the emulated vehicle's (its reference model, eqs. 19-20, driven
        by the measured drive torques): rate-programmed and force-programmed at once."""
        worst = 0.0
        for rate in (0.5, 1.0):
            ramp = 30.0 / 3.6 / rate  # 0 -> 30 km/h
            t = np.arange(round((2 * ramp + 8.0) * self.rate) + 1) / self.rate
            v = 3.6 * np.clip(rate * (t - 2.0), 0.0, 30.0 / 3.6)
            down = t > ramp + 6.0
            v[down] = np.clip(30.0 - 3.6 * rate * (t[down] - ramp - 6.0), 0.0, None)
            rows = self._rows(_target("acceleration", t, v, self.rate), 0.0)
            tt = rows[:, COL["t_s"]]
            for start in (2.0, ramp + 6.0):
                sel = (tt >= start + 0.3 * ramp) & (tt <= start + 0.8 * ramp)
                for side in "lr":
                    bench = np.polyfit(tt[sel], rows[sel, COL[f"omega_meas_{side}_rad_s"]], 1)[0]
                    emulated = np.polyfit(tt[sel], rows[sel, COL[f"omega_ref_{side}_rad_s"]], 1)[0]
                    worst = max(worst, abs(float(bench / emulated) - 1.0) * 100.0)
        return Check(
            "acceleration",
            worst,
            0.0,
            1.0,
            "%",
            worst <= 1.0,
            "speed ramps of 0.5 and 1.0 m/s^2 to 30 km/h and back; the bench's acceleration"
            " against the emulated vehicle's over 30-80 % of each ramp, both sides",
        )

    def _coastdown_intervals(
        self, start_kmh: float, edges_kmh: tuple[float, ...]
    ) -> tuple[float, list[str]]:
        m_e = 2.0 * self.j_side / (self.r * self.r)
        seconds = 5.0 + self._analytic_s(start_kmh, edges_kmh[-1], m_e)
        rows = self._rows(_replay("coastdown", seconds, 0.0, self.rate), start_kmh)
        t = rows[:, COL["t_s"]]
        v = self.r * 0.5 * (rows[:, COL["omega_meas_l_rad_s"]] + rows[:, COL["omega_meas_r_rad_s"]])
        worst, detail = 0.0, []
        for hi, lo in itertools.pairwise(edges_kmh):
            t_hi, t_lo = _crossing(t, v, hi / 3.6), _crossing(t, v, lo / 3.6)
            measured = t_lo - t_hi
            expected = self._analytic_s(hi, lo, m_e)
            force = m_e * (hi - lo) / 3.6 / expected
            tol = max(1.0, 100.0 * ROLL_FORCE_TOLERANCE_N / force)
            err = abs(measured / expected - 1.0) * 100.0
            worst = max(worst, err / tol)
            detail.append(f"{hi:g}-{lo:g} km/h {measured:.3f} s (analytic {expected:.3f} s)")
        return worst, detail

    def _analytic_s(self, hi_kmh: float, lo_kmh: float, m_e: float) -> float:
        """The profile's coastdown time from hi to lo: int m_e dv / F_R(v) (flat road)."""

        def inverse_force(v: float) -> float:
            return m_e / float(self._flat_road_force_n(v))

        value, _ = quad(inverse_force, lo_kmh / 3.6, hi_kmh / 3.6, limit=200)
        return float(value)

    def coastdown(self) -> Check:
        """1066.270: the emulated vehicle coasts (drive torque 0) from 55 km/h; each 10 km/h
        interval's time against the profile's analytic coastdown time, within
        max(1.0 %, 9 N / F)."""
        worst, detail = self._coastdown_intervals(55.0, (50.0, 40.0, 30.0, 20.0, 10.0))
        return Check(
            "emulated-vehicle coastdown",
            worst,
            0.0,
            1.0,
            "x tolerance",
            worst <= 1.0,
            "; ".join(detail) + "; measured as the worst error over its tolerance",
        )

    def daily(self) -> Check:
        """1066.275: one short coastdown (30 to 20 km/h) with the profile's road load."""
        worst, detail = self._coastdown_intervals(35.0, (30.0, 20.0))
        return Check(
            "daily check (coastdown 30-20 km/h)",
            worst,
            0.0,
            1.0,
            "x tolerance",
            worst <= 1.0,
            "; ".join(detail),
        )


def _crossing(t: FloatArray, v: FloatArray, level: float) -> float:
    """The first time the falling ``v`` reaches ``level`` (linear interpolation)."""
    below = np.flatnonzero(v <= level)
    if below.size == 0 or below[0] == 0:
        return math.nan
    k = int(below[0])
    return float(t[k - 1] + (v[k - 1] - level) / (v[k - 1] - v[k]) * (t[k] - t[k - 1]))
