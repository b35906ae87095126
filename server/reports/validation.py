"""Section 6.2 model validation of a stored run: replay its measured torques, compare speeds.

The run's measured drive torques (``T_d_meas_l_Nm``, ``T_d_meas_r_Nm``, the torque sensors)
and its slope drive the bench model (reference model, controller, plant) as the test object;
the simulated bench speeds are compared per side with the run's *measured* ones
(``omega_meas_l_rad_s``, ``omega_meas_r_rad_s``, the speed sensors): RMSE, max |error| and
NRMSE (RMSE over the measured speed's range). A small error says the model, and so every
batch result made with it, describes this bench; the paper's Figs. 14-15.

This is :func:`controller.sim.validation.validate_model`'s computation (the tests
check the results are identical) with the same streaming replay
(:func:`controller.sim.validation.replay`), arranged for a long stored run: the six
input columns are read chunk by chunk, and the replay keeps only the two simulated speeds.
For 1 h (1.8 M samples) this peaked at about 0.45 GB RSS, imports included
(``python -m bench.reports``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from controller.data.bench import BenchConfig
from controller.data.cycle import hold_skipped, validate_cycle
from controller.data.profile import VehicleProfile
from controller.sim.validation import ModelValidation, replay
from controller.vocabulary import ControlLaw, RunStateCode
from server.reports.columns import read_columns
from server.reports.record import ChunkSource

INPUT_COLUMNS = (
    "t_s",
    "slope_deg",
    "T_d_meas_l_Nm",
    "T_d_meas_r_Nm",
    "omega_meas_l_rad_s",
    "omega_meas_r_rad_s",
)


def validate_run(
    profile: VehicleProfile,
    bench: BenchConfig,
    chunks: ChunkSource,
    columns: Sequence[str],
    law: str = ControlLaw.SPEED_TRACKING,
) -> ModelValidation:
    """Replay the run in ``chunks`` (with ``columns``) on the bench model; compare speeds.

    Parameters
    ----------
    profile, bench
        The vehicle profile and bench the run used (the bench's sample rate must be the run's).
    chunks, columns
        The run's rows (a :data:`~server.reports.record.ChunkSource`) and their column names;
        only :data:`INPUT_COLUMNS` are read, and ``run_state`` when there is one: then only
        the cycle's samples while the run was running (1) are replayed (not a spin-up
        before them, nor the stop after them).
    law
        Controller law of the model (``speed-tracking``, ``speed-tracking-paper``, ``imd``).

    Returns
    -------
    ModelValidation
        Per side RMSE / max (rad/s and km/h) and NRMSE; ``t_s`` (s) and the simulated and
        measured speeds (n, 2) in rad/s for the Figs. 14-15 plot. ``as_dict()`` is what the
        run's record keeps as ``validation``.

    Raises
    ------
    ValueError
        A column is missing, the run has fewer than 2 samples, or its data is not a valid
        replay (``InputError``, a ValueError: non-finite values, time steps that are not
        whole sample periods). Periods with no row (skipped deadlines) are held through.
    """
    phased = "run_state" in columns
    curved = "curvature_1_m" in columns
    extra = ("run_state",) * phased + ("curvature_1_m",) * curved
    data = read_columns(chunks, columns, (*INPUT_COLUMNS, *extra))
    if phased:
        # the emulation part only: once the run stops, the bench ramps its dynamometers to
        # the safe state, which the emulation model does not describe
        state = data.pop("run_state")
        spun = np.flatnonzero(state == RunStateCode.SPIN_UP)
        first = int(spun[-1]) + 1 if spun.size else 0  # the spin-up comes first
        other = np.flatnonzero(state[first:] != RunStateCode.RUNNING)
        keep_n = first + int(other[0]) if other.size else state.shape[0]
        data = {name: values[first:keep_n] for name, values in data.items()}
    n = data["t_s"].shape[0]
    if n < 2:
        raise ValueError(
            f"model validation needs at least 2 samples of the run; it has {n}"
            " (the run recorded no data to replay)"
        )
    recorded = np.column_stack([data.pop("omega_meas_l_rad_s"), data.pop("omega_meas_r_rad_s")])
    # a run that turned is replayed on the coupled two-side model (docs/physics.md §16.5)
    turning = bool(curved and np.any(np.nan_to_num(data.pop("curvature_1_m")) != 0.0))
    inputs = {
        "slope_deg": data.pop("slope_deg"),
        "T_d_l_Nm": data.pop("T_d_meas_l_Nm"),
        "T_d_r_Nm": data.pop("T_d_meas_r_Nm"),
    }
    # deadlines the loop skipped left no rows: the replay holds through them
    t_s, inputs, recorded_at = hold_skipped(data.pop("t_s"), inputs, bench.sample_rate_hz)
    cycle = validate_cycle("recorded run", {"t_s": t_s, **inputs}, bench.sample_rate_hz)
    return replay(profile, bench, cycle, recorded, law, turning, recorded_at)
