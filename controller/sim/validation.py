"""Model validation like Section 6.2: replay recorded drive torques, compare bench speeds.

The recorded drive torques of both sides drive the bench model (reference model, controller,
plant) as the test object; the simulated bench speeds are compared with the recorded ones
per side: RMSE, max |error| and NRMSE (RMSE divided by the recorded speed's range).

:func:`validate_model` takes the recordings as arrays; the server's
``server.reports.validation.validate_run`` reads them from a stored run's chunks. Both
replay with :func:`replay`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.data.bench import BenchConfig
from controller.data.cycle import Cycle, hold_skipped, validate_cycle
from controller.data.profile import VehicleProfile
from controller.data.rundata import COL
from controller.sim.run import simulate
from controller.vocabulary import ControlLaw

FloatArray = npt.NDArray[np.float64]
_SPEED_COLUMNS = [COL["omega_act_l_rad_s"], COL["omega_act_r_rad_s"]]


@dataclass(frozen=True)
class SpeedFit:
    """Simulated vs recorded bench speed of one side."""

    rmse_rad_s: float
    max_abs_rad_s: float
    nrmse: float
    rmse_kmh: float
    max_abs_kmh: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


@dataclass(frozen=True)
class ModelValidation:
    status: str
    left: SpeedFit
    right: SpeedFit
    t_s: FloatArray
    simulated_rad_s: FloatArray  # (n, 2)
    recorded_rad_s: FloatArray  # (n, 2)
    held_samples: int = 0
    """Sample periods the recording has no row for (deadlines the loop skipped): the replay
    holds the last recorded inputs through them and compares only recorded samples."""

    def as_dict(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "left": self.left.as_dict(),
            "right": self.right.as_dict(),
            "held_samples": self.held_samples,
        }


def speed_fit(simulated: FloatArray, recorded: FloatArray, radius_m: float) -> SpeedFit:
    err = simulated - recorded
    rmse = float(np.sqrt(np.mean(err * err)))
    span = float(np.ptp(recorded))
    mx = float(np.max(np.abs(err)))
    kmh = radius_m * 3.6
    return SpeedFit(rmse, mx, rmse / span if span > 0 else float("nan"), rmse * kmh, mx * kmh)


def validate_model(
    profile: VehicleProfile,
    bench: BenchConfig,
    t_s: FloatArray,
    slope_deg: FloatArray,
    drive_torque_nm: FloatArray,
    omega_recorded_rad_s: FloatArray,
    law: str = ControlLaw.SPEED_TRACKING,
    source: str = "recorded data",
    turning: bool = False,
) -> ModelValidation:
    """Replay ``drive_torque_nm`` (n, 2) and compare with ``omega_recorded_rad_s`` (n, 2);
    ``turning``: the recording turned, so the replay runs the coupled two-side model.
    Sample periods without a row are held through (:func:`hold_skipped`)."""
    inputs = {
        "slope_deg": np.ascontiguousarray(slope_deg, dtype=np.float64),
        "T_d_l_Nm": np.ascontiguousarray(drive_torque_nm[:, 0], dtype=np.float64),
        "T_d_r_Nm": np.ascontiguousarray(drive_torque_nm[:, 1], dtype=np.float64),
    }
    t, inputs, recorded_at = hold_skipped(
        np.ascontiguousarray(t_s, dtype=np.float64), inputs, bench.sample_rate_hz
    )
    cycle = validate_cycle(source, {"t_s": t, **inputs}, bench.sample_rate_hz)
    recorded = np.asarray(omega_recorded_rad_s, dtype=np.float64)
    return replay(profile, bench, cycle, recorded, law, turning, recorded_at)


def replay(
    profile: VehicleProfile,
    bench: BenchConfig,
    cycle: Cycle,
    omega_recorded_rad_s: FloatArray,
    law: str = ControlLaw.SPEED_TRACKING,
    turning: bool = False,
    recorded_at: npt.NDArray[np.intp] | None = None,
) -> ModelValidation:
    """The replay itself: ``cycle`` (a replay: its drive torques ``T_d_l_Nm``,
    ``T_d_r_Nm``) on the bench model, its speeds compared with ``omega_recorded_rad_s``
    (n, 2).

    ``recorded_at``: the cycle samples ``omega_recorded_rad_s`` was recorded at, increasing,
    when the cycle holds samples the recording has none for (:func:`hold_skipped`); by
    default every sample is recorded.

    The model starts from the recorded speed of the first sample. It streams: only the two
    simulated speeds are kept, filled in place (not every column of every sample), so a 1 h
    run costs two arrays of its length. An unstable replay stops early: the samples it made
    are compared.
    """
    R = profile.drive_wheel_radius_m
    v0_kmh = float(np.mean(omega_recorded_rad_s[0])) * R * 3.6
    n = cycle.n_samples
    t_sim, speeds = np.empty(n), np.empty((n, 2))
    filled = 0

    def keep(rows: FloatArray) -> None:
        nonlocal filled
        m = rows.shape[0]
        t_sim[filled : filled + m] = rows[:, COL["t_s"]]
        speeds[filled : filled + m] = rows[:, _SPEED_COLUMNS]
        filled += m

    run = simulate(
        profile,
        bench,
        cycle,
        law,
        initial_speed_kmh=v0_kmh,
        sink=keep,
        keep_rows=False,
        steer=turning and profile.steering is not None,
    )
    if recorded_at is None:
        pick: npt.NDArray[np.intp] | slice = slice(0, filled)
        held = 0
    else:
        pick = recorded_at[recorded_at < filled]
        held = n - recorded_at.shape[0]
    sim, t_out = speeds[pick], t_sim[pick]
    rec = omega_recorded_rad_s[: sim.shape[0]]
    return ModelValidation(
        status=run.status,
        left=speed_fit(sim[:, 0], rec[:, 0], R),
        right=speed_fit(sim[:, 1], rec[:, 1], R),
        t_s=t_out,
        simulated_rad_s=sim,
        recorded_rad_s=rec,
        held_samples=held,
    )
