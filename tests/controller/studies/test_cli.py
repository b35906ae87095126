"""``ddtv study run|report`` through ``controller.studies.cli.main``: exit 2 naming the
entry with nothing run, ``--json``, and the reports."""

from __future__ import annotations

import json
from pathlib import Path

import pypdf
import pytest

from controller.studies.cli import main
from tests.controller.studies.conftest import Cluster

BAD = [
    ("  - {path: profile.mas_kg, values: [1]}\n", "vary[0] (profile.mas_kg)"),
    (
        "  - {path: bench.delays.command_samples, values: [2, 900]}\n",
        "vary[0] (bench.delays.command_samples): value 900",
    ),
    (
        "  - {path: controller, values: [speed-tracking, nonsense]}\n",
        "vary[0] (controller): value 'nonsense'",
    ),
    (
        "  - {path: profile.mass_kg, range: {from: 1, to: 2}}\n",
        "vary[0] (profile.mass_kg): range.steps: required field is missing",
    ),
]


@pytest.mark.parametrize(("entry", "named"), BAD)
def test_bad_entry_exits_2_naming_it_nothing_run(
    entry: str, named: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    study = tmp_path / "s.yaml"
    study.write_text("base: {profile: 20t, cycle: straight}\nvary:\n" + entry)
    assert main(["study", "run", str(study), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"ddtv: error: {study}: {named}"), err
    assert not (tmp_path / "out").exists()


def test_bad_yaml_and_missing_file_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    study = tmp_path / "s.yaml"
    study.write_text("base: [unclosed\n")
    assert main(["study", "run", str(study), "--out", str(tmp_path / "o")]) == 2
    assert "not valid YAML" in capsys.readouterr().err
    assert main(["study", "run", str(tmp_path / "none.yaml"), "--out", str(tmp_path / "o")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["study", "run", str(study), "--out", "o", "--workers", "0"]) == 2


def test_run_json_on_a_scheduler(
    cluster: Cluster, study_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    code = main(
        [
            "study",
            "run",
            str(study_file),
            "--out",
            str(out),
            "--scheduler",
            cluster.address,
            "--json",
            "--no-progress",
        ]
    )
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["n_variants"] == 12 and doc["statuses"] == {"completed": 12}
    assert doc["cluster"] == cluster.address and (out / "results.parquet").is_file()


def test_reports_html_and_pdf(local_run: Path, tmp_path: Path) -> None:
    html, pdf = tmp_path / "r.html", tmp_path / "r.pdf"
    assert main(["study", "report", str(local_run), "--out", str(html)]) == 0
    assert main(["study", "report", str(local_run), "--out", str(pdf)]) == 0
    page = html.read_text()
    assert "which parameter moves filtered mu most" in page and "Plotly.newPlot" in page
    assert page.count("<tr>") == 1 + 3 + 1 + 12  # ranking header + 3, table header + 12
    text = "".join(p.extract_text() for p in pypdf.PdfReader(pdf).pages)
    for path in ("profile.mass_kg", "bench.delays.command_samples", "true_inertia_factor"):
        assert path in text
    assert main(["study", "report", str(tmp_path), "--out", str(pdf)]) == 2
    assert main(["study", "report", str(local_run), "--out", str(tmp_path / "r.txt")]) == 2


def test_resume_refuses_another_study(
    local_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "study.json").write_bytes((local_run / "study.json").read_bytes())
    other = tmp_path / "other.yaml"
    other.write_text(
        "base: {profile: 20t, cycle: straight}\nvary:\n  - {path: cycle, values: [straight]}\n"
    )
    assert main(["study", "run", str(other), "--out", str(out), "--resume"]) == 2
    assert "not the study stored in" in capsys.readouterr().err
    assert main(["study", "run", str(other), "--out", str(out)]) == 2
    assert "give --resume or another --out" in capsys.readouterr().err
