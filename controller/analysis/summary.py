"""The analysis summary of a run: everything ``ddtv simulate --json`` prints.

:class:`RunAnalyser` takes run-data rows (``controller.data.rundata``) chunk by chunk and
keeps only accumulators, so the summary of a run of any length costs bounded memory and can
be produced while the run goes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from controller import __version__
from controller.analysis.energy import EnergyAccumulator
from controller.analysis.load import SIDE_EXCLUSION_SHARE
from controller.analysis.mu import (
    EXCLUSION_NM,
    FILTER_CUTOFF_HZ,
    MuAccumulator,
    NoiseAccumulator,
    ZeroPhaseLowpass,
    mu_pct,
)
from controller.analysis.steering import SteeringAccumulator
from controller.analysis.terrain import TerrainAccumulator
from controller.analysis.tracking import TrackingAccumulator
from controller.analysis.windows import TABLE3_WINDOWS_S, WindowAccumulator, Windows
from controller.data.bench import BenchConfig
from controller.data.cycle import Cycle
from controller.data.profile import VehicleProfile
from controller.data.run_terrain import RunTerrains
from controller.data.rundata import COL
from controller.physics.eri import eri_breakdown
from controller.physics.road_load import road_terms

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class AnalysisSettings:
    """What the analysis is asked for: Table 3 style windows and the mu exclusion."""

    windows: Windows = TABLE3_WINDOWS_S
    exclusion_nm: float = EXCLUSION_NM
    cutoff_hz: float = FILTER_CUTOFF_HZ

    def __post_init__(self) -> None:
        # one spelling of the windows, so settings compare equal whatever the caller passed
        object.__setattr__(self, "windows", tuple((float(a), float(b)) for a, b in self.windows))


class MuChannel:
    """mu of one pair of load columns (the vehicle's, or a side's), raw and filtered, with
    the noise share; ``sensors`` torque sensors of noise sigma make up T_act. The filtered
    torques come from the caller (:meth:`add_filtered`), which low-passes every channel's
    columns in one go."""

    def __init__(
        self,
        columns: tuple[str, str],
        exclusion_nm: float,
        cutoff_hz: float,
        sigma_nm: float,
        sensors: int,
    ) -> None:
        self.columns = (COL[columns[0]], COL[columns[1]])
        self.exclusion_nm, self.cutoff_hz = exclusion_nm, cutoff_hz
        self._raw = MuAccumulator()
        self._filtered = MuAccumulator()
        self._noise = NoiseAccumulator(sigma_nm, sensors)
        self._pending_raw = np.zeros(0)  # raw mu waiting for its filtered value
        self._pending_ref = np.zeros(0)

    def add(self, rows: FloatArray) -> None:
        t_ref, t_act = rows[:, self.columns[0]], rows[:, self.columns[1]]
        raw = mu_pct(t_ref, t_act, self.exclusion_nm)
        self._raw.add(raw)
        self._pending_raw = np.concatenate([self._pending_raw, raw])
        self._pending_ref = np.concatenate([self._pending_ref, t_ref])

    def add_filtered(self, f_ref: FloatArray, f_act: FloatArray) -> None:
        """The next final samples of the low-passed T_ref and T_act."""
        m = f_ref.shape[0]
        if m == 0:
            return
        filt = mu_pct(f_ref, f_act, self.exclusion_nm)
        self._filtered.add(filt)
        self._noise.add(self._pending_raw[:m], filt, self._pending_ref[:m])
        self._pending_raw = self._pending_raw[m:]
        self._pending_ref = self._pending_ref[m:]

    def result(self) -> dict[str, Any]:
        """The ``mu`` shape of the summary (call once, after the last chunk and the last
        filtered samples)."""
        return {
            "exclusion_nm": self.exclusion_nm,
            "filter": f"{self.cutoff_hz:g} Hz Butterworth low-pass, zero phase",
            "raw": self._raw.result().as_dict(),
            "filtered": self._filtered.result().as_dict(),
            "noise": {"torque_noise_nm": self._noise.sigma, **self._noise.result().as_dict()},
        }


class RunAnalyser:
    """Accumulates the summary statistics of a run from its rows, chunk by chunk."""

    def __init__(
        self,
        profile: VehicleProfile,
        bench: BenchConfig,
        settings: AnalysisSettings | None = None,
        *,
        terrains: RunTerrains | None = None,
    ) -> None:
        self.settings = settings or AnalysisSettings()
        self._terrain = TerrainAccumulator(profile, terrains, bench.sample_time_s)
        fs = bench.sample_rate_hz
        R = profile.drive_wheel_radius_m
        sigma = bench.nonideal.torque_noise_nm
        cut, excl = self.settings.cutoff_hz, self.settings.exclusion_nm
        self._mu = MuChannel(("T_ref_total_Nm", "T_act_total_Nm"), excl, cut, sigma, 2)
        self._mu_sides = [
            MuChannel(
                (f"T_ref_{side}_Nm", f"T_act_{side}_Nm"),
                SIDE_EXCLUSION_SHARE * excl,
                cut,
                sigma,
                1,
            )
            for side in "lr"
        ]
        self._channels = [self._mu, *self._mu_sides]
        self._load_columns = [c for channel in self._channels for c in channel.columns]
        self._lowpass = ZeroPhaseLowpass(fs, cut, width=len(self._load_columns))
        self._sides = [TrackingAccumulator(R, bench.sample_time_s) for _ in range(2)]
        self._windows = WindowAccumulator(
            self.settings.windows, profile.mass_kg, R, road_terms(profile).rolling_resistance
        )
        self._side_windows = [
            WindowAccumulator(
                self.settings.windows,
                profile.mass_kg / 2,
                R,
                road_terms(profile).rolling_resistance,
            )
            for _ in "lr"
        ]
        self._energy = EnergyAccumulator(bench.sample_time_s)
        self._steering = SteeringAccumulator(
            R, None if profile.steering is None else profile.steering.tread_m
        )

    def add(self, rows: FloatArray) -> None:
        if rows.shape[0] == 0:
            return
        t_ref = rows[:, COL["T_ref_total_Nm"]]
        t_act = rows[:, COL["T_act_total_Nm"]]
        for channel in self._channels:
            channel.add(rows)
        self._filtered(self._lowpass.push(rows[:, self._load_columns]))
        # each side against its own reference (in a turn they differ, docs/physics.md §16.5)
        omega_ref = rows[:, [COL["omega_ref_l_rad_s"], COL["omega_ref_r_rad_s"]]]
        omega_act = rows[:, [COL["omega_act_l_rad_s"], COL["omega_act_r_rad_s"]]]
        for side, acc in enumerate(self._sides):
            acc.add(omega_ref[:, side], omega_act[:, side])
        t_s, slope = rows[:, COL["t_s"]], np.radians(rows[:, COL["slope_deg"]])
        self._windows.add(t_s, slope, t_ref, t_act)
        for name, windows in zip("lr", self._side_windows, strict=True):
            windows.add(
                t_s, slope, rows[:, COL[f"T_ref_{name}_Nm"]], rows[:, COL[f"T_act_{name}_Nm"]]
            )
        self._energy.add(rows[:, [COL["T_d_l_Nm"], COL["T_d_r_Nm"]]], omega_act, t_s)
        self._steering.add(rows)
        self._terrain.add(rows)

    def _filtered(self, filtered: FloatArray) -> None:
        for i, channel in enumerate(self._channels):
            channel.add_filtered(filtered[:, 2 * i], filtered[:, 2 * i + 1])

    def result(self) -> dict[str, Any]:
        """The analysis part of the summary (call once, after the last chunk)."""
        self._filtered(self._lowpass.finish())
        mu = self._mu.result()
        mu["per_side"] = {
            name: channel.result()
            for name, channel in zip(("left", "right"), self._mu_sides, strict=True)
        }
        return {
            "mu": mu,
            "tracking": {
                name: acc.result().as_dict()
                for name, acc in zip(("left", "right"), self._sides, strict=True)
            },
            "windows": [row.as_dict() for row in self._windows.result()],
            "windows_per_side": {
                name: [row.as_dict() for row in acc.result()]
                for name, acc in zip(("left", "right"), self._side_windows, strict=True)
            },
            "energy_kwh": self._energy.result(),
            "steering": self._steering.result(),
            **self._terrain.result(),
        }


class FinishedRun(Protocol):
    """What :func:`summarise` reads of a finished run: a ``controller.sim.run.SimRun`` (the
    analysis does not import the simulator: the simulator uses the analysis)."""

    @property
    def profile(self) -> VehicleProfile: ...
    @property
    def bench(self) -> BenchConfig: ...
    @property
    def cycle(self) -> Cycle: ...
    @property
    def law(self) -> str: ...
    @property
    def status(self) -> str: ...
    @property
    def n_samples(self) -> int: ...
    @property
    def unstable_at_s(self) -> float | None: ...
    @property
    def detail(self) -> str: ...
    @property
    def settings(self) -> AnalysisSettings: ...
    @property
    def analysis(self) -> dict[str, Any] | None: ...
    @property
    def rows(self) -> FloatArray | None: ...


def run_header_fields(
    profile: VehicleProfile, bench: BenchConfig, cycle: Cycle, law: str, n_samples: int, status: str
) -> dict[str, Any]:
    """What was run, how it ended, and what reproduces it."""
    return {
        "software_version": __version__,
        "status": status,
        "profile": profile.name,
        "bench": bench.name,
        "cycle": cycle.name,
        "cycle_sha256": cycle.sha256,
        "controller": law,
        "seed": bench.seed,
        "sample_rate_hz": bench.sample_rate_hz,
        "n_samples": n_samples,
        "duration_s": (n_samples - 1) * bench.sample_time_s if n_samples > 1 else 0.0,
        "eri_kg_m2": eri_breakdown(profile).as_dict(),
    }


def run_header(run: FinishedRun) -> dict[str, Any]:
    """What was run, how it ended, and what reproduces it."""
    return {
        **run_header_fields(run.profile, run.bench, run.cycle, run.law, run.n_samples, run.status),
        "unstable_at_s": run.unstable_at_s,
        **({"detail": run.detail} if run.detail else {}),
    }


def summarise(
    run: FinishedRun,
    windows: Windows | None = None,
    exclusion_nm: float = EXCLUSION_NM,
) -> dict[str, Any]:
    """A JSON-ready summary. ``windows`` defaults to Table 3's (those outside the run are
    left out). Other settings than the run's own need the run's rows (``keep_rows``)."""
    settings = AnalysisSettings(
        windows=TABLE3_WINDOWS_S if windows is None else windows, exclusion_nm=exclusion_nm
    )
    if settings == run.settings and run.analysis is not None:
        analysis = run.analysis
    elif run.rows is not None:
        analyser = RunAnalyser(
            run.profile, run.bench, settings, terrains=getattr(run, "terrains", None)
        )
        analyser.add(run.rows)
        analysis = analyser.result()
    else:
        raise ValueError("this run kept no rows: analyse it with its own settings only")
    return {**run_header(run), **analysis}
