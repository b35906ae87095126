"""The verification certificate (``server.reports.pdf_certificate``) from a made-up result: a
check not measured, a failed one, each with its verdict and values in the text."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pypdf
import pytest

from server.reports.pdf_certificate import Certificate, error_ratio, write_certificate_pdf

CHECKS = [
    {
        "name": "speed accuracy",
        "measured": 0.004,
        "expected": 0.0,
        "tolerance": 0.02,
        "unit": "m/s",
        "passed": True,
        "detail": "max error at 10, 30, 50 km/h",
    },
    {
        "name": "parasitic loss",
        "measured": 1530.29,
        "expected": 0.0,
        "tolerance": 9.0,
        "unit": "N",
        "passed": False,
        "detail": "coastdown of the bench itself",
    },
    {
        "name": "emulated-vehicle coastdown",
        "measured": math.nan,
        "expected": 0.0,
        "tolerance": 1.0,
        "unit": "x tolerance",
        "passed": False,
        "detail": "not measured: the loop went unstable",
    },
]


def test_error_ratio_is_the_error_over_the_tolerance() -> None:
    assert error_ratio(CHECKS[0]) == pytest.approx(0.2)
    assert error_ratio(CHECKS[1]) == pytest.approx(1530.29 / 9.0)
    assert math.isnan(error_ratio(CHECKS[2]))
    assert math.isnan(error_ratio({"measured": None, "expected": 0.0, "tolerance": 1.0}))
    assert math.isnan(error_ratio({"measured": 1.0, "expected": 0.0, "tolerance": 0.0}))


def test_the_certificate_names_bench_software_and_every_check(tmp_path: Path) -> None:
    cert = Certificate(
        job_id=42,
        bench="rig-7",
        passed=False,
        checks=CHECKS,
        bench_parameters="rig-7-identified",
        model_source="identified 2024-05-01T10:00:00Z by ddtv 9.9.9",
        software_version="9.9.9",
        profile="30t",
        controller="imd",
        daily=False,
        created_by="otto",
        created_at="2024-05-02T08:00:00Z",
        started_at="2024-05-02T08:00:01Z",
        ended_at="2024-05-02T08:00:30Z",
        runs=[101, 102, 103],
        stopped="check 'coastdown': run 103 aborted (limit): shaft speed",
    )
    path = tmp_path / "cert.pdf"
    write_certificate_pdf(cert, path)
    reader = pypdf.PdfReader(path)
    text = re.sub(r"\s+", " ", "\n".join(p.extract_text() for p in reader.pages))
    assert reader.metadata is not None and "rig-7" in str(reader.metadata.title)
    for expected in (
        "Bench verification certificate: rig-7",
        "job 42",
        "Bench parameter set rig-7-identified",
        "identified 2024-05-01T10:00:00Z by ddtv 9.9.9",
        "DDTV Bench 9.9.9",
        "Profile 30t",
        "Controller imd",
        "2024-05-02T08:00:30Z",
        "speed accuracy 0.004 m/s 0 m/s ± 0.02 m/s PASS",
        "parasitic loss 1530 N 0 N ± 9 N FAIL",
        "not measured",
        "1 passed",
        "Runs measured runs 101, 102, 103 on the bench (stored with their data)",
        "Stopped check 'coastdown': run 103 aborted (limit): shaft speed",
    ):
        assert expected in text, expected
    assert re.search(r"emulated-vehicle coastdown not measured .{0,60}FAIL", text)
    # a figure is drawn: the page holds an image
    assert any(page.images for page in reader.pages)
