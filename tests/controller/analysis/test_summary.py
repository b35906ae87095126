"""The analysis summary of a run: structure, JSON-readiness and hand checks from the rows."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from controller.analysis.summary import summarise
from controller.analysis.windows import TABLE3_PAPER, TABLE3_WINDOWS_S
from controller.data.builtin import load_bench, load_cycle, load_profile
from controller.data.cycle import validate_cycle
from controller.sim.run import COL, SimRun, simulate

FloatArray = npt.NDArray[np.float64]

R_M = 0.286
H = 0.002
# road load only, m g R (f cos theta + sin theta), 30 t (docs/physics.md §11)
NOTES9_NM = (10_069.6, 15_881.7, 21_616.4, 25_849.8, 30_012.4, 32_742.5)


@dataclass(frozen=True)
class Run:
    run: SimRun
    rows: FloatArray
    summary: dict[str, Any]


def _run(bench: str, cycle_name: str | None = None, **cycle: FloatArray) -> Run:
    chunks: list[FloatArray] = []
    c = load_cycle(cycle_name) if cycle_name else validate_cycle("synthetic", dict(cycle))
    run = simulate(load_profile("30t"), load_bench(bench), c, sink=chunks.append)
    return Run(run, np.vstack(chunks), summarise(run))


@pytest.fixture(scope="module")
def slopes() -> Run:
    return _run("paper", "slopes")


@pytest.fixture(scope="module")
def noisy() -> Run:
    return _run("combined", "slopes")


@pytest.fixture(scope="module")
def downhill() -> Run:
    n = 2501  # 5 s at 12 km/h down a 10 deg slope
    t = np.arange(n, dtype=np.float64) * H
    return _run("paper", t_s=t, slope_deg=np.full(n, -10.0), v_target_kmh=np.full(n, 12.0))


def _clean(doc: Any) -> Any:
    """NaN -> None, as the CLI does; anything not plain JSON data is an error here."""
    if isinstance(doc, dict):
        assert all(isinstance(k, str) for k in doc)
        return {k: _clean(v) for k, v in doc.items()}
    if isinstance(doc, list):
        return [_clean(v) for v in doc]
    if isinstance(doc, float):
        return None if math.isnan(doc) else doc
    assert doc is None or isinstance(doc, str | int | bool), type(doc)
    return doc


def _hand_energy_kwh(rows: FloatArray) -> dict[str, float]:
    out = {}
    for side in ("l", "r"):
        p = rows[:, COL[f"T_d_{side}_Nm"]] * rows[:, COL[f"omega_act_{side}_rad_s"]]
        out[f"drive_{side}_kwh"] = float(p[p > 0].sum()) * H / 3.6e6
        out[f"regen_{side}_kwh"] = float(-p[p < 0].sum()) * H / 3.6e6
    return out


def test_top_level_keys_and_identity(slopes: Run) -> None:
    s = slopes.summary
    assert set(s) >= {
        "software_version",
        "status",
        "unstable_at_s",
        "profile",
        "bench",
        "cycle",
        "cycle_sha256",
        "controller",
        "seed",
        "sample_rate_hz",
        "n_samples",
        "duration_s",
        "eri_kg_m2",
        "mu",
        "tracking",
        "windows",
        "energy_kwh",
    }
    assert s["status"] == "completed"
    assert s["unstable_at_s"] is None
    assert (s["profile"], s["bench"], s["cycle"]) == ("30t", "paper", "slopes")
    assert s["controller"] == "speed-tracking"
    assert s["sample_rate_hz"] == 500.0
    assert s["n_samples"] == 50_001 == slopes.rows.shape[0]
    assert s["duration_s"] == pytest.approx(100.0)
    assert len(s["cycle_sha256"]) == 64


def test_summary_is_strict_json_after_nan_cleaning(slopes: Run) -> None:
    text = json.dumps(_clean(slopes.summary), allow_nan=False)
    back = json.loads(text)
    assert back["mu"]["raw"]["n_included"] == slopes.summary["mu"]["raw"]["n_included"]


def test_summary_with_everything_excluded_is_still_json(slopes: Run) -> None:
    s = summarise(slopes.run, exclusion_nm=1e9)
    assert s["mu"]["exclusion_nm"] == 1e9
    assert s["mu"]["raw"]["n_included"] == 0
    assert s["mu"]["raw"]["n_excluded"] == 50_001
    assert math.isnan(s["mu"]["raw"]["rms_pct"])
    assert math.isnan(s["mu"]["noise"]["high_frequency_share"])
    doc = json.loads(json.dumps(_clean(s), allow_nan=False))
    assert doc["mu"]["filtered"]["mean_pct"] is None


def test_mu_structure(slopes: Run) -> None:
    mu = slopes.summary["mu"]
    assert mu["exclusion_nm"] == 1000.0
    assert "5 Hz" in mu["filter"]
    assert "zero phase" in mu["filter"]
    stat_keys = {
        "n_included",
        "n_excluded",
        "within_2pct",
        "within_5pct",
        "mean_pct",
        "rms_pct",
        "max_abs_pct",
    }
    for name in ("raw", "filtered"):
        assert set(mu[name]) == stat_keys
        assert mu[name]["n_included"] + mu[name]["n_excluded"] == 50_001
    assert set(mu["noise"]) == {
        "torque_noise_nm",
        "raw_rms_pct",
        "high_frequency_rms_pct",
        "high_frequency_share",
        "sensor_noise_expected_rms_pct",
    }
    assert mu["noise"]["torque_noise_nm"] == 0.0
    assert mu["noise"]["sensor_noise_expected_rms_pct"] == 0.0


def test_raw_mu_stats_from_the_rows(slopes: Run) -> None:
    rows = slopes.rows
    t_ref = rows[:, COL["T_ref_total_Nm"]]
    t_act = rows[:, COL["T_d_meas_l_Nm"]] + rows[:, COL["T_d_meas_r_Nm"]]
    keep = np.abs(t_ref) >= 1000.0
    mu = (t_ref[keep] - t_act[keep]) / t_ref[keep] * 100.0
    raw = slopes.summary["mu"]["raw"]
    assert raw["n_included"] == int(keep.sum())
    assert raw["within_2pct"] == pytest.approx(float(np.mean(np.abs(mu) <= 2.0)))
    assert raw["within_5pct"] == pytest.approx(float(np.mean(np.abs(mu) <= 5.0)))
    assert raw["rms_pct"] == pytest.approx(math.sqrt(float(np.mean(mu**2))), rel=1e-9)
    assert raw["max_abs_pct"] == pytest.approx(float(np.max(np.abs(mu))), rel=1e-9)
    # the paper's claim for its bench: mostly within 2 %, almost all within 5 %
    assert raw["within_2pct"] > 0.9
    assert slopes.summary["mu"]["filtered"]["within_5pct"] > 0.99


def test_noise_expectation_of_the_combined_bench(noisy: Run) -> None:
    noise = noisy.summary["mu"]["noise"]
    assert noise["torque_noise_nm"] == 50.0
    t_ref = noisy.rows[:, COL["T_ref_total_Nm"]]
    t_ref = t_ref[np.abs(t_ref) >= 1000.0]
    expect = 100.0 * math.sqrt(2.0) * 50.0 * math.sqrt(float(np.mean(1.0 / t_ref**2)))
    assert noise["sensor_noise_expected_rms_pct"] == pytest.approx(expect, rel=1e-6)
    # white sensor noise dominates the raw scatter, and the filter removes it
    assert noise["high_frequency_share"] > 0.8
    assert noise["raw_rms_pct"] >= expect * 0.9
    assert noisy.summary["mu"]["filtered"]["rms_pct"] < noise["raw_rms_pct"]


def test_tracking_from_the_rows(slopes: Run) -> None:
    tr = slopes.summary["tracking"]
    assert set(tr) == {"left", "right"}
    ref = slopes.rows[:, COL["omega_ref_rad_s"]]
    for side, col in (("left", "omega_act_l_rad_s"), ("right", "omega_act_r_rad_s")):
        assert set(tr[side]) == {"rms_kmh", "max_abs_kmh", "lag_ms"}
        err_kmh = (slopes.rows[:, COL[col]] - ref) * R_M * 3.6
        assert tr[side]["rms_kmh"] == pytest.approx(math.sqrt(float(np.mean(err_kmh**2))), rel=1e-9)
        assert tr[side]["max_abs_kmh"] == pytest.approx(float(np.max(np.abs(err_kmh))), rel=1e-9)
        assert 0.0 <= tr[side]["lag_ms"] <= 200.0


def test_windows_of_the_slopes_cycle(slopes: Run) -> None:
    win = slopes.summary["windows"]
    assert len(win) == 6
    rows = slopes.rows
    t = rows[:, COL["t_s"]]
    for w, (start, end), (deg, paper_ref, _), notes in zip(
        win, TABLE3_WINDOWS_S, TABLE3_PAPER, NOTES9_NM, strict=True
    ):
        assert (w["start_s"], w["end_s"]) == (start, end)
        assert w["slope_deg"] == pytest.approx(deg, abs=1e-9)
        assert w["road_load_only_nm"] == pytest.approx(notes, abs=0.1)
        sel = (t >= start) & (t < end)
        assert int(sel.sum()) == 500
        ref = float(np.mean(rows[sel, COL["T_ref_total_Nm"]]))
        act = float(np.mean(rows[sel, COL["T_act_total_Nm"]]))
        assert w["reference_load_nm"] == pytest.approx(ref, rel=1e-12)
        assert w["actual_load_nm"] == pytest.approx(act, rel=1e-12)
        assert w["error_pct"] == pytest.approx((ref - act) / ref * 100.0, abs=1e-9)
        # Table 3: the simulated reference load is within 2 % of the printed one, and the
        # window's emulation error below the paper's 2 %
        assert abs(w["reference_load_nm"] - paper_ref) / paper_ref < 0.02
        assert abs(w["error_pct"]) < 2.0


def test_custom_windows_and_windows_outside_the_run(slopes: Run) -> None:
    s = summarise(slopes.run, windows=[(10.0, 10.5), (500.0, 501.0)])
    assert len(s["windows"]) == 1
    assert (s["windows"][0]["start_s"], s["windows"][0]["end_s"]) == (10.0, 10.5)


def test_short_run_keeps_only_windows_it_covers(downhill: Run) -> None:
    win = downhill.summary["windows"]
    assert [(w["start_s"], w["end_s"]) for w in win] == [(3.0, 4.0)]
    assert win[0]["slope_deg"] == pytest.approx(-10.0)
    # downhill: gravity drives, the road load is negative: m g R (f cos - sin)
    th = math.radians(-10.0)
    hand = 30_000 * 9.81 * R_M * (0.05 * math.cos(th) + math.sin(th))
    assert win[0]["road_load_only_nm"] == pytest.approx(hand, rel=1e-12)
    assert win[0]["reference_load_nm"] < 0


def test_energy_is_the_integral_of_drive_power(slopes: Run) -> None:
    e = slopes.summary["energy_kwh"]
    assert set(e) == {"drive_l_kwh", "drive_r_kwh", "regen_l_kwh", "regen_r_kwh"}
    hand = _hand_energy_kwh(slopes.rows)
    for key, value in hand.items():
        assert e[key] == pytest.approx(value, rel=1e-9, abs=1e-12)
    # uphill all the way: only driving, no regeneration
    assert e["drive_l_kwh"] > 1.0
    assert e["regen_l_kwh"] == 0.0
    assert e["regen_r_kwh"] == 0.0
    # order of magnitude from physics: m g h of the climb is a lower bound on the drive energy
    v = slopes.rows[:, COL["omega_act_l_rad_s"]] * R_M
    climb_m = float(np.sum(v * np.sin(np.radians(slopes.rows[:, COL["slope_deg"]])))) * H
    mgh_kwh = 30_000 * 9.81 * climb_m / 3.6e6
    assert e["drive_l_kwh"] + e["drive_r_kwh"] > mgh_kwh


def test_energy_downhill_is_regeneration(downhill: Run) -> None:
    e = downhill.summary["energy_kwh"]
    hand = _hand_energy_kwh(downhill.rows)
    for key, value in hand.items():
        assert e[key] == pytest.approx(value, rel=1e-9, abs=1e-12)
    assert e["drive_l_kwh"] == 0.0
    assert e["regen_l_kwh"] > 0.0
    assert e["regen_l_kwh"] == pytest.approx(e["regen_r_kwh"], rel=1e-9)
