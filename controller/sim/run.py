"""Run the bench over a cycle in batch, in chunks, streaming rows to an optional sink.

Memory stays bounded for any run length: the loop works on chunks of ``chunk_samples`` rows,
each chunk goes to the sink (a CSV writer, say) and to the streaming analyser, and the rows
are kept for the whole run only when asked (``keep_rows``, the default, 152 bytes a sample).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.analysis.load import LoadColumns, LoadModel
from controller.analysis.summary import AnalysisSettings, RunAnalyser
from controller.control.records import Record
from controller.control.setup import controller_params, controller_start
from controller.data.bench import BenchConfig
from controller.data.course_run import NO_COURSE, CourseRun
from controller.data.cycle import Cycle, check_turns
from controller.data.errors import InputError
from controller.data.profile import VehicleProfile
from controller.data.run_terrain import RunTerrains, single_terrain
from controller.data.rundata import COL as COL
from controller.data.rundata import RUN_COLUMNS, SIM_COLUMNS, VEHICLE_COLUMNS
from controller.data.signals import R_COMMAND, quantise
from controller.data.terrain import Terrain
from controller.physics.sensors import torque_noise_nm
from controller.physics.steering import side_target_speeds_rad_s
from controller.sim import loop as L  # noqa: N812 (short prefix for the loop constants)
from controller.sim.hardware import build_hardware
from controller.vocabulary import MU_EXCLUSION_NM, ControlLaw

FloatArray = npt.NDArray[np.float64]

__all__ = ["COL", "SIM_COLUMNS", "BatchSimulator", "SimRun", "simulate"]

DEFAULT_CHUNK = 10_000


@dataclass
class SimRun:
    """A finished batch run: how it ended, its analysis, and (if kept) its rows."""

    profile: VehicleProfile
    bench: BenchConfig
    cycle: Cycle
    law: str
    load: LoadModel
    status: str  # "completed", "unstable" or "limit" (a course not completed in time)
    n_samples: int
    settings: AnalysisSettings
    analysis: dict[str, Any] | None
    rows: FloatArray | None = None
    unstable_at_s: float | None = None
    detail: str = ""
    """How the run ended, in words (a course's ``limit``: where it stuck)."""
    terrains: RunTerrains | None = None

    @property
    def sample_time_s(self) -> float:
        return 1.0 / self.bench.sample_rate_hz

    @property
    def duration_s(self) -> float:
        return (self.n_samples - 1) * self.sample_time_s if self.n_samples > 1 else 0.0

    def column(self, name: str) -> FloatArray:
        """One column of the kept rows (see ``controller.data.rundata``)."""
        if self.rows is None:
            raise ValueError("this run kept no rows (keep_rows=False)")
        return self.rows[:, COL[name]]

    @property
    def t_s(self) -> FloatArray:
        return self.column("t_s")

    @property
    def slope_rad(self) -> FloatArray:
        return np.radians(self.column("slope_deg"))

    @property
    def omega_ref_rad_s(self) -> FloatArray:
        return self.column("omega_ref_rad_s")

    @property
    def omega_act_rad_s(self) -> FloatArray:
        """(n, 2): left, right."""
        assert self.rows is not None or self.column("t_s") is None
        return self.rows[:, [COL["omega_act_l_rad_s"], COL["omega_act_r_rad_s"]]]  # type: ignore[index]

    @property
    def torque_ref_total_nm(self) -> FloatArray:
        return self.column("T_ref_total_Nm")

    @property
    def torque_act_total_nm(self) -> FloatArray:
        return self.column("T_act_total_Nm")

    @property
    def energy_kwh(self) -> dict[str, float]:
        assert self.analysis is not None
        return dict(self.analysis["energy_kwh"])


def initial_speed_rad_s(profile: VehicleProfile, cycle: Cycle, override_kmh: float | None) -> float:
    """Start speed: the override, else the first target speed, else rest (replay)."""
    if override_kmh is not None:
        v = override_kmh
    elif cycle.v_target_kmh is not None:
        v = float(cycle.v_target_kmh[0])
    else:
        v = 0.0
    return v / 3.6 / profile.drive_wheel_radius_m


def _part(values: FloatArray | None, k0: int, k1: int) -> FloatArray | None:
    return None if values is None else values[k0:k1]


def start_state(
    profile: VehicleProfile, load: LoadModel, cycle: Cycle, override_kmh: float | None
) -> tuple[float, tuple[float, float]]:
    """Where a run starts: shaft speed (rad/s) and drive torque per side (N m).

    Steady at the start speed: the drive torque balances the road load (a target-speed
    cycle, half per side), or is the replayed one (a torque cycle).
    """
    omega0 = initial_speed_rad_s(profile, cycle, override_kmh)
    if cycle.drive_torque_nm is not None:
        return omega0, (float(cycle.drive_torque_nm[0, 0]), float(cycle.drive_torque_nm[0, 1]))
    slope0 = np.radians(cycle.slope_deg[:1])
    road0 = float(load.road_load_nm(np.array([omega0]), slope0)[0])
    return omega0, (0.5 * road0, 0.5 * road0)


class BatchSimulator:
    """One run: set up from profile, bench and cycle, then :meth:`chunks` until done."""

    def __init__(
        self,
        profile: VehicleProfile,
        bench: BenchConfig,
        cycle: Cycle,
        law: str = ControlLaw.SPEED_TRACKING,
        *,
        initial_speed_kmh: float | None = None,
        paper_literal_eri: bool = False,
        chunk_samples: int = DEFAULT_CHUNK,
        mu_exclusion_nm: float = MU_EXCLUSION_NM,
        resolution: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
        steer: bool | None = None,
        terrain: Terrain | None = None,
        course: CourseRun | None = None,
    ) -> None:
        if course is not None:
            cycle = course.cycle
        if abs(cycle.sample_time_s - bench.sample_time_s) > 1e-6:
            raise InputError(cycle.name, "t_s", f"sample rate must be {bench.sample_rate_hz:g} Hz")
        self.profile, self.bench, self.cycle, self.law = profile, bench, cycle, law
        self.chunk_samples = chunk_samples
        self.mu_exclusion_nm = mu_exclusion_nm
        check_turns(cycle, profile.steering.tread_m if profile.steering else None)
        # a turning replay (a recorded turn's drive torques) asks for the coupled model itself
        turning = cycle.turns if steer is None else steer
        if course is not None and course.course.curvature_1_m is not None:
            turning = turning or bool(np.any(course.course.curvature_1_m != 0.0))
        self.course = course
        self.terrains = course.terrains if course is not None else single_terrain(terrain)
        soils = self.terrains.soils if self.terrains.soft else ()
        self.cp: Record = controller_params(
            profile,
            bench,
            law,
            paper_literal_eri=paper_literal_eri,
            steer=turning,
            terrains=soils,
            terrain_codes=self.terrains.codes,
        )
        self.load = LoadModel.from_profile(
            profile, paper_literal=paper_literal_eri, steer=turning, terrains=self.terrains
        )
        self._table = course.table if course is not None else NO_COURSE
        self._tread = profile.steering.tread_m if profile.steering is not None else 0.0
        self.h = bench.sample_time_s
        self.n = cycle.n_samples
        self.replay = cycle.drive_torque_nm is not None
        self.resolution = resolution
        self._setup_plant(*start_state(profile, self.load, cycle, initial_speed_kmh))
        self.k = 0
        self.status = L.STATUS_RUNNING
        self.course_completed = False
        """A course run: the hull reached the course's last ``s_m``."""

    def _setup_plant(self, omega0: float, td0: tuple[float, float]) -> None:
        b = self.bench
        slope0 = np.radians(self.cycle.slope_deg[:1])
        self.hardware = build_hardware(
            self.profile, b, omega0, td0, motor_lag=not self.replay, resolution=self.resolution
        )
        hwd = self.hardware
        tD0 = (
            quantise(float(hwd.x[0, 2]), hwd.resolution[R_COMMAND]),
            quantise(float(hwd.x[1, 2]), hwd.resolution[R_COMMAND]),
        )
        first = hwd.meas_ring[0]
        self.cs: Record = controller_start(
            self.cp,
            (float(first[0]), float(first[1]), float(first[2]), float(first[3])),
            tD0,
            float(slope0[0]),
        )
        self.loop = np.zeros(L.N_LOOP)
        self.loop[L.L_PREV_CMD : L.L_PREV_CMD + 2] = tD0
        dv = b.divergence
        self.divergence = np.array(
            [dv.speed_error_rad_s, dv.command_activity_ratio * b.dynamometer.torque_limit_nm, 0.2]
        )

    def _raw_chunk(self) -> FloatArray:
        """Simulate the next chunk; raw loop columns (see ``loop``)."""
        k0 = self.k
        k1 = min(self.n, k0 + self.chunk_samples)
        c = self.cycle
        slope_rad = np.radians(c.slope_deg[k0:k1])
        if c.v_target_kmh is not None:
            target = side_target_speeds_rad_s(
                self.profile, c.v_target_kmh[k0:k1], _part(c.curvature_1_m, k0, k1)
            )
            replay = np.zeros((1, 2))
        else:
            assert c.drive_torque_nm is not None
            target = np.full((k1 - k0, 2), np.nan)
            replay = np.ascontiguousarray(c.drive_torque_nm[k0:k1])
        out = np.empty((k1 - k0, L.N_RAW))
        noise = torque_noise_nm(self.bench.seed, k1 - k0, self.bench.nonideal.torque_noise_nm, k0)
        hwd = self.hardware
        done, status = L.run_samples(
            k0,
            k1,
            self.h,
            c.t_s,
            slope_rad,
            target,
            replay,
            self.replay,
            noise,
            self.cs,
            self.cp,
            hwd.x,
            hwd.hw,
            hwd.driver,
            hwd.meas_ring,
            hwd.cmd_ring,
            hwd.phi,
            hwd.gamma,
            hwd.plant_scalars,
            hwd.plant_flags,
            hwd.substeps,
            hwd.resolution,
            hwd.encoder_ppr,
            self.loop,
            self.divergence,
            out,
            self._table,
            self._tread,
        )
        self.k = k0 + done
        if status == L.STATUS_UNSTABLE:
            self.status = L.STATUS_UNSTABLE
        elif status == L.STATUS_DONE:
            self.status = L.STATUS_DONE
            self.course_completed = True
        elif self.k >= self.n:
            self.status = L.STATUS_DONE
        return out[:done]

    def raw_rows(self) -> FloatArray:
        """The next chunk of rows before the load columns (``T_ref``, ``T_act``, ``mu``:
        ``analysis.load.LoadColumns`` completes them); empty once the run has ended."""
        if self.status != L.STATUS_RUNNING:
            return np.empty((0, len(SIM_COLUMNS)))
        return self._full_rows(self._raw_chunk())

    @property
    def limit_reached(self) -> bool:
        """A course run whose time limit came before the course's end."""
        return (
            self.course is not None and self.status == L.STATUS_DONE and not self.course_completed
        )

    def limit_detail(self) -> str:
        """Where a course run stuck (its ``limit`` detail)."""
        assert self.course is not None
        return self.course.stuck_detail(float(self.cs.s_hull_m), float(self.cs.v_hull_m_s * 3.6))

    @property
    def running(self) -> bool:
        """Whether the cycle has samples left and the run is stable."""
        return self.status == L.STATUS_RUNNING

    @property
    def unstable(self) -> bool:
        return self.status == L.STATUS_UNSTABLE

    def chunks(self) -> Iterator[FloatArray]:
        """Rows of ``SIM_COLUMNS`` until the cycle ends or the run goes unstable."""
        loads = LoadColumns(self.load, self.h, self.mu_exclusion_nm)
        while self.status == L.STATUS_RUNNING:
            done = loads.push(self._full_rows(self._raw_chunk()))
            if done.shape[0]:
                yield done
        last = loads.finish()
        if last.shape[0]:
            yield last

    def _full_rows(self, raw: FloatArray) -> FloatArray:
        rows = np.empty((raw.shape[0], len(SIM_COLUMNS)))
        rows[:, : L.C_OMEGA_REF_SIDE] = raw[:, : L.C_OMEGA_REF_SIDE]
        rows[:, COL["omega_ref_l_rad_s"]] = raw[:, L.C_OMEGA_REF_SIDE]
        rows[:, COL["omega_ref_r_rad_s"]] = raw[:, L.C_OMEGA_REF_SIDE + 1]
        first = len(RUN_COLUMNS)
        rows[:, first : first + len(VEHICLE_COLUMNS)] = raw[:, L.C_V_HULL : L.C_TERRAIN + 1]
        k0 = self.k - raw.shape[0]
        c = self.cycle
        if self.course is not None:
            rows[:, COL["v_target_kmh"]] = raw[:, L.C_VTARGET]
            rows[:, COL["curvature_1_m"]] = raw[:, L.C_CURVATURE]
        elif c.v_target_kmh is not None:
            rows[:, COL["v_target_kmh"]] = c.v_target_kmh[k0 : self.k]
            rows[:, COL["curvature_1_m"]] = (
                0.0 if c.curvature_1_m is None else c.curvature_1_m[k0 : self.k]
            )
        else:
            rows[:, COL["v_target_kmh"]] = np.nan
            rows[:, COL["curvature_1_m"]] = np.nan
        return rows


def simulate(
    profile: VehicleProfile,
    bench: BenchConfig,
    cycle: Cycle,
    law: str = ControlLaw.SPEED_TRACKING,
    *,
    initial_speed_kmh: float | None = None,
    paper_literal_eri: bool = False,
    sink: Callable[[FloatArray], None] | None = None,
    chunk_samples: int = DEFAULT_CHUNK,
    keep_rows: bool = True,
    settings: AnalysisSettings | None = None,
    resolution: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
    steer: bool | None = None,
    terrain: Terrain | None = None,
    course: CourseRun | None = None,
) -> SimRun:
    """Run ``cycle`` on the bench and analyse it as it goes.

    Every chunk of ``RUN_COLUMNS`` rows goes to ``sink``; with ``keep_rows=False`` nothing
    grows with the run's length (a 1 h run costs the same memory as a 1 min run).
    ``resolution`` models the CAN signals' steps (torque sensor, speed sensor, command,
    demand); zeros (the default) leave the values exact. ``steer`` overrides whether the
    coupled two-side model runs (default: when the cycle turns); a replay of a recorded turn
    sets it. ``terrain``: the ground (None: hard); ``course``: a course by distance instead
    of ``cycle`` (its clock: the course's time limit), which ends ``completed`` at its last
    ``s_m`` or ``limit`` at the limit.
    """
    settings = settings or AnalysisSettings(exclusion_nm=MU_EXCLUSION_NM)
    sim = BatchSimulator(
        profile,
        bench,
        cycle,
        law,
        initial_speed_kmh=initial_speed_kmh,
        paper_literal_eri=paper_literal_eri,
        chunk_samples=chunk_samples,
        mu_exclusion_nm=settings.exclusion_nm,
        resolution=resolution,
        steer=steer,
        terrain=terrain,
        course=course,
    )
    cycle = sim.cycle
    analyser = RunAnalyser(profile, bench, settings, terrains=sim.terrains)
    kept: FloatArray | None = np.empty((cycle.n_samples, len(SIM_COLUMNS))) if keep_rows else None
    k = 0
    last_t = math.nan
    for rows in sim.chunks():
        m = rows.shape[0]
        analyser.add(rows)
        if kept is not None:
            kept[k : k + m] = rows
        if sink is not None:
            sink(rows)
        k += m
        last_t = float(rows[-1, COL["t_s"]])
    unstable = sim.status == L.STATUS_UNSTABLE
    status = "unstable" if unstable else "completed"
    detail = ""
    if sim.course is not None and not unstable:
        status, detail = (
            ("limit", sim.limit_detail()) if sim.limit_reached else ("completed", "course complete")
        )
    return SimRun(
        profile=profile,
        bench=bench,
        cycle=cycle,
        law=law,
        load=sim.load,
        status=status,
        n_samples=k,
        settings=settings,
        analysis=analyser.result(),
        rows=kept[:k] if kept is not None else None,
        unstable_at_s=last_t if unstable else None,
        detail=detail,
        terrains=sim.terrains,
    )
