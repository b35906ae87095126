"""``ddtv eri``: the ERI breakdown of a profile, corrected and paper-literal, JSON and text."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import pytest

from tests.controller.cli.helpers import DDTV, R, profile_doc, run, strict_json, write_json

ERI_KEYS = {
    "body",
    "track_front",
    "track_upper",
    "track_rear",
    "track_lower",
    "track_side",
    "roadwheels_side",
    "total",
    "side",
}
STEERING_ERI_KEYS = {"yaw_inertia", "steering_own", "steering_cross"}
"""Added where the profile has a ``steering`` section (the built-ins have)."""


@pytest.mark.parametrize(("name", "total"), [("30t", 2777.25), ("20t", 1959.29)])
def test_eri_json_breakdown(capsys: pytest.CaptureFixture[str], name: str, total: float) -> None:
    code, out, err = run(capsys, "eri", name, "--json")
    assert (code, err) == (0, "")
    doc = strict_json(out)
    assert set(doc) == ERI_KEYS | STEERING_ERI_KEYS
    assert doc["total"] == pytest.approx(total, abs=0.01)
    assert doc["side"] == pytest.approx(doc["total"] / 2)
    assert doc["track_lower"] == 0.0
    assert doc["track_side"] == pytest.approx(
        doc["track_front"] + doc["track_upper"] + doc["track_rear"] + doc["track_lower"]
    )
    assert doc["total"] == pytest.approx(
        doc["body"] + 2 * doc["track_side"] + 2 * doc["roadwheels_side"]
    )
    # corrected body: the tracks are not counted twice
    mass = {"30t": 30000, "20t": 20000}[name]
    assert doc["body"] == pytest.approx((mass - 2 * 1500) * R**2)
    # steering (docs/physics.md §16.1): I_z = m ((1.6 L)^2 + B^2) / 12, L 3.6 m, B 2.55 m
    assert doc["yaw_inertia"] == pytest.approx(mass * ((1.6 * 3.6) ** 2 + 2.55**2) / 12)
    assert doc["steering_own"] + doc["steering_cross"] == pytest.approx(doc["side"])
    assert doc["steering_own"] - doc["steering_cross"] == pytest.approx(
        2 * doc["yaw_inertia"] * R**2 / 2.55**2 + doc["track_side"] + doc["roadwheels_side"]
    )


def hand_eri_30t(paper_literal: bool) -> float:
    """Eqs. (5)-(13) for the 30 t profile, written out by hand."""
    r2_ = R**2
    # eq. (5) vs docs/physics.md §3.2
    body_mass = 30000.0 if paper_literal else 30000.0 - 2 * 1500.0
    body = body_mass * r2_
    front = 2 * 152.3 * r2_ * (1 - math.cos(math.radians(28.3)))
    upper = 4 * 731.2 * r2_
    rear = 2 * 144.0 * r2_ * (1 - math.cos(math.radians(30.1)))
    r1, r2 = 0.33, 0.22
    wheel = 0.5 * 110 * (r1**2 + r2**2)
    factor = r2**2 / r1**2 if paper_literal else r2_ / r1**2  # eq. (12) vs §3.4
    wheels = 6 * wheel * factor
    return body + 2 * (front + upper + rear) + 2 * wheels


def test_eri_paper_literal_is_larger_and_follows_the_printed_equations(
    capsys: pytest.CaptureFixture[str],
) -> None:
    _, out, _ = run(capsys, "eri", "30t", "--json")
    code, out_lit, _ = run(capsys, "eri", "30t", "--json", "--paper-literal")
    assert code == 0
    corrected, literal = strict_json(out), strict_json(out_lit)
    assert set(literal) == ERI_KEYS | STEERING_ERI_KEYS
    assert corrected["total"] == pytest.approx(hand_eri_30t(paper_literal=False), abs=1e-9)
    assert literal["total"] == pytest.approx(hand_eri_30t(paper_literal=True), abs=1e-9)
    assert literal["total"] == pytest.approx(2990.80, abs=0.01)
    assert literal["total"] > corrected["total"]
    assert literal["body"] == pytest.approx(30000 * R**2)
    # the printed r2^2/r1^2 factor makes the wheel term smaller than the physical one
    assert literal["roadwheels_side"] < corrected["roadwheels_side"]
    assert literal["track_side"] == corrected["track_side"]


def test_eri_text_output(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "eri", "30t")
    assert (code, err) == (0, "")
    lines = out.splitlines()
    assert lines[0] == "ERI of 30t at the drive wheels (kg m^2)"
    total = next(line for line in lines if line.strip().startswith("total"))
    assert "2777.25" in total
    _, lit, _ = run(capsys, "eri", "30t", "--paper-literal")
    assert "[paper: m R^2]" in lit and "[paper: r2^2/r1^2]" in lit
    assert "2990.80" in lit


def test_eri_of_a_profile_file_equals_the_builtin(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    path = write_json(tmp_path / "p.json", profile_doc())
    _, by_name, _ = run(capsys, "eri", "30t", "--json")
    code, by_path, _ = run(capsys, "eri", str(path), "--json")
    assert code == 0
    assert strict_json(by_path) == strict_json(by_name)


def test_eri_via_the_installed_entry_point() -> None:
    proc = subprocess.run(
        [str(DDTV), "eri", "20t", "--json"], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert strict_json(proc.stdout)["total"] == pytest.approx(1959.29, abs=0.01)
