"""``ddtv course from-gpx``: a GPS route to a course CSV; bad input exits 2 with one line
naming the file and the rule, and writes nothing."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from controller.cli import main
from controller.data.course import load_course
from tests.controller.data.test_gpx import BAD_GPX, GOOD, Section, gpx_bytes

DDTV = Path(sys.executable).with_name("ddtv")
ROUTE = [Section(300.0, 0.0), Section(300.0, 8.0), Section(300.0, 0.0)]


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(["course", "from-gpx", *argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def write(tmp_path: Path, data: bytes, name: str = "route.gpx") -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


def test_from_gpx_writes_a_course(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    route = write(tmp_path, gpx_bytes(ROUTE, noise_m=1.5, seed=5))
    out = tmp_path / "course.csv"
    code, stdout, stderr = run(capsys, str(route), "--out", str(out))
    assert (code, stderr) == (0, "")
    course = load_course(out)
    assert course.length_m == pytest.approx(900.0 + 300.0 * (np.hypot(1.0, 0.08) - 1.0), rel=1e-3)
    assert course.slope_deg_at(450.0) == pytest.approx(np.degrees(np.arctan(0.08)), abs=1.5)
    np.testing.assert_array_equal(course.v_target_kmh, 20.0)  # the default speed
    assert set(course.terrain) == {"hard"}  # the default terrain
    assert stdout.startswith(f"{out}: course of {course.length_m:.1f} m from 181 points, 901 rows")


def test_from_gpx_with_every_option(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    route = write(tmp_path, gpx_bytes(ROUTE, times=True))
    out = tmp_path / "course.csv"
    argv = [str(route), "--out", str(out), "--speed-from-time", "--terrain", "dry-sand"]
    code, _, _ = run(capsys, *argv, "--smooth-m", "50")
    assert code == 0
    course = load_course(out)
    # 5 m/s over the ground: 18 km/h, along the 8 % slope sqrt(1.0064) x 18
    assert course.v_target_kmh_at(100.0) == pytest.approx(18.0, rel=1e-6)
    assert course.v_target_kmh_at(450.0) == pytest.approx(18.0 * np.hypot(1.0, 0.08), rel=1e-6)
    assert set(course.terrain) == {"dry-sand"}
    code, _, _ = run(capsys, str(route), "--out", str(out), "--v-kmh", "12")
    assert code == 0
    np.testing.assert_array_equal(load_course(out).v_target_kmh, 12.0)


def bad(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, data: bytes | None, *options: str
) -> str:
    """Run on ``data`` (None: no such file): exit 2, one line on stderr, nothing written."""
    route = tmp_path / "route.gpx" if data is None else write(tmp_path, data)
    out = tmp_path / "course.csv"
    code, stdout, stderr = run(capsys, str(route), "--out", str(out), *options)
    assert (code, stdout) == (2, "")
    assert len(stderr.splitlines()) == 1 and stderr.endswith("\n")
    assert not out.exists()
    return stderr.strip()


@pytest.mark.parametrize("case", list(BAD_GPX))
def test_a_bad_route_exits_2_naming_the_file_and_rule(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, case: str
) -> None:
    data, field, rule = BAD_GPX[case]
    line = bad(capsys, tmp_path, data)
    assert line.startswith(f"ddtv: error: {tmp_path / 'route.gpx'}: {field}: {rule}")


@pytest.mark.parametrize(
    ("data", "options", "expected"),
    [
        (None, (), "{route}: (file): no such file"),
        (GOOD, ("--speed-from-time",), "{route}: time: point 1 has no <time>"),
        (GOOD, ("--terrain", "mud"), "command line: --terrain: unknown terrain 'mud'"),
        (GOOD, ("--smooth-m", "0.5"), "command line: --smooth-m: must be at least 2 m"),
        (GOOD, ("--v-kmh", "0"), "command line: --v-kmh: must be > 0 and <= 150"),
        (GOOD, ("--v-kmh", "nan"), "command line: --v-kmh: must be > 0 and <= 150"),
        (
            GOOD,
            ("--v-kmh", "10", "--speed-from-time"),
            "command line: ddtv course from-gpx: argument --speed-from-time: not allowed with"
            " argument --v-kmh",
        ),
    ],
)
def test_bad_options_exit_2(
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    data: bytes | None,
    options: tuple[str, ...],
    expected: str,
) -> None:
    line = bad(capsys, tmp_path, data, *options)
    assert line.startswith("ddtv: error: " + expected.format(route=tmp_path / "route.gpx"))


def test_an_unwritable_out_is_named(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    route = write(tmp_path, GOOD)
    out = tmp_path / "no" / "such" / "dir.csv"
    code, _, stderr = run(capsys, str(route), "--out", str(out))
    assert code == 2
    assert stderr == f"ddtv: error: {out}: (file): cannot write: No such file or directory\n"


def test_course_needs_its_action(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["course"]) == 2
    assert "the following arguments are required: action" in capsys.readouterr().err


def test_from_gpx_via_the_installed_entry_point(tmp_path: Path) -> None:
    route = write(tmp_path, b"<html/>")
    out = tmp_path / "course.csv"
    proc = subprocess.run(
        [str(DDTV), "course", "from-gpx", str(route), "--out", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr == f"ddtv: error: {route}: (document): not GPX: the root element is <html>\n"
    assert not out.exists()
