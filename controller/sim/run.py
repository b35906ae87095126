"""Run the bench over a cycle in batch, in chunks, streaming rows to an optional sink.

Memory stays bounded for any run length: the loop works on chunks of ``chunk_samples`` rows;
only the few signals the analysis needs are kept for the whole run (:class:`SimRun`), and the
energy per side is accumulated as the chunks go by.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from controller.analysis.load import LoadModel
from controller.control.records import Record
from controller.control.setup import controller_params, initial_controller_state
from controller.data.bench import BenchConfig
from controller.data.cycle import Cycle
from controller.data.errors import InputError
from controller.data.profile import VehicleProfile
from controller.physics.plant import COULOMB_SPEED_RAD_S, PlantSide, discretise
from controller.physics.sensors import torque_noise_nm
from controller.sim import loop as L  # noqa: N812 (short prefix for the loop constants)

FloatArray = npt.NDArray[np.float64]

SIM_COLUMNS = (
    "t_s",
    "slope_deg",
    "v_target_kmh",
    "omega_ref_rad_s",
    "omega_act_l_rad_s",
    "omega_act_r_rad_s",
    "omega_meas_l_rad_s",
    "omega_meas_r_rad_s",
    "T_d_l_Nm",
    "T_d_r_Nm",
    "T_d_meas_l_Nm",
    "T_d_meas_r_Nm",
    "T_D_cmd_l_Nm",
    "T_D_cmd_r_Nm",
    "T_D_l_Nm",
    "T_D_r_Nm",
    "T_ref_total_Nm",
    "T_act_total_Nm",
    "mu_pct",
)
"""Columns of a simulation row (``ddtv simulate --out``): 500 Hz, SI units in the names.

``T_d``: drive torque per side (true), ``T_d_meas``: torque-sensor reading, ``T_D_cmd``:
dynamometer command, ``T_D``: dynamometer torque (positive braking). ``T_ref_total``
and ``T_act_total``: eqs. (24)-(25) from the sensor readings; ``mu_pct``: eq. (26), empty
(NaN) where |T_ref| is below the exclusion threshold."""

COL = {name: i for i, name in enumerate(SIM_COLUMNS)}
DEFAULT_CHUNK = 10_000
MU_EXCLUSION_NM = 1000.0


@dataclass
class SimRun:
    """What a batch run keeps for its analysis (whole run, 500 Hz) and how it ended."""

    profile: VehicleProfile
    bench: BenchConfig
    cycle: Cycle
    law: str
    load: LoadModel
    status: str  # "completed" or "unstable"
    n_samples: int
    t_s: FloatArray
    slope_rad: FloatArray
    omega_ref_rad_s: FloatArray
    omega_act_rad_s: FloatArray  # (n, 2)
    omega_meas_mean_rad_s: FloatArray
    torque_act_total_nm: FloatArray
    torque_ref_total_nm: FloatArray
    energy_kwh: dict[str, float] = field(default_factory=dict)
    unstable_at_s: float | None = None

    @property
    def sample_time_s(self) -> float:
        return 1.0 / self.bench.sample_rate_hz


def initial_speed_rad_s(profile: VehicleProfile, cycle: Cycle, override_kmh: float | None) -> float:
    """Start speed: the override, else the first target speed, else rest (replay)."""
    if override_kmh is not None:
        v = override_kmh
    elif cycle.v_target_kmh is not None:
        v = float(cycle.v_target_kmh[0])
    else:
        v = 0.0
    return v / 3.6 / profile.drive_wheel_radius_m


class BatchSimulator:
    """One run: set up from profile, bench and cycle, then :meth:`chunks` until done."""

    def __init__(
        self,
        profile: VehicleProfile,
        bench: BenchConfig,
        cycle: Cycle,
        law: str = "speed-tracking",
        *,
        initial_speed_kmh: float | None = None,
        paper_literal_eri: bool = False,
        chunk_samples: int = DEFAULT_CHUNK,
        mu_exclusion_nm: float = MU_EXCLUSION_NM,
    ) -> None:
        if abs(cycle.sample_time_s - bench.sample_time_s) > 1e-6:
            raise InputError(cycle.name, "t_s", f"sample rate must be {bench.sample_rate_hz:g} Hz")
        self.profile, self.bench, self.cycle, self.law = profile, bench, cycle, law
        self.chunk_samples = chunk_samples
        self.mu_exclusion_nm = mu_exclusion_nm
        self.cp: Record = controller_params(
            profile, bench, law, paper_literal_eri=paper_literal_eri
        )
        self.load = LoadModel.from_profile(profile, paper_literal=paper_literal_eri)
        self.h = bench.sample_time_s
        self.n = cycle.n_samples
        self.slope_rad = np.radians(cycle.slope_deg)
        self.replay = cycle.drive_torque_nm is not None
        R = profile.drive_wheel_radius_m
        if cycle.v_target_kmh is not None:
            self.target_rad_s = np.ascontiguousarray(cycle.v_target_kmh / 3.6 / R)
            self.replay_nm = np.zeros((1, 2))
        else:
            self.target_rad_s = np.full(self.n, np.nan)
            assert cycle.drive_torque_nm is not None
            self.replay_nm = np.ascontiguousarray(cycle.drive_torque_nm)
        self._setup_plant(initial_speed_rad_s(profile, cycle, initial_speed_kmh))
        self.k = 0
        self.status = L.STATUS_RUNNING

    def _setup_plant(self, omega0: float) -> None:
        b, ni, to = self.bench, self.bench.nonideal, self.bench.test_object
        side = PlantSide(
            inertia_kg_m2=b.inertia.total_kg_m2 * ni.true_inertia_factor,
            damping_nm_s_rad=b.damping_nm_s_rad,
            dyno_time_constant_s=b.dynamometer.time_constant_s,
            motor_time_constant_s=0.0 if self.replay else to.motor_time_constant_s,
            dyno_torque_limit_nm=b.dynamometer.torque_limit_nm,
            coulomb_friction_nm=ni.coulomb_friction_nm,
            viscous_friction_nm_s_rad=ni.viscous_friction_nm_s_rad,
        )
        dp = discretise(side, self.h, b.substeps)
        self.phi = np.ascontiguousarray(np.stack([dp.phi, dp.phi]))
        self.gamma = np.ascontiguousarray(np.stack([dp.gamma, dp.gamma]))
        self.plant_scalars = np.array([[dp.coulomb_friction_nm, dp.dyno_torque_limit_nm]] * 2)
        self.plant_flags = np.array([[dp.instant_dyno, dp.instant_motor]] * 2)
        self.substeps = dp.substeps
        # steady start: drive torque balances the road load (target) or is the replayed one
        if self.replay:
            td0 = (float(self.replay_nm[0, 0]), float(self.replay_nm[0, 1]))
        else:
            road = float(self.load.road_load_nm(np.array([omega0]), self.slope_rad[:1])[0])
            td0 = (0.5 * road, 0.5 * road)
        friction0 = (b.damping_nm_s_rad + ni.viscous_friction_nm_s_rad) * omega0 + (
            ni.coulomb_friction_nm * math.tanh(omega0 / COULOMB_SPEED_RAD_S)
        )
        tD0 = (td0[0] - friction0, td0[1] - friction0)
        road0 = float(self.load.road_load_nm(np.array([omega0]), self.slope_rad[:1])[0])
        alpha0 = (td0[0] + td0[1] - road0) / self.load.j_total_kg_m2
        self.x = np.array([[0.0, omega0, tD0[s], td0[s]] for s in (0, 1)])
        self.cs: Record = initial_controller_state(self.cp, omega0, td0, tD0, alpha0)
        d = b.delays
        self.meas_ring = np.array([[td0[0], td0[1], omega0, omega0]] * (d.measurement_samples + 1))
        self.cmd_ring = np.array([list(tD0)] * (d.command_samples + 1))
        self.loop = np.zeros(L.N_LOOP)
        self.loop[L.L_PREV_CMD : L.L_PREV_CMD + 2] = tD0
        self.loop[L.L_DRIVER_INT : L.L_DRIVER_INT + 2] = td0
        self.driver = np.array(
            [
                to.driver_kp_nm_s_rad,
                to.driver_ki_nm_rad,
                to.motor_torque_limit_nm,
                to.motor_power_limit_w,
                self.profile.wheel_reducer_ratio,
            ]
        )
        dv = b.divergence
        self.divergence = np.array(
            [dv.speed_error_rad_s, dv.command_activity_ratio * b.dynamometer.torque_limit_nm, 0.2]
        )

    def _raw_chunk(self) -> FloatArray:
        """Simulate the next chunk; raw loop columns (see ``loop``)."""
        k0 = self.k
        k1 = min(self.n, k0 + self.chunk_samples)
        out = np.empty((k1 - k0, L.N_RAW))
        noise = torque_noise_nm(self.bench.seed, k1 - k0, self.bench.nonideal.torque_noise_nm, k0)
        done, status = L.run_samples(
            k0,
            k1,
            self.cycle.t_s,
            self.slope_rad,
            self.target_rad_s,
            self.replay_nm,
            self.replay,
            noise,
            self.cs,
            self.cp,
            self.x,
            self.phi,
            self.gamma,
            self.plant_scalars,
            self.plant_flags,
            self.substeps,
            self.meas_ring,
            self.cmd_ring,
            self.loop,
            self.driver,
            self.bench.nonideal.encoder_pulses_per_rev,
            self.divergence,
            out,
        )
        self.k = k0 + done
        if status == L.STATUS_UNSTABLE:
            self.status = L.STATUS_UNSTABLE
        elif self.k >= self.n:
            self.status = L.STATUS_DONE
        return out[:done]

    def chunks(self) -> Iterator[FloatArray]:
        """Rows of ``SIM_COLUMNS`` until the cycle ends or the run goes unstable.

        Each row's T_ref needs the next sample's speed, so a chunk's last row is held back
        and emitted with the next chunk."""
        pending: FloatArray | None = None
        while self.status == L.STATUS_RUNNING:
            rows = self._full_rows(self._raw_chunk())
            if pending is not None:
                rows = np.vstack([pending, rows])
            last = rows[-1]
            next_omega = 0.5 * float(
                last[COL["omega_meas_l_rad_s"]] + last[COL["omega_meas_r_rad_s"]]
            )
            self._fill_load(rows[:-1], next_omega=next_omega)
            if rows.shape[0] > 1:
                yield rows[:-1]
            pending = rows[-1:]
        if pending is not None:
            self._fill_load(pending, next_omega=None, prev=self._last_omega)
            yield pending

    _last_omega: float | None = None

    def _full_rows(self, raw: FloatArray) -> FloatArray:
        rows = np.full((raw.shape[0], len(SIM_COLUMNS)), np.nan)
        rows[:, : L.N_RAW] = raw
        k0 = self.k - raw.shape[0]
        if self.cycle.v_target_kmh is not None:
            rows[:, COL["v_target_kmh"]] = self.cycle.v_target_kmh[k0 : self.k]
        else:
            rows[:, COL["v_target_kmh"]] = np.nan
        rows[:, COL["T_act_total_Nm"]] = (
            rows[:, COL["T_d_meas_l_Nm"]] + rows[:, COL["T_d_meas_r_Nm"]]
        )
        return rows

    def _fill_load(
        self, rows: FloatArray, next_omega: float | None, prev: float | None = None
    ) -> None:
        if rows.shape[0] == 0:
            return
        omega = 0.5 * (rows[:, COL["omega_meas_l_rad_s"]] + rows[:, COL["omega_meas_r_rad_s"]])
        slope = np.radians(rows[:, COL["slope_deg"]])
        if next_omega is None and prev is not None and rows.shape[0] == 1:
            road = self.load.road_load_nm(omega, slope)
            tref = road + self.load.j_total_kg_m2 * (omega - prev) / self.h
        else:
            tref = self.load.reference_load_nm(omega, slope, self.h, next_omega)
        rows[:, COL["T_ref_total_Nm"]] = tref
        tact = rows[:, COL["T_act_total_Nm"]]
        with np.errstate(divide="ignore", invalid="ignore"):
            mu = np.where(
                np.abs(tref) >= self.mu_exclusion_nm, (tref - tact) / tref * 100.0, np.nan
            )
        rows[:, COL["mu_pct"]] = mu
        self._last_omega = float(omega[-1])


def simulate(
    profile: VehicleProfile,
    bench: BenchConfig,
    cycle: Cycle,
    law: str = "speed-tracking",
    *,
    initial_speed_kmh: float | None = None,
    paper_literal_eri: bool = False,
    sink: Callable[[FloatArray], None] | None = None,
    chunk_samples: int = DEFAULT_CHUNK,
) -> SimRun:
    """Run ``cycle`` on the bench; every chunk of ``SIM_COLUMNS`` rows goes to ``sink``."""
    sim = BatchSimulator(
        profile,
        bench,
        cycle,
        law,
        initial_speed_kmh=initial_speed_kmh,
        paper_literal_eri=paper_literal_eri,
        chunk_samples=chunk_samples,
    )
    n = cycle.n_samples
    keep = {
        name: np.empty(n)
        for name in ("omega_ref", "omega_l", "omega_r", "omega_meas", "t_act", "t_ref")
    }
    energy = {"drive_l_kwh": 0.0, "drive_r_kwh": 0.0, "regen_l_kwh": 0.0, "regen_r_kwh": 0.0}
    k = 0
    h = sim.h
    for rows in sim.chunks():
        m = rows.shape[0]
        keep["omega_ref"][k : k + m] = rows[:, COL["omega_ref_rad_s"]]
        keep["omega_l"][k : k + m] = rows[:, COL["omega_act_l_rad_s"]]
        keep["omega_r"][k : k + m] = rows[:, COL["omega_act_r_rad_s"]]
        keep["omega_meas"][k : k + m] = 0.5 * (
            rows[:, COL["omega_meas_l_rad_s"]] + rows[:, COL["omega_meas_r_rad_s"]]
        )
        keep["t_act"][k : k + m] = rows[:, COL["T_act_total_Nm"]]
        keep["t_ref"][k : k + m] = rows[:, COL["T_ref_total_Nm"]]
        for side in ("l", "r"):
            power_w = rows[:, COL[f"T_d_{side}_Nm"]] * rows[:, COL[f"omega_act_{side}_rad_s"]]
            energy[f"drive_{side}_kwh"] += float(np.clip(power_w, 0, None).sum()) * h / 3.6e6
            energy[f"regen_{side}_kwh"] += float(np.clip(-power_w, 0, None).sum()) * h / 3.6e6
        if sink is not None:
            sink(rows)
        k += m
    unstable = sim.status == L.STATUS_UNSTABLE
    return SimRun(
        profile=profile,
        bench=bench,
        cycle=cycle,
        law=law,
        load=sim.load,
        status="unstable" if unstable else "completed",
        n_samples=k,
        t_s=cycle.t_s[:k],
        slope_rad=sim.slope_rad[:k],
        omega_ref_rad_s=keep["omega_ref"][:k],
        omega_act_rad_s=np.column_stack([keep["omega_l"][:k], keep["omega_r"][:k]]),
        omega_meas_mean_rad_s=keep["omega_meas"][:k],
        torque_act_total_nm=keep["t_act"][:k],
        torque_ref_total_nm=keep["t_ref"][:k],
        energy_kwh=energy,
        unstable_at_s=float(cycle.t_s[k - 1]) if unstable and k > 0 else None,
    )
