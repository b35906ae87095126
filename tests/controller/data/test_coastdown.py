"""Coastdown CSV: a valid file loads in m/s, each broken rule is one InputError naming it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controller.data.coastdown import MIN_SAMPLES, load_coastdown
from controller.data.errors import InputError


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "coast.csv"
    path.write_text(text, encoding="utf-8")
    return path


def rows(n: int = MIN_SAMPLES) -> str:
    return "".join(f"{0.5 * i:g},{100 - 2 * i:g}\n" for i in range(n))


def test_a_valid_file_loads_in_metres_per_second(tmp_path: Path) -> None:
    rec = load_coastdown(write(tmp_path, "t_s,v_kmh\n# a comment\n" + rows()))
    assert rec.t_s.size == MIN_SAMPLES
    assert rec.speed_m_s[0] == pytest.approx(100 / 3.6)
    assert np.all(np.diff(rec.t_s) == 0.5)


@pytest.mark.parametrize(
    ("text", "field", "rule"),
    [
        ("t_s,speed\n" + rows(), "speed", "unknown column"),
        ("t_s\n" + "".join(f"{i}\n" for i in range(12)), "v_kmh", "required column is missing"),
        ("t_s,v_kmh\n" + rows(MIN_SAMPLES - 1), "(rows)", f"at least {MIN_SAMPLES} samples"),
        ("t_s,v_kmh\n" + rows() + "4.5,70\n", "t_s", "row 12: time must be strictly increasing"),
        ("t_s,v_kmh\n" + rows() + "9,0\n", "v_kmh", "row 12: speed must be positive"),
        ("t_s,v_kmh\n" + rows() + "9,nan\n", "v_kmh", "row 12: must be finite"),
        ("t_s,v_kmh\n" + rows() + "9,x\n", "(rows)", "row 12: not a number"),
    ],
)
def test_broken_rules_are_named(tmp_path: Path, text: str, field: str, rule: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(InputError) as info:
        load_coastdown(path)
    assert info.value.source == str(path)
    assert info.value.field == field
    assert rule in info.value.rule
