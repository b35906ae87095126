"""``ddtv coastdown-fit``: road-load coefficients from a roll-out."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.controller.cli.helpers import R, input_error, run, strict_json


def write_roll_out(
    path: Path, a_n: float, b_n_s_m: float, c_n_s2_m2: float, mass_kg: float
) -> None:
    """A roll-out from 60 to about 10 km/h (Euler at 1 ms, every 100th sample written)."""
    v, t, lines = 60 / 3.6, 0.0, ["t_s,v_kmh"]
    for k in range(200_000):
        if k % 100 == 0:
            lines.append(f"{t:.3f},{v * 3.6:.9g}")
        if v < 10 / 3.6:
            break
        v -= 0.001 * (a_n + b_n_s_m * v + c_n_s2_m2 * v * v) / mass_kg
        t += 0.001
    path.write_text("\n".join(lines) + "\n")


def test_coastdown_fit_json(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "coast.csv"
    write_roll_out(path, 1800.0, 25.0, 2.4, 21_000.0)
    code, out, err = run(capsys, "coastdown-fit", str(path), "--mass-kg", "21000", "--json")
    assert (code, err) == (0, "")
    doc = strict_json(out)
    assert set(doc) == {
        "road_load",
        "standard_error",
        "effective_mass_kg",
        "n_samples",
        "residuals",
    }
    assert set(doc["road_load"]) == {"a_n", "b_n_s_m", "c_n_s2_m2"}  # the profile's names
    # Euler at 1 ms against the fit's accurate integration: well inside 1 %
    assert doc["road_load"]["a_n"] == pytest.approx(1800.0, rel=0.01)
    assert doc["road_load"]["c_n_s2_m2"] == pytest.approx(2.4, rel=0.01)
    assert doc["residuals"]["rms_kmh"] < 0.01


def test_coastdown_fit_takes_the_profiles_effective_mass(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # 30t: J_total 2777.25 kg m^2 at R 0.286 m, m_e = J_total / R^2 = 33,953 kg
    path = tmp_path / "coast.csv"
    write_roll_out(path, 3000.0, 30.0, 3.0, 2777.25 / R**2)
    code, out, _ = run(capsys, "coastdown-fit", str(path), "--profile", "30t", "--json")
    assert code == 0
    doc = strict_json(out)
    assert doc["effective_mass_kg"] == pytest.approx(2777.25 / R**2, rel=1e-5)
    assert doc["road_load"]["a_n"] == pytest.approx(3000.0, rel=0.01)
    code, out, _ = run(capsys, "coastdown-fit", str(path), "--profile", "30t")
    assert code == 0 and "A " in out and "km/h" in out


def test_coastdown_fit_needs_a_mass(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "coast.csv"
    write_roll_out(path, 1800.0, 25.0, 2.4, 21_000.0)
    line = input_error(capsys, "coastdown-fit", str(path))
    assert line == "ddtv: error: command line: --mass-kg: give --mass-kg or --profile"
    line = input_error(capsys, "coastdown-fit", str(path), "--mass-kg", "-5")
    assert line == "ddtv: error: command line: --mass-kg: must be a positive number"
