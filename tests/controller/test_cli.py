"""The ``ddtv`` command line, called in-process through ``controller.cli.main`` (and twice
through the installed entry point)."""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import subprocess
import sys
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller import __version__
from controller.cli import main
from controller.data.builtin import load_profile
from controller.physics.eri import eri_breakdown
from controller.sim.run import SIM_COLUMNS

DDTV = Path(sys.executable).with_name("ddtv")
J_T = 491.10 + 42.60 + 7.95  # bench inertia per side, kg m^2
R = 0.286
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


def strict_json(text: str) -> Any:
    """Parse JSON and fail on NaN / Infinity, which strict JSON does not have."""

    def refuse(name: str) -> None:
        raise AssertionError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def run_quiet(*argv: str) -> tuple[int, str]:
    """``main`` with stdout captured, for module-scoped fixtures (no capsys there)."""
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        code = main(list(argv))
    return code, buffer.getvalue()


def input_error(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    """Run a bad command: exit 2, nothing on stdout, one line on stderr (returned)."""
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert err.endswith("\n")
    assert lines[0].startswith("ddtv: error: ")
    return lines[0]


def profile_doc(**changes: Any) -> dict[str, Any]:
    doc = load_profile("30t").model_dump()
    doc.update(changes)
    return doc


def write_json(path: Path, doc: Any) -> Path:
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


def write_cycle(path: Path, header: str, rows: list[list[float]]) -> Path:
    body = "\n".join(",".join(repr(float(v)) for v in r) for r in rows)
    path.write_text(header + "\n" + body + "\n", encoding="utf-8")
    return path


def read_sim_csv(path: Path) -> tuple[list[str], np.ndarray]:
    header = path.read_text(encoding="utf-8").partition("\n")[0].split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


@pytest.fixture(scope="module")
def slopes_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, dict[str, Any], Path]:
    """``ddtv simulate --profile 30t --cycle slopes --json --out run.csv``, run once."""
    out = tmp_path_factory.mktemp("cli") / "run.csv"
    code, stdout = run_quiet(
        "simulate", "--profile", "30t", "--cycle", "slopes", "--json", "--out", str(out)
    )
    return code, strict_json(stdout), out


# --- ddtv eri -------------------------------------------------------------------------------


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


# --- ddtv simulate --------------------------------------------------------------------------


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


# --- bad input: exit 2, one line on stderr, nothing else ------------------------------------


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


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        ([], "ddtv: error: command line: ddtv: the following arguments are required: command"),
        (["fly"], "ddtv: error: command line: ddtv: argument command: invalid choice: 'fly'"),
        (["eri"], "ddtv: error: command line: ddtv eri: the following arguments are required"),
        (["eri", "30t", "--colour"], "ddtv: error: command line: ddtv: unrecognized arguments"),
        (["simulate", "--cycle", "straight"], "ddtv: error: command line: ddtv simulate: "),
        (["eri", "40t"], "ddtv: error: 40t: (file): no such file and no built-in profile"),
    ],
)
def test_command_line_errors(
    capsys: pytest.CaptureFixture[str], argv: list[str], expected: str
) -> None:
    assert input_error(capsys, *argv).startswith(expected)


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out == f"ddtv {__version__}\n"


# --- an unstable run is reported, not a crash -----------------------------------------------


def heavy_profile(tmp_path: Path, ratio: float) -> Path:
    """A 30 t profile made heavier until its per-side ERI is ``ratio`` x the bench inertia.

    Each kg of mass adds R^2 to the total ERI (body term), and a side carries half of it."""
    base_total = eri_breakdown(load_profile("30t")).total
    mass = 30000.0 + (2 * ratio * J_T - base_total) / R**2
    path = write_json(tmp_path / f"heavy{ratio:g}.json", profile_doc(name="heavy", mass_kg=mass))
    side = eri_breakdown(load_profile(str(path))).side
    assert side / J_T == pytest.approx(ratio, rel=1e-9)
    return path


@pytest.mark.parametrize(("ratio", "bench"), [(5.0, "paper"), (4.0, "combined")])
def test_imd_on_a_heavy_vehicle_goes_unstable(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, ratio: float, bench: str
) -> None:
    profile = heavy_profile(tmp_path, ratio)
    out_csv = tmp_path / "unstable.csv"
    code, out, err = run(
        capsys,
        "simulate",
        "--profile",
        str(profile),
        "--cycle",
        "slopes",
        "--controller",
        "imd",
        "--bench",
        bench,
        "--json",
        "--out",
        str(out_csv),
    )
    assert code == 3
    assert err == ""
    summary = strict_json(out)
    assert summary["status"] == "unstable"
    assert summary["controller"] == "imd"
    t_fail = summary["unstable_at_s"]
    assert isinstance(t_fail, float)
    assert 0.0 < t_fail < 100.0
    assert summary["n_samples"] == round(t_fail * 500) + 1 < 50001
    # the CSV stops where the run stopped
    _, table = read_sim_csv(out_csv)
    assert table.shape[0] == summary["n_samples"]
    assert table[-1, 0] == pytest.approx(t_fail)


def test_unstable_run_in_text_mode(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    profile = heavy_profile(tmp_path, 5.0)
    code, out, err = run(
        capsys, "simulate", "--profile", str(profile), "--cycle", "straight", "--controller", "imd"
    )
    assert (code, err) == (3, "")
    assert out.splitlines()[0].startswith("heavy on paper, cycle straight, imd: unstable at t = ")


def test_imd_at_4x_is_still_stable_on_the_ideal_bench(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # docs/physics.md §8.8: with a 1 ms dynamometer lag and no delay the IMD limit is about
    # 4.37 x J_t
    profile = heavy_profile(tmp_path, 4.0)
    code, out, _ = run(
        capsys,
        "simulate",
        "--profile",
        str(profile),
        "--cycle",
        "slopes",
        "--controller",
        "imd",
        "--json",
    )
    assert code == 0
    assert strict_json(out)["status"] == "completed"


# --- ddtv campaign --------------------------------------------------------------------------


def test_campaign_json_has_the_three_table2_groups(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "campaign", "--json")
    assert (code, err) == (0, "")
    groups = strict_json(out)
    assert isinstance(groups, list)
    assert [(g["group"], g["profile"], g["cycle"]) for g in groups] == [
        ("1", "20t", "straight"),
        ("2", "30t", "straight"),
        ("3", "30t", "slopes"),
    ]
    for g in groups:
        assert g["status"] == "completed"
        assert g["bench"] == "paper"
        assert g["n_samples"] == 50001
    assert groups[0]["eri_kg_m2"]["total"] == pytest.approx(1959.29, abs=0.01)
    assert groups[1]["eri_kg_m2"]["total"] == pytest.approx(2777.25, abs=0.01)


def test_campaign_with_a_bad_bench(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    p = tmp_path / "b.json"
    p.write_text("[]", encoding="utf-8")
    assert input_error(capsys, "campaign", "--bench", str(p)) == (
        f"ddtv: error: {p}: (document): must be a JSON object"
    )


# --- ddtv validate-model --------------------------------------------------------------------


def validate(
    capsys: pytest.CaptureFixture[str], recorded: Path, *extra: str
) -> tuple[int, dict[str, Any]]:
    code, out, err = run(
        capsys, "validate-model", "--profile", "30t", "--recorded", str(recorded), "--json", *extra
    )
    assert err == ""
    doc = strict_json(out)
    assert set(doc) == {"status", "left", "right"}
    assert set(doc["left"]) == {"rmse_rad_s", "max_abs_rad_s", "nrmse", "rmse_kmh", "max_abs_kmh"}
    return code, doc


def test_validate_model_on_its_own_simulation(
    capsys: pytest.CaptureFixture[str], slopes_run: tuple[int, dict[str, Any], Path]
) -> None:
    code, doc = validate(capsys, slopes_run[2])
    assert code == 0
    assert doc["status"] == "completed"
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


# --- ddtv coastdown-fit ---------------------------------------------------------------------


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
