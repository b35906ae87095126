"""``ddtv simulate``: a run's summary (JSON and text), its CSV, windows and replay cycles."""

from __future__ import annotations

import hashlib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller import __version__
from controller.sim.run import SIM_COLUMNS
from tests.controller.cli.helpers import R, read_sim_csv, run, strict_json, write_cycle

REQUIRED_SIM_COLUMNS = (
    "t_s",
    "slope_deg",
    "omega_ref_rad_s",
    "omega_act_l_rad_s",
    "omega_act_r_rad_s",
    "T_d_l_Nm",
    "T_d_r_Nm",
    "T_D_l_Nm",
    "T_D_r_Nm",
    "T_ref_total_Nm",
    "T_act_total_Nm",
    "mu_pct",
)


def test_simulate_slopes_completes(slopes_run: tuple[int, dict[str, Any], Path]) -> None:
    code, summary, _ = slopes_run
    assert code == 0
    assert summary["status"] == "completed"
    assert summary["unstable_at_s"] is None
    assert (summary["profile"], summary["bench"], summary["cycle"]) == ("30t", "paper", "slopes")
    assert summary["controller"] == "speed-tracking"
    assert summary["software_version"] == __version__
    assert summary["n_samples"] == 50001
    assert summary["sample_rate_hz"] == 500
    assert summary["duration_s"] == pytest.approx(100.0)
    data = (resources.files("controller.data") / "builtin" / "cycles" / "slopes.csv").read_bytes()
    assert summary["cycle_sha256"] == hashlib.sha256(data).hexdigest()
    assert summary["eri_kg_m2"]["total"] == pytest.approx(2777.25, abs=0.01)
    # the nominal bench emulates the load closely (Table 3 style windows by default)
    assert summary["mu"]["filtered"]["within_2pct"] > 0.99
    assert len(summary["windows"]) == 6


def test_simulate_out_csv(slopes_run: tuple[int, dict[str, Any], Path]) -> None:
    _, _, path = slopes_run
    header, table = read_sim_csv(path)
    assert set(REQUIRED_SIM_COLUMNS) <= set(header)
    assert tuple(header) == SIM_COLUMNS
    assert table.shape == (50001, len(SIM_COLUMNS))
    t = table[:, header.index("t_s")]
    np.testing.assert_allclose(np.diff(t), 1 / 500, atol=1e-9)  # 500 Hz
    assert (t[0], t[-1]) == (0.0, pytest.approx(100.0))
    slope = table[:, header.index("slope_deg")]
    assert (slope[0], slope[-1]) == (4.0, 20.0)
    # both sides drive the same straight run; the dynamometer brakes on the slopes
    np.testing.assert_allclose(
        table[:, header.index("omega_act_l_rad_s")], table[:, header.index("omega_act_r_rad_s")]
    )
    assert np.all(table[:, header.index("T_D_l_Nm")] > 0)
    speed_kmh = table[:, header.index("omega_act_l_rad_s")] * R * 3.6
    np.testing.assert_allclose(speed_kmh, 12.0, atol=1.0)  # dips at the slope steps


def test_simulate_text_summary(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    cycle = write_cycle(
        tmp_path / "short.csv",
        "t_s,slope_deg,v_target_kmh",
        [[k * 0.002, 2.0, 10.0] for k in range(501)],
    )
    code, out, err = run(capsys, "simulate", "--profile", "20t", "--cycle", str(cycle))
    assert (code, err) == (0, "")
    first = out.splitlines()[0]
    assert first == f"20t on paper, cycle {cycle}, speed-tracking: completed (1.0 s, 501 samples)"
    assert "mu raw" in out and "mu filtered" in out and "tracking left" in out
    # each side's mu, with its own exclusion threshold (half the vehicle's)
    sides = [line for line in out.splitlines() if line.startswith(("  mu left", "  mu right"))]
    assert len(sides) == 2 and all("(|T_ref,j| < 500 N m excluded)" in line for line in sides)


def test_simulate_windows_option(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(
        capsys,
        "simulate",
        "--profile",
        "30t",
        "--cycle",
        "slopes",
        "--json",
        "--windows",
        "3-4,20-21",
    )
    assert code == 0
    windows = strict_json(out)["windows"]
    assert [(w["start_s"], w["end_s"]) for w in windows] == [(3.0, 4.0), (20.0, 21.0)]
    assert windows[0]["slope_deg"] == pytest.approx(4.0)
    assert windows[1]["slope_deg"] == pytest.approx(8.0)


def test_simulate_replay_cycle(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    rows = [[k * 0.002, 0.0, 3000.0, 3000.0] for k in range(251)]
    cycle = write_cycle(tmp_path / "replay.csv", "t_s,slope_deg,T_d_l_Nm,T_d_r_Nm", rows)
    out_csv = tmp_path / "replay_out.csv"
    code, out, _ = run(
        capsys,
        "simulate",
        "--profile",
        "30t",
        "--cycle",
        str(cycle),
        "--json",
        "--out",
        str(out_csv),
    )
    assert code == 0
    assert strict_json(out)["n_samples"] == 251
    header, table = read_sim_csv(out_csv)
    # a replay has no target speed; it starts at rest and accelerates under 6 kN m
    assert np.isnan(table[:, header.index("v_target_kmh")]).all()
    assert table[0, header.index("omega_act_l_rad_s")] == 0.0
    assert table[-1, header.index("omega_act_l_rad_s")] > 0.0
