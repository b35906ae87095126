"""``--terrain`` on ``ddtv simulate`` and ``ddtv controller run``; courses by ``--cycle``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from controller.cli import main
from controller.data.rundata import FILE_COL, RUN_FILE_COLUMNS

CLI = Path(__file__).resolve().parents[2] / "controller" / "cli"


def test_the_cli_stays_small() -> None:
    assert len((CLI / "__init__.py").read_text().splitlines()) < 500


def test_a_bad_terrain_is_exit_2_naming_the_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["simulate", "--profile", "20t", "--cycle", "straight"]
    assert main([*base, "--terrain", "quicksand"]) == 2
    assert "quicksand: (file): no such file and no built-in terrain" in capsys.readouterr().err
    bad = tmp_path / "mud.json"
    bad.write_text(
        json.dumps(
            {
                "name": "mud",
                "n": 0,
                "k_c_kn_m_n1": 5.0,
                "k_phi_kn_m_n2": 800.0,
                "cohesion_kpa": 3.0,
                "friction_angle_deg": 20.0,
                "shear_modulus_k_m": 0.02,
            }
        )
    )
    assert main([*base, "--terrain", str(bad)]) == 2
    assert f"{bad}: n: " in capsys.readouterr().err
    run = ["controller", "run", "--profile", "20t", "--cycle", "straight", "--pace", "fast"]
    assert main([*run, "--out", str(tmp_path / "r"), "--terrain", str(bad)]) == 2
    assert f"{bad}: n: " in capsys.readouterr().err
    course = ["simulate", "--profile", "20t", "--cycle", "sand-hill", "--terrain", "snow"]
    assert main(course) == 2
    assert "--terrain: snow: a course names its terrains" in capsys.readouterr().err


def test_simulate_sand_hill(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--profile", "20t", "--cycle", "sand-hill", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["status"] == "completed" and summary["cycle"] == "sand-hill"
    assert set(summary["terrain"]) == {"hard", "dry-sand", "snow"}
    assert summary["traction_limited_s"] == 0.0


def test_controller_run_on_soil_records_the_vehicle(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cycle = tmp_path / "c.csv"
    t = np.arange(1001) / 500
    np.savetxt(
        cycle,
        np.column_stack([t, np.full_like(t, 5.0), np.full_like(t, 10.0)]),
        delimiter=",",
        header="t_s,slope_deg,v_target_kmh",
        comments="",
        fmt="%.3f",
    )
    out = tmp_path / "run"
    args = ["controller", "run", "--profile", "20t", "--cycle", str(cycle), "--pace", "fast"]
    assert main([*args, "--terrain", "dry-sand", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["status"] == "completed"
    assert summary["terrain"]["dry-sand"]["samples"] == 1001
    header = (out / "run.csv").read_text().splitlines()[0].split(",")
    assert tuple(header) == RUN_FILE_COLUMNS
    rows = np.loadtxt(out / "run.csv", delimiter=",", skiprows=1)
    running = rows[rows[:, FILE_COL["run_state"]] == 1]
    assert np.all(running[:, FILE_COL["terrain"]] == 1)
    assert 0.001 < running[-1, FILE_COL["slip_l"]] < 0.01
