"""``ddtv validate-model``: a recording's drive torques replayed on the model, its speeds
compared."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from tests.controller.cli.helpers import (
    R,
    input_error,
    run,
    strict_json,
    write_cycle,
    write_json,
)


def validate(
    capsys: pytest.CaptureFixture[str], recorded: Path, *extra: str
) -> tuple[int, dict[str, Any]]:
    code, out, err = run(
        capsys, "validate-model", "--profile", "30t", "--recorded", str(recorded), "--json", *extra
    )
    assert err == ""
    doc = strict_json(out)
    assert set(doc) == {"status", "left", "right", "held_samples"}
    assert set(doc["left"]) == {"rmse_rad_s", "max_abs_rad_s", "nrmse", "rmse_kmh", "max_abs_kmh"}
    return code, doc


def test_validate_model_on_its_own_simulation(
    capsys: pytest.CaptureFixture[str], slopes_run: tuple[int, dict[str, Any], Path]
) -> None:
    code, doc = validate(capsys, slopes_run[2])
    assert code == 0
    assert doc["status"] == "completed"
    assert doc["held_samples"] == 0
    for side in ("left", "right"):
        fit = doc[side]
        assert 0.0 <= fit["rmse_rad_s"] <= fit["max_abs_rad_s"]
        # The replay holds each recorded T_d over its sample, while the simulated motor's
        # 10 ms lag moved it within the sample: a small residual (~1e-5 rad/s), but far
        # below a one-sample slip of the torque (~9e-3 rad/s on this cycle).
        assert fit["rmse_rad_s"] < 1e-4
        assert fit["rmse_kmh"] == pytest.approx(fit["rmse_rad_s"] * R * 3.6)


def test_validate_model_reproduces_a_lag_free_simulation_exactly(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # with an instant drive motor the recorded T_d is exactly the torque held over each
    # sample, so replaying it on the same profile and bench must give the same speeds
    bench = write_json(
        tmp_path / "nolag.json", {"name": "nolag", "test_object": {"motor_time_constant_s": 0}}
    )
    recorded = tmp_path / "nolag_run.csv"
    code, _, _ = run(
        capsys,
        "simulate",
        "--profile",
        "30t",
        "--cycle",
        "slopes",
        "--bench",
        str(bench),
        "--out",
        str(recorded),
    )
    assert code == 0
    code, doc = validate(capsys, recorded, "--bench", str(bench))
    assert code == 0
    assert doc["status"] == "completed"
    for side in ("left", "right"):
        assert doc[side]["rmse_rad_s"] < 1e-6
        assert doc[side]["max_abs_rad_s"] < 1e-6


def test_a_recording_with_skipped_periods_is_held_through(
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    slopes_run: tuple[int, dict[str, Any], Path],
) -> None:
    """A run's CSV whose loop skipped deadlines has no rows there (a time step of 2 or more
    whole periods): 1 + 3 rows taken out, 4 periods held, the fit still close."""
    lines = slopes_run[2].read_text().splitlines(keepends=True)
    gone = {1001, 20001, 20002, 20003}  # line numbers; line 0 is the header
    recorded = tmp_path / "skipped.csv"
    recorded.write_text("".join(x for i, x in enumerate(lines) if i not in gone))
    code, doc = validate(capsys, recorded)
    assert code == 0
    assert doc["status"] == "completed"
    assert doc["held_samples"] == 4
    for side in ("left", "right"):
        # a held period is off by at most dT h / J_t (docs/physics.md §13)
        assert doc[side]["rmse_rad_s"] < 1e-3
    code, out, _ = run(capsys, "validate-model", "--profile", "30t", "--recorded", str(recorded))
    assert code == 0
    assert "4 sample periods have no row" in out


def test_validate_model_with_another_bench_fits_worse(
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    slopes_run: tuple[int, dict[str, Any], Path],
) -> None:
    bench = write_json(
        tmp_path / "off.json",
        {"name": "off", "nonideal": {"true_inertia_factor": 1.2, "coulomb_friction_nm": 500}},
    )
    _, same = validate(capsys, slopes_run[2])
    code, other = validate(capsys, slopes_run[2], "--bench", str(bench))
    assert code == 0
    for side in ("left", "right"):
        assert other[side]["rmse_rad_s"] > same[side]["rmse_rad_s"]
        assert other[side]["max_abs_rad_s"] > same[side]["max_abs_rad_s"]
    # IMD has no speed feedback: the unmodelled friction and inertia show in full
    _, imd_same = validate(capsys, slopes_run[2], "--controller", "imd")
    code, imd_other = validate(capsys, slopes_run[2], "--controller", "imd", "--bench", str(bench))
    assert imd_same["status"] == "completed"
    assert imd_other["left"]["rmse_rad_s"] > 100 * imd_same["left"]["rmse_rad_s"]
    assert code == (3 if imd_other["status"] == "unstable" else 0)


def test_validate_model_text_output(
    capsys: pytest.CaptureFixture[str], slopes_run: tuple[int, dict[str, Any], Path]
) -> None:
    recorded = slopes_run[2]
    code, out, _ = run(capsys, "validate-model", "--profile", "30t", "--recorded", str(recorded))
    assert code == 0
    lines = out.splitlines()
    assert lines[0] == f"Model validation of {recorded} (30t on paper): completed"
    assert lines[1].lstrip().startswith("left") and "RMSE" in lines[1]
    assert lines[2].lstrip().startswith("right")


def test_validate_model_bad_recordings(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    missing = tmp_path / "missing.csv"
    assert (
        input_error(capsys, "validate-model", "--profile", "30t", "--recorded", str(missing))
        == f"ddtv: error: {missing}: (file): no such file"
    )
    no_speed = write_cycle(
        tmp_path / "no_speed.csv",
        "t_s,slope_deg,T_d_l_Nm,T_d_r_Nm",
        [[k * 0.002, 0.0, 1.0, 1.0] for k in range(5)],
    )
    line = input_error(capsys, "validate-model", "--profile", "30t", "--recorded", str(no_speed))
    assert line.startswith(f"ddtv: error: {no_speed}: bench speed: required columns are missing: ")
    assert "omega_l_rad_s/omega_r_rad_s" in line
