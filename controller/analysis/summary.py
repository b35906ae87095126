"""The analysis summary of a run: everything ``ddtv simulate --json`` prints."""

from __future__ import annotations

from typing import Any

from controller import __version__
from controller.analysis.mu import (
    EXCLUSION_NM,
    FILTER_CUTOFF_HZ,
    mu_filtered_pct,
    mu_pct,
    mu_stats,
    noise_share,
)
from controller.analysis.tracking import tracking
from controller.analysis.windows import TABLE3_WINDOWS_S, window_table
from controller.physics.eri import eri_breakdown
from controller.sim.run import SimRun


def summarise(
    run: SimRun,
    windows: list[tuple[float, float]] | tuple[tuple[float, float], ...] | None = None,
    exclusion_nm: float = EXCLUSION_NM,
) -> dict[str, Any]:
    """A JSON-ready summary. ``windows`` defaults to Table 3's when the run is long enough."""
    fs = run.bench.sample_rate_hz
    raw = mu_pct(run.torque_ref_total_nm, run.torque_act_total_nm, exclusion_nm)
    filt = mu_filtered_pct(run.torque_ref_total_nm, run.torque_act_total_nm, fs, exclusion_nm)
    R = run.profile.drive_wheel_radius_m
    h = run.sample_time_s
    sides = {
        name: tracking(run.omega_ref_rad_s, run.omega_act_rad_s[:, i], R, h).as_dict()
        for i, name in enumerate(("left", "right"))
    }
    if windows is None:
        windows = TABLE3_WINDOWS_S
    table = window_table(
        run.t_s,
        run.slope_rad,
        run.torque_ref_total_nm,
        run.torque_act_total_nm,
        windows,
        run.profile.mass_kg,
        R,
        run.profile.rolling_resistance,
    )
    sigma = run.bench.nonideal.torque_noise_nm
    return {
        "software_version": __version__,
        "status": run.status,
        "unstable_at_s": run.unstable_at_s,
        "profile": run.profile.name,
        "bench": run.bench.name,
        "cycle": run.cycle.name,
        "cycle_sha256": run.cycle.sha256,
        "controller": run.law,
        "seed": run.bench.seed,
        "sample_rate_hz": fs,
        "n_samples": run.n_samples,
        "duration_s": float(run.t_s[-1] - run.t_s[0]) if run.n_samples > 1 else 0.0,
        "eri_kg_m2": eri_breakdown(run.profile).as_dict(),
        "mu": {
            "exclusion_nm": exclusion_nm,
            "filter": f"{FILTER_CUTOFF_HZ:g} Hz Butterworth low-pass, zero phase",
            "raw": mu_stats(raw).as_dict(),
            "filtered": mu_stats(filt).as_dict(),
            "noise": {
                "torque_noise_nm": sigma,
                **noise_share(raw, filt, run.torque_ref_total_nm, sigma).as_dict(),
            },
        },
        "tracking": sides,
        "windows": [row.as_dict() for row in table],
        "energy_kwh": dict(run.energy_kwh),
    }
