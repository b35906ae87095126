"""``ddtv campaign``: the paper's Table 2 groups in one command."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.controller.cli.helpers import input_error, run, strict_json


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
