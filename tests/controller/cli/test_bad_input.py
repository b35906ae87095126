"""Bad input to ``ddtv simulate``: exit 2, one line on stderr naming the file, the field and
the rule, nothing else (and no output file)."""

from __future__ import annotations

import math
import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.controller.cli.helpers import (
    DDTV,
    input_error,
    profile_doc,
    write_cycle,
    write_json,
)


def _bad_profile(tmp: Path) -> tuple[list[str], str]:
    p = write_json(tmp / "neg.json", profile_doc(mass_kg=-5))
    return ["--profile", str(p)], f"{p}: mass_kg: Input should be greater than 0"


def _bad_profile_r2(tmp: Path) -> tuple[list[str], str]:
    doc = profile_doc()
    doc["roadwheels"]["inner_radius_m"] = 0.5
    p = write_json(tmp / "rw.json", doc)
    return ["--profile", str(p)], (
        f"{p}: roadwheels.inner_radius_m: must be smaller than outer_radius_m (r2 < r1)"
    )


def _bad_profile_json(tmp: Path) -> tuple[list[str], str]:
    p = tmp / "broken.json"
    p.write_text('{"name": "30t",', encoding="utf-8")
    return ["--profile", str(p)], f"{p}: (document): not valid JSON: "


def _bad_bench(tmp: Path) -> tuple[list[str], str]:
    p = write_json(tmp / "bench.json", {"name": "b", "inertia": {"gearbox_kg_m2": -1}})
    return ["--bench", str(p)], f"{p}: inertia.gearbox_kg_m2: Input should be greater than 0"


def _cycle_case(
    rows: list[list[float]], rule: str, header: str = "t_s,slope_deg,v_target_kmh"
) -> Callable[[Path], tuple[list[str], str]]:
    def make(tmp: Path) -> tuple[list[str], str]:
        c = write_cycle(tmp / "cycle.csv", header, rows)
        return ["--cycle", str(c)], f"{c}: {rule}"

    return make


GOOD = [[k * 0.002, 0.0, 10.0] for k in range(20)]


def _with(k: int, col: int, value: float) -> list[list[float]]:
    rows = [list(r) for r in GOOD]
    rows[k][col] = value
    return rows


BAD_INPUT: dict[str, Callable[[Path], tuple[list[str], str]]] = {
    "profile-negative-mass": _bad_profile,
    "profile-r2-not-below-r1": _bad_profile_r2,
    "profile-invalid-json": _bad_profile_json,
    "profile-angle": lambda tmp: (
        ["--profile", str(write_json(tmp / "angle.json", profile_doc(approach_angle_deg=95)))],
        f"{tmp / 'angle.json'}: approach_angle_deg: angle must be between 0 and 90 degrees "
        "(exclusive)",
    ),
    "bench-file": _bad_bench,
    "cycle-100hz": _cycle_case(
        [[k * 0.01, 0.0, 10.0] for k in range(20)], "t_s: sample rate is 100 Hz, must be 500 Hz"
    ),
    "cycle-nan": _cycle_case(
        _with(1, 2, math.nan), "v_target_kmh: row 3: value is not a finite number"
    ),
    "cycle-slope": _cycle_case(_with(0, 1, 50.0), "slope_deg: row 2: |value| must be <= 45"),
    "cycle-time": _cycle_case(_with(5, 0, 0.0), "t_s: row 7: time must increase strictly"),
    "cycle-one-row": _cycle_case(GOOD[:1], "t_s: a cycle needs at least 2 samples"),
    "cycle-no-rows": _cycle_case([], "t_s: a cycle needs at least 2 samples"),
    "cycle-ragged-row": _cycle_case([*GOOD[:3], [0.006, 0.0]], "(rows): row 5: "),
    "cycle-unknown-column": _cycle_case(GOOD, "speed: unknown column", "t_s,slope_deg,speed"),
    "unknown-profile": lambda tmp: (
        ["--profile", "40t"],
        "40t: (file): no such file and no built-in profile (built-in: 20t, 30t)",
    ),
    "unknown-cycle": lambda tmp: (
        ["--cycle", "hills"],
        "hills: (file): no such file and no built-in cycle"
        " (built-in: pivot, slopes, straight, turns)",
    ),
    "unknown-bench": lambda tmp: (
        ["--bench", "lab"],
        "lab: (file): no such file and no built-in bench (built-in: combined, paper)",
    ),
    "unknown-controller": lambda tmp: (
        ["--controller", "pid"],
        "command line: ddtv simulate: argument --controller: invalid choice: 'pid'",
    ),
    "windows-reversed": lambda tmp: (
        ["--windows", "3-4,21-20"],
        "--windows: 21-20: END must be after START",
    ),
    "windows-garbage": lambda tmp: (
        ["--windows", "3to4"],
        "--windows: 3to4: each window is START-END in seconds",
    ),
    "windows-nan": lambda tmp: (
        ["--windows", "nan-5"],
        "--windows: nan-5: END must be after START",
    ),
    "initial-speed-nan": lambda tmp: (
        ["--initial-speed-kmh", "nan"],
        "command line: --initial-speed-kmh: must be a number within +-150",
    ),
    "initial-speed-too-fast": lambda tmp: (
        ["--initial-speed-kmh", "-151"],
        "command line: --initial-speed-kmh: must be a number within +-150",
    ),
    "initial-speed-text": lambda tmp: (
        ["--initial-speed-kmh", "fast"],
        "command line: ddtv simulate: argument --initial-speed-kmh: invalid float value: 'fast'",
    ),
}


@pytest.mark.parametrize("case", list(BAD_INPUT))
def test_simulate_bad_input(capsys: pytest.CaptureFixture[str], tmp_path: Path, case: str) -> None:
    extra, expected = BAD_INPUT[case](tmp_path)
    options = {"--profile": "30t", "--cycle": "straight"}
    argv = ["simulate"]
    for flag, default in options.items():
        if flag not in extra:
            argv += [flag, default]
    out_csv = tmp_path / "out" / "run.csv"
    argv += [*extra, "--json", "--out", str(out_csv)]
    line = input_error(capsys, *argv)
    assert line.startswith("ddtv: error: " + expected)
    assert not out_csv.exists()
    assert not out_csv.parent.exists()


def test_bad_input_names_file_field_and_rule_exactly(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    c = write_cycle(tmp_path / "c.csv", "t_s,slope_deg,v_target_kmh", _with(3, 1, -60.0))
    line = input_error(capsys, "simulate", "--profile", "30t", "--cycle", str(c))
    assert line == f"ddtv: error: {c}: slope_deg: row 5: |value| must be <= 45"


def test_bad_input_via_the_installed_entry_point(tmp_path: Path) -> None:
    # the real process: exit 2, one line, no traceback and no numpy warning on stderr
    c = tmp_path / "empty.csv"
    c.write_text("t_s,slope_deg,v_target_kmh\n", encoding="utf-8")
    out_csv = tmp_path / "never.csv"
    proc = subprocess.run(
        [str(DDTV), "simulate", "--profile", "30t", "--cycle", str(c), "--out", str(out_csv)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr == f"ddtv: error: {c}: t_s: a cycle needs at least 2 samples\n"
    assert not out_csv.exists()
