"""PDF reports: parsed back with pypdf, the numbers an engineer files are in the text."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import pypdf
import pytest

from controller.data.bench import BenchConfig
from controller.data.profile import PHYSICAL_ROAD_LOAD, VehicleProfile
from controller.procedures.experiments import PARASITIC
from controller.sim.validation import ModelValidation
from server.reports.pdf import write_campaign_pdf, write_run_pdf
from server.reports.record import CampaignRecord, FloatArray, RunRecord
from server.reports.validation import validate_run
from tests.server.reports.builders import experiment_record, simulated_record


def pdf_text(path: Path) -> tuple[str, int]:
    reader = pypdf.PdfReader(path)
    text = "\n".join(page.extract_text() for page in reader.pages)
    return text, len(reader.pages)


def flat(text: str) -> str:
    """Whitespace-insensitive: table cells and wrapped lines come back with any spacing."""
    return re.sub(r"\s+", " ", text)


@pytest.fixture(scope="module")
def ideal_validation(
    p30: VehicleProfile, ideal_bench: BenchConfig, ideal_run: tuple[RunRecord, FloatArray]
) -> ModelValidation:
    record = ideal_run[0]
    return validate_run(p30, ideal_bench, record.chunks, record.columns)


@pytest.fixture(scope="module")
def ideal_pdf(
    ideal_run: tuple[RunRecord, FloatArray],
    ideal_validation: ModelValidation,
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[str, int]:
    path = tmp_path_factory.mktemp("pdf") / "run.pdf"
    write_run_pdf(ideal_run[0], path, ideal_validation)
    return pdf_text(path)


def test_run_report_verdict_identity_and_eri(
    ideal_pdf: tuple[str, int], ideal_run: tuple[RunRecord, FloatArray]
) -> None:
    text, pages = ideal_pdf
    record = ideal_run[0]
    assert record.passed is True
    assert text.startswith("DDTV Bench: run report")
    assert "\nPASS\n" in text and "FAIL" not in text
    assert record.meta["run_id"] in text
    assert "2777.25" in text  # ERI total of the 30 t profile, kg m^2
    assert "1388.63" in text  # per side
    assert f"page 1 of {pages}" in text and f"page {pages} of {pages}" in text


def test_run_report_tables(
    ideal_pdf: tuple[str, int], ideal_run: tuple[RunRecord, FloatArray]
) -> None:
    text = flat(ideal_pdf[0])
    s = ideal_run[0].summary
    assert len(s["windows"]) == 3
    for w in s["windows"]:
        row = " ".join(
            [
                f"{w['start_s']:.2f}",
                f"{w['end_s']:.2f}",
                f"{w['slope_deg']:.2f}",
                f"{w['reference_load_nm']:.2f}",
                f"{w['actual_load_nm']:.2f}",
                f"{w['error_pct']:.3f}",
                f"{w['road_load_only_nm']:.2f}",
            ]
        )
        assert row in text
    filtered = s["mu"]["filtered"]
    assert f"{100 * filtered['within_2pct']:.2f} %" in text
    assert f"{filtered['rms_pct']:.3f} %" in text
    assert f"{s['tracking']['left']['rms_kmh']:.4g} km/h" in text
    assert f"{s['energy_kwh']['drive_r_kwh']:.4f} kWh" in text
    assert "mu.filtered.within_2pct >= 0.5" in text


def test_run_report_validation_and_reproduction(
    ideal_pdf: tuple[str, int],
    ideal_run: tuple[RunRecord, FloatArray],
    ideal_validation: ModelValidation,
) -> None:
    text = flat(ideal_pdf[0])
    assert "Model validation (Section 6.2)" in text
    assert f"left {ideal_validation.left.rmse_rad_s:.4g}" in text
    assert f"{ideal_validation.right.nrmse:.4g}" in text
    meta = ideal_run[0].meta
    assert "Reproduction record" in text
    for key in ("cycle_sha256", "worker_software_version", "created_at", "seed"):
        assert key in text
    assert meta["cycle_sha256"] in text and meta["worker_software_version"] in text
    assert '"true_inertia_factor": 1.0' in text  # the bench JSON
    assert '"drive_wheel_radius_m": 0.286' in text  # the profile JSON


def test_run_report_with_stored_validation_numbers_only(
    combined_run: tuple[RunRecord, FloatArray],
    p30: VehicleProfile,
    combined_bench: BenchConfig,
    tmp_path: Path,
) -> None:
    record = combined_run[0]
    v = validate_run(p30, combined_bench, record.chunks, record.columns)
    stored = dataclasses.replace(
        record,
        validation=v.as_dict(),
        alarms=[
            {
                "k": 700,
                "t_s": 1.4,
                "quantity": "tracking_error_rad_s",
                "level": "warn",
                "value": 0.61,
                "threshold": 0.5,
            }
        ],
    )
    path = tmp_path / "combined.pdf"
    write_run_pdf(stored, path)
    text = flat(pdf_text(path)[0])
    assert "\nFAIL" in pdf_text(path)[0]
    assert "figure not redrawn here" in text
    assert f"right {v.right.rmse_rad_s:.4g} {v.right.rmse_kmh:.4g}" in text
    assert "tracking_error_rad_s warn 0.61 0.5" in text
    assert "torque-sensor noise (sigma) 50 N·m" in text


def test_failed_run_report_says_why(failed_run: RunRecord, tmp_path: Path) -> None:
    path = tmp_path / "failed.pdf"
    write_run_pdf(failed_run, path)
    raw, pages = pdf_text(path)
    text = flat(raw)
    assert pages >= 2
    assert "\nFAIL\n" in raw
    assert "state: failed; reason: worker_lost" in text
    assert "<no data> & no summary" in text  # escaped, not taken as markup
    assert "not available: the run has no analysis (state failed, worker_lost)" in text
    assert "No samples were recorded" in text
    assert "2777.25" in text  # ERI from the profile, the summary has none
    assert "n/a (no value)" in text


def test_run_report_of_a_profile_with_coastdown_coefficients_lists_them(
    p30: VehicleProfile, ideal_bench: BenchConfig, tmp_path: Path
) -> None:
    """A profile with ``road_load`` and without the physical road-load fields: the setup page
    gives A, B, C, and the physical fields as not given."""
    doc = {k: v for k, v in p30.model_dump().items() if k not in PHYSICAL_ROAD_LOAD}
    doc["road_load"] = {"a_n": 14715.0, "b_n_s_m": 12.5, "c_n_s2_m2": 2.9524}
    record, _ = simulated_record(VehicleProfile.model_validate(doc), ideal_bench)
    path = tmp_path / "coastdown.pdf"
    write_run_pdf(record, path)
    text = flat(pdf_text(path)[0])
    assert "road load F = A + B v + C v² (used instead of f, C_D A)" in text
    assert "A 14715 N, B 12.5 N·s/m, C 2.9524 N·s²/m²" in text
    assert "rolling resistance f n/a" in text


def test_campaign_report(
    combined_run: tuple[RunRecord, FloatArray],
    ideal_run: tuple[RunRecord, FloatArray],
    failed_run: RunRecord,
    tmp_path: Path,
) -> None:
    runs = [
        dataclasses.replace(
            r, meta={**r.meta, "schedule_name": "table2", "group_name": g, "repetition": rep}
        )
        for r, g, rep in (
            (ideal_run[0], "g-30t", 1),
            (combined_run[0], "g-30t", 2),
            (failed_run, "g-fail", 1),
        )
    ]
    campaign = CampaignRecord(
        {"campaign_id": "camp-7", "schedule_name": "table2", "pace": "fast"}, runs
    )
    path = tmp_path / "campaign.pdf"
    write_campaign_pdf(campaign, path)
    raw, pages = pdf_text(path)
    text = flat(raw)
    assert pages >= 1 + len(runs)
    cover = flat(pypdf.PdfReader(path).pages[0].extract_text())
    assert "DDTV Bench: campaign report" in cover and "Schedule table2" in cover
    assert "3 runs: 2 completed, 1 passed all criteria" in cover
    assert "\nFAIL\n" in raw  # one run failed: the campaign fails
    within = ideal_run[0].summary["mu"]["filtered"]["within_2pct"]
    assert (
        f"g-30t 1 {runs[0].meta['run_id']} 30t short completed {100 * within:.2f} % PASS" in cover
    )
    assert f"g-fail 1 {failed_run.meta['run_id']} 30t short failed n/a FAIL" in cover
    for run in runs:
        assert f"Run {run.meta['run_id']}: group" in text
    assert "camp-7" in text


def test_campaign_of_passing_runs_passes(
    ideal_run: tuple[RunRecord, FloatArray], tmp_path: Path
) -> None:
    campaign = CampaignRecord({"schedule_name": "one"}, [ideal_run[0], ideal_run[0]])
    path = tmp_path / "pass.pdf"
    write_campaign_pdf(campaign, path)
    raw, pages = pdf_text(path)
    assert pages == 3
    assert "\nPASS\n" in raw and "FAIL" not in raw


def test_an_open_loop_experiment_run_reports_its_schedule_command_and_reported_torque(
    p30: VehicleProfile, ideal_bench: BenchConfig, tmp_path: Path
) -> None:
    """The parasitic-loss check's open-loop run on the ideal bench: the report is about the
    experiment (schedule, command against reported torque, shaft speed), with none of the
    load-emulation sections (no load was emulated)."""
    record, _ = experiment_record(p30, ideal_bench, PARASITIC)
    path = tmp_path / "experiment.pdf"
    write_run_pdf(record, path)
    raw, pages = pdf_text(path)
    text = flat(raw)
    assert "Open-loop experiment: parasitic" in text
    assert "experiment parasitic (open loop)" in text
    assert "spun up, then the dynamometer torque off: the parasitic-loss check" in text
    # the schedule: 3 s at -8000 N m, then 20 s with the torque off
    assert "1 0.0 s 3.0 s -8000 N·m" in text
    assert "2 3.0 s 20.0 s 0 N·m" in text
    for absent in ("Load emulation error", "Speed tracking", "Acceptance criteria", "Fig. 11"):
        assert absent not in text, absent
    peaks = re.search(
        r"left (\S+) N·m (\S+) N·m (\S+) rad/s right (\S+) N·m (\S+) N·m (\S+) rad/s", text
    )
    assert peaks is not None, text
    left = [float(v) for v in peaks.groups()[:3]]
    assert left[0] == 8000.0
    assert left[1] == pytest.approx(8000.0, rel=1e-3)  # the 1 ms lag settles within 3 s
    # the shaft after 3 s at 8000 N m against the paper bench's J = 491.10 + 42.60 + 7.95
    # kg m^2 and B = 27 N m s/rad: omega = T / B (1 - exp(-B t / J)), its peak
    j, b = 491.10 + 42.60 + 7.95, 27.0
    assert left[2] == pytest.approx(8000.0 / b * (1.0 - math.exp(-b * 3.0 / j)), rel=5e-3)
    assert [float(v) for v in peaks.groups()[3:]] == left  # both sides the same schedule
    reader = pypdf.PdfReader(path)
    assert sum(len(page.images) for page in reader.pages) == 1  # the experiment's figure
    assert pages >= 2
