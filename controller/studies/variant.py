"""One variant run on a Dask worker (or anywhere): its row of ``results.parquet``.

The run is :func:`controller.sim.summarised.simulate_summary`, the code of ``ddtv simulate``,
so each summary column of a row equals the same dotted path of ``ddtv simulate --json`` of
the variant (``mu.filtered.rms_pct`` is ``doc["mu"]["filtered"]["rms_pct"]``; a JSON null
is a null). Beside them: the variant's index and varied values, the peak torques (from the
run's rows as they stream by), an error text and the run time.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from controller.data.bench import BenchConfig
from controller.data.course_run import load_run_ground
from controller.data.profile import VehicleProfile
from controller.data.rundata import COL
from controller.jsonsafe import json_safe
from controller.sim.run import FloatArray
from controller.sim.summarised import simulate_summary
from controller.studies.resolve import VariantRun

MU_STATS = (
    "within_2pct",
    "within_5pct",
    "mean_pct",
    "rms_pct",
    "max_abs_pct",
    "n_included",
    "n_excluded",
)
SIDES = ("left", "right")


def _summary_columns() -> list[tuple[str, str]]:
    """(dotted path into ``ddtv simulate --json``, arrow type) of every summary column."""
    cols = [
        ("status", "string"),
        ("unstable_at_s", "float64"),
        ("n_samples", "int64"),
        ("duration_s", "float64"),
    ]
    mu = [("raw", s) for s in MU_STATS] + [("filtered", s) for s in MU_STATS]
    kind = {s: "int64" if s.startswith("n_") else "float64" for s in MU_STATS}
    cols += [(f"mu.{k}.{s}", kind[s]) for k, s in mu]
    cols += [(f"mu.per_side.{side}.{k}.{s}", kind[s]) for side in SIDES for k, s in mu]
    cols += [
        (f"tracking.{side}.{m}", "float64")
        for side in SIDES
        for m in ("rms_kmh", "max_abs_kmh", "lag_ms")
    ]
    energy = ("drive_l_kwh", "drive_r_kwh", "regen_l_kwh", "regen_r_kwh")
    cols += [(f"energy_kwh.{e}", "float64") for e in energy]
    return cols


SUMMARY_COLUMNS = _summary_columns()
PEAK_SOURCES = ("T_d_l_Nm", "T_d_r_Nm", "T_D_l_Nm", "T_D_r_Nm")
"""Drive torque per side (the test object's), dynamometer torque per side."""
PEAK_COLUMNS = [f"peak.{name}" for name in PEAK_SOURCES]
"""max |torque| over the run (N m)."""
ROW_COLUMNS = [
    *SUMMARY_COLUMNS,
    *((c, "float64") for c in PEAK_COLUMNS),
    ("error", "string"),
    ("run_time_s", "float64"),
]
"""Every column of a row after ``variant`` and the varied values, with its arrow type."""


def summary_value(doc: dict[str, Any], path: str) -> Any:
    """``doc`` at dotted ``path`` (None where the summary has no such entry)."""
    node: Any = doc
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


class PeakTorques:
    """A sink of the run's rows keeping max |torque| per column."""

    def __init__(self) -> None:
        self.peaks = np.zeros(len(PEAK_SOURCES))
        self._cols = [COL[name] for name in PEAK_SOURCES]

    def add(self, rows: FloatArray) -> None:
        if rows.shape[0]:
            chunk = np.nanmax(np.abs(rows[:, self._cols]), axis=0, initial=0.0)
            np.maximum(self.peaks, chunk, out=self.peaks)

    def columns(self) -> dict[str, float]:
        return {c: float(v) for c, v in zip(PEAK_COLUMNS, self.peaks, strict=True)}


def run_variant(run: VariantRun) -> dict[str, Any]:
    """The variant's row: ``variant``, its varied values, then :data:`ROW_COLUMNS`.

    A variant that cannot run (a turn too tight for a varied tread, say) gets status
    ``error`` and the reason, and the study goes on."""
    t0 = time.perf_counter()
    row: dict[str, Any] = {"variant": run.index, **run.values}
    try:
        profile = VehicleProfile.model_validate(run.profile)
        bench = BenchConfig.model_validate(run.bench)
        cycle, ground = load_run_ground(
            run.cycle, run.terrain, profile.drive_wheel_radius_m, bench.sample_rate_hz
        )
        peaks = PeakTorques()
        _, summary = simulate_summary(
            profile,
            bench,
            cycle,
            run.controller,
            ground=ground,
            initial_speed_kmh=run.initial_speed_kmh,
            sink=peaks.add,
        )
    except Exception as err:  # one bad variant is a row, not the end of the study
        row.update({c: None for c, _ in ROW_COLUMNS})
        row.update(status="error", error=f"{type(err).__name__}: {err}")
    else:
        doc = json_safe(summary)
        row.update({c: summary_value(doc, c) for c, _ in SUMMARY_COLUMNS})
        row.update(peaks.columns(), error=None)
    row["run_time_s"] = time.perf_counter() - t0
    return row


def run_batch(runs: Sequence[VariantRun]) -> list[dict[str, Any]]:
    """One Dask task: several variants, one after the other, their rows in order."""
    return [run_variant(run) for run in runs]
