"""Reference and actual load torque, eqs. (24)-(25), docs/physics.md §9.1-§9.2.

    T_ref = T_R(omega_t, theta) + J_total d(omega_t)/dt        eq. (24), at the bench speed
    T_act = T_d^l + T_d^r                                       eq. (25), torque sensors

Eq. (24) printed with the reference-model speed omega_r is identically T_act (eq. 19 makes
them equal), so mu would be zero by construction; with the actual bench speed omega_t it
measures how well the bench emulates the road. The derivative is the forward difference
(omega[k+1] - omega[k]) / dt, the same discretisation as the reference model's forward-Euler
update: fed with omega_r, T_ref equals T_act to rounding (a documented, tested property).
The last sample uses the backward difference.

Per side (docs/physics.md §16.6), with each side's own speed-sensor reading:

    T_ref,j = T_L,j(omega_t,l, omega_t,r, theta) + (J d(omega_t)/dt)_j
    T_act,j = T_d,meas^j

in a turning run T_L,j are the side loads of §16.2 and J the 2 x 2 inertia of §16.1; in a
straight run T_L,j = T_R(omega_t,j, theta) / 2 and J = diag(J_total / 2) (eq. 20 per side).

On soft soil (docs/physics.md §18.8) each side is compared with the soil reference model's
load on its shaft, at the side's measured speed and the emulated hull's speed (the row's
``v_vehicle_kmh``) on the row's terrain:

    T_ref,j = R (F(omega_t,j R, v) + F_int(omega_t,j R)) + J_s d(omega_t,j)/dt

and the vehicle's T_ref is the sum of the sides'.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.data.cycle import whole_periods
from controller.data.profile import VehicleProfile
from controller.data.run_terrain import RunTerrains
from controller.physics.constants import GRAVITY_M_S2, SIGN_SPEED_M_S
from controller.physics.eri import eri_breakdown
from controller.physics.road_load import road_load_torque_nm, road_terms
from controller.physics.soil import side_rotating_inertia_kg_m2
from controller.physics.soil_table import soil_side_loads_nm, soil_table
from controller.physics.steering import side_inertia_of, side_load_torques_many_nm

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class TurningLoad:
    """What the per-side eq. (24) of a turning run needs of the steering (docs/physics.md §16)."""

    tread_m: float
    contact_length_m: float
    lateral_resistance_max: float
    j_own_kg_m2: float
    j_cross_kg_m2: float
    high_speed: bool = False
    """Wong's high-speed factor on the turning moment, as the controller has it."""


@dataclass(frozen=True)
class SoilLoad:
    """What the soft-soil T_ref needs: the run's soil rows, each row's run-data code, one
    side's rotating inertia J_s and the tracks' patch."""

    table: FloatArray
    codes: tuple[int, ...]
    j_side_kg_m2: float
    width_m: float
    length_m: float

    def rows_of(self, codes: FloatArray) -> npt.NDArray[np.int64]:
        """Each sample's soil row from its ``terrain`` column (an unknown code: row 0)."""
        out = np.zeros(codes.shape[0], dtype=np.int64)
        for row, code in enumerate(self.codes):
            out[codes == code] = row
        return out


@dataclass(frozen=True)
class LoadModel:
    """What eq. (24) needs of the emulated vehicle."""

    mass_kg: float
    radius_m: float
    rolling_resistance: float
    drag_area_m2: float
    air_density_kg_m3: float
    j_total_kg_m2: float
    gravity_m_s2: float = GRAVITY_M_S2
    sign_speed_m_s: float = SIGN_SPEED_M_S
    turning: TurningLoad | None = None
    linear_n_s_m: float = 0.0
    """A coastdown's B (N s/m; docs/physics.md §2.5), 0 for the physical parameters."""
    """The skid-steering side loads and 2 x 2 inertia of a turning run; None straight."""
    soil: SoilLoad | None = None
    """A run on soft soil: the soil reference model's loads; None on hard ground."""

    @classmethod
    def from_profile(
        cls,
        profile: VehicleProfile,
        *,
        paper_literal: bool = False,
        steer: bool = False,
        terrains: RunTerrains | None = None,
    ) -> LoadModel:
        """``steer``: a turning run (the controller's coupled model, docs/physics.md §16.5);
        the profile must then have its ``steering`` section. ``terrains``: the run's (with a
        soft one, the soil's loads; the profile must then have its ``tracks``)."""
        turning = None
        if steer:
            st, j = profile.steering, side_inertia_of(profile, paper_literal=paper_literal)
            if st is None or j is None:
                raise ValueError(f"profile {profile.name}: a turning run needs a steering section")
            turning = TurningLoad(
                tread_m=st.tread_m,
                contact_length_m=st.track_contact_length_m,
                lateral_resistance_max=st.lateral_resistance_max,
                j_own_kg_m2=j.own_kg_m2,
                j_cross_kg_m2=j.cross_kg_m2,
                high_speed=st.high_speed_correction,
            )
        road = road_terms(profile)
        return cls(
            mass_kg=profile.mass_kg,
            radius_m=profile.drive_wheel_radius_m,
            rolling_resistance=road.rolling_resistance,
            drag_area_m2=road.drag_area_m2,
            air_density_kg_m3=road.air_density_kg_m3,
            linear_n_s_m=road.linear_n_s_m,
            j_total_kg_m2=eri_breakdown(profile, paper_literal=paper_literal).total,
            turning=turning,
            soil=_soil_load(profile, terrains),
        )

    def side_road_load_nm(self, omega_rad_s: FloatArray, slope_rad: FloatArray) -> FloatArray:
        """(n, 2) load torques T_L,l and T_L,r (N m) at the sides' speeds ``omega_rad_s``
        (n, 2): the turning side loads (§16.2), or half of eq. (2) at each side's speed."""
        omega = np.ascontiguousarray(omega_rad_s, dtype=np.float64)
        slope = np.ascontiguousarray(slope_rad, dtype=np.float64)
        t = self.turning
        if t is None:  # one call for both sides: half of eq. (2) at each side's speed
            n = omega.shape[0]
            both = self.road_load_nm(omega.T.reshape(-1), np.concatenate([slope, slope]))
            return np.column_stack([0.5 * both[:n], 0.5 * both[n:]])
        return np.asarray(
            side_load_torques_many_nm(
                np.ascontiguousarray(omega[:, 0]),
                np.ascontiguousarray(omega[:, 1]),
                slope,
                self.mass_kg,
                self.radius_m,
                self.rolling_resistance,
                self.drag_area_m2,
                self.air_density_kg_m3,
                self.gravity_m_s2,
                self.sign_speed_m_s,
                t.tread_m,
                t.contact_length_m,
                t.lateral_resistance_max,
                t.high_speed,
                self.linear_n_s_m,
            )
        )

    def side_inertia_nm(self, alpha_rad_s2: FloatArray) -> FloatArray:
        """J alpha (N m), (n, 2), for side accelerations ``alpha_rad_s2`` (n, 2)."""
        t = self.turning
        if t is None:
            return 0.5 * self.j_total_kg_m2 * alpha_rad_s2
        own, cross = t.j_own_kg_m2, t.j_cross_kg_m2
        return np.column_stack(
            [
                own * alpha_rad_s2[:, 0] + cross * alpha_rad_s2[:, 1],
                cross * alpha_rad_s2[:, 0] + own * alpha_rad_s2[:, 1],
            ]
        )

    def road_load_nm(self, omega_rad_s: FloatArray, slope_rad: FloatArray) -> FloatArray:
        """T_R (N m), eq. (2), of the whole vehicle at drive-wheel speeds ``omega_rad_s``."""
        return road_load_torque_nm(
            np.ascontiguousarray(omega_rad_s, dtype=np.float64),
            np.ascontiguousarray(slope_rad, dtype=np.float64),
            self.mass_kg,
            self.radius_m,
            self.rolling_resistance,
            self.drag_area_m2,
            self.air_density_kg_m3,
            self.gravity_m_s2,
            self.sign_speed_m_s,
            self.linear_n_s_m,
        )

    def reference_load_nm(
        self,
        omega_rad_s: FloatArray,
        slope_rad: FloatArray,
        dt_s: float,
        omega_next_rad_s: float | None = None,
    ) -> FloatArray:
        """T_ref (N m), eq. (24), per sample. ``omega_next_rad_s`` is the speed one sample
        after the last (when streaming in chunks); without it the last sample looks back."""
        omega = np.asarray(omega_rad_s, dtype=np.float64)
        accel = np.empty_like(omega)
        if omega.shape[0] > 1:
            accel[:-1] = np.diff(omega) / dt_s
        if omega_next_rad_s is not None:
            accel[-1] = (omega_next_rad_s - omega[-1]) / dt_s
        elif omega.shape[0] > 1:
            accel[-1] = accel[-2]
        else:
            accel[-1] = 0.0
        return self.road_load_nm(omega, slope_rad) + self.j_total_kg_m2 * accel


def _soil_load(profile: VehicleProfile, terrains: RunTerrains | None) -> SoilLoad | None:
    if terrains is None or not terrains.soft or profile.tracks is None:
        return None
    return SoilLoad(
        table=soil_table(terrains.soils, len(terrains.soils)),
        codes=terrains.codes,
        j_side_kg_m2=side_rotating_inertia_kg_m2(profile),
        width_m=profile.tracks.width_m,
        length_m=profile.tracks.contact_length_m,
    )


SIDE_EXCLUSION_SHARE = 0.5
"""A side's mu exclusion threshold as a share of the whole vehicle's (half)."""


class LoadColumns:
    """Fills the load columns of run-data rows as they stream in: T_ref_total_Nm,
    T_act_total_Nm and mu_pct (eqs. 24-26), and per side T_ref_l/r_Nm, T_act_l/r_Nm and
    mu_l/r_pct (the module docstring; a side's exclusion is half the vehicle's).

    T_ref at sample k needs the speed at k + 1, so each pushed block's last row is held back
    and completed by the next block; :meth:`finish` completes the last row with the backward
    difference. The vehicle's speed is the mean of the two speed-sensor columns, T_act the
    sum of the two torque-sensor columns (``controller.data.rundata``).
    """

    def __init__(
        self,
        load: LoadModel,
        dt_s: float,
        exclusion_nm: float,
        columns: Mapping[str, int] | None = None,
    ) -> None:
        """``columns``: the rows' column indices by name (default ``SIM_COLUMNS``'s; the run
        file's ``FILE_COL`` for its rows)."""
        from controller.data.rundata import COL

        col: Mapping[str, int] = COL if columns is None else columns
        self._col = col
        self.load, self.dt_s, self.exclusion_nm = load, dt_s, exclusion_nm
        self.side_exclusion_nm = SIDE_EXCLUSION_SHARE * exclusion_nm
        self._speeds = [col["omega_meas_l_rad_s"], col["omega_meas_r_rad_s"]]
        self._pending: FloatArray | None = None
        self._last: FloatArray | None = None  # the sides' speeds of the last completed row
        self._last_t: float | None = None  # and its t_s (s)

    def push(self, rows: FloatArray) -> FloatArray:
        """Complete rows (all but the newest one), in order."""
        if rows.shape[0] == 0:
            return rows
        if self._pending is not None:
            rows = np.vstack([self._pending, rows])
        next_sides = rows[-1, self._speeds].astype(np.float64)
        done = rows[:-1]
        self._fill(done, float(rows[-1, self._col["t_s"]]), next_sides)
        self._pending = rows[-1:].copy()
        return done

    def finish(self) -> FloatArray:
        """The held-back last row, completed with the backward difference."""
        if self._pending is None:
            return np.zeros((0, len(self._col)))
        row, self._pending = self._pending, None
        self._fill(row, None, None)
        return row

    def _fill(
        self, rows: FloatArray, next_t_s: float | None, next_sides: FloatArray | None
    ) -> None:
        n = rows.shape[0]
        if n == 0:
            return
        c = self._col
        sides = rows[:, self._speeds]
        slope = np.radians(rows[:, c["slope_deg"]])
        last, last_t = self._last, self._last_t
        self._last, self._last_t = sides[-1].copy(), float(rows[-1, c["t_s"]])
        step_s = _steps_s(rows[:, c["t_s"]], next_t_s, last_t, self.dt_s)
        accel = _derivative(sides, next_sides, last, step_s)
        omega = 0.5 * (sides[:, 0] + sides[:, 1])
        # the vehicle's speed differentiated as such: the totals as before, to the bit
        accel_total = _derivative(
            omega[:, None],
            None if next_sides is None else 0.5 * (next_sides[:1] + next_sides[1:]),
            None if last is None else 0.5 * (last[:1] + last[1:]),
            step_s,
        )[:, 0]
        if self.load.soil is not None:
            side_ref = self._soil_side_ref(rows, sides, slope, accel)
            tref = side_ref[:, 0] + side_ref[:, 1]
        else:
            tref = self.load.road_load_nm(omega, slope) + self.load.j_total_kg_m2 * accel_total
            side_ref = self.load.side_road_load_nm(sides, slope) + self.load.side_inertia_nm(accel)
        tact = rows[:, c["T_d_meas_l_Nm"]] + rows[:, c["T_d_meas_r_Nm"]]
        rows[:, c["T_ref_total_Nm"]] = tref
        rows[:, c["T_act_total_Nm"]] = tact
        rows[:, c["mu_pct"]] = _mu(tref, tact, self.exclusion_nm)
        for j, side in enumerate("lr"):
            act = rows[:, c[f"T_d_meas_{side}_Nm"]]
            rows[:, c[f"T_ref_{side}_Nm"]] = side_ref[:, j]
            rows[:, c[f"T_act_{side}_Nm"]] = act
            rows[:, c[f"mu_{side}_pct"]] = _mu(side_ref[:, j], act, self.side_exclusion_nm)

    def _soil_side_ref(
        self, rows: FloatArray, sides: FloatArray, slope: FloatArray, accel: FloatArray
    ) -> FloatArray:
        soil, load = self.load.soil, self.load
        assert soil is not None
        out = np.empty_like(sides)
        soil_side_loads_nm(
            np.ascontiguousarray(sides),
            self._track_ground_m_s(rows),
            np.ascontiguousarray(slope),
            soil.rows_of(rows[:, self._col["terrain"]]),
            soil.table,
            load.mass_kg,
            load.radius_m,
            load.rolling_resistance,
            load.gravity_m_s2,
            load.sign_speed_m_s,
            soil.width_m,
            soil.length_m,
            out,
        )
        return out + soil.j_side_kg_m2 * accel

    def _track_ground_m_s(self, rows: FloatArray) -> FloatArray:
        """Each track's ground speed (n, 2; m/s): the hull's speed, or in a turn (curvature
        not 0) the track's own, v -+ Omega B / 2, from the model's sprocket speed and slip
        (docs/physics.md §18.11: a driving track w = omega R (1 - s), a braking one, which
        skids, w = omega R / (1 - s)); the run data has no yaw rate of its own."""
        c = self._col
        v = rows[:, c["v_vehicle_kmh"]] / 3.6
        out = np.repeat(v[:, None], 2, axis=1)
        turning = np.abs(rows[:, c["curvature_1_m"]]) > 0.0  # NaN: not a turn
        if not np.any(turning):
            return out
        for j, side in enumerate("lr"):
            u = rows[turning, c[f"omega_ref_{side}_rad_s"]] * self.load.radius_m
            slip = np.minimum(rows[turning, c[f"slip_{side}"]], 1.0 - 1e-9)
            braking = rows[turning, c[f"thrust_{side}_N"]] < 0.0
            out[turning, j] = np.where(braking, u / (1.0 - slip), u * (1.0 - slip))
        return out


def _steps_s(
    t_s: FloatArray, next_t_s: float | None, before_t_s: float | None, dt_s: float
) -> FloatArray:
    """Each row's step (s) to the next row (n,), in whole periods of ``dt_s``: more than one
    after deadlines a realtime loop skipped (no rows there, docs/physics.md §9.2). The last
    row's step is to ``next_t_s`` when known, else the step from the row before (from
    ``before_t_s`` for a single row). Exactly ``dt_s`` where the rows are regular."""
    times = t_s if next_t_s is None else np.append(t_s, next_t_s)
    if next_t_s is None and before_t_s is not None and t_s.shape[0] == 1:
        times = np.append(before_t_s, t_s)
    periods = whole_periods(times, dt_s)
    out = np.full(t_s.shape[0], dt_s)
    m = min(periods.shape[0], out.shape[0])
    out[:m] = periods[:m] * dt_s
    if next_t_s is None and t_s.shape[0] > 1:
        out[-1] = out[-2]
    return out


def _derivative(
    speeds: FloatArray, after: FloatArray | None, before: FloatArray | None, step_s: FloatArray
) -> FloatArray:
    """Forward differences of the (n, m) ``speeds`` over each row's step ``step_s`` (n,;
    s) (§9.2); the last row uses the speed ``after`` it when known, else the backward
    difference (from ``before`` for a single row)."""
    n = speeds.shape[0]
    accel = np.empty_like(speeds)
    if n > 1:
        accel[:-1] = np.diff(speeds, axis=0) / step_s[:-1, None]
    if after is not None:
        accel[-1] = (after - speeds[-1]) / step_s[-1]
    elif n == 1 and before is not None:
        accel[-1] = (speeds[-1] - before) / step_s[-1]
    elif n > 1:
        accel[-1] = accel[-2]
    else:
        accel[-1] = 0.0
    return accel


def _mu(t_ref_nm: FloatArray, t_act_nm: FloatArray, exclusion_nm: float) -> FloatArray:
    keep = np.abs(t_ref_nm) >= exclusion_nm
    mu = np.full(t_ref_nm.shape, np.nan)
    mu[keep] = (t_ref_nm[keep] - t_act_nm[keep]) / t_ref_nm[keep] * 100.0
    return mu
