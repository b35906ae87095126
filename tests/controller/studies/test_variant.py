"""One variant's row, in process: on a soft terrain it equals ``ddtv simulate --terrain``."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

from controller.cli import main as ddtv
from controller.studies.model import study_from_document
from controller.studies.resolve import variant_runs
from controller.studies.variant import SUMMARY_COLUMNS, run_variant, summary_value


def test_a_terrain_variant_equals_ddtv_simulate(study_file: Path, tmp_path: Path) -> None:
    cycle = str(study_file.with_name("short.csv"))
    study = study_from_document(
        "s",
        {
            "base": {"profile": "20t", "cycle": cycle, "terrain": "dry-sand"},
            "vary": [{"path": "profile.mass_kg", "values": [21000]}],
        },
    )
    (run,) = variant_runs(study)
    row = run_variant(run)
    (tmp_path / "p.json").write_text(json.dumps(run.profile))
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        ddtv(["simulate", "--profile", str(tmp_path / "p.json"), "--cycle", cycle,
              "--terrain", "dry-sand", "--json"])  # fmt: skip
    doc = json.loads(out.getvalue())
    assert row["status"] == doc["status"] and row["error"] is None
    for column, _ in SUMMARY_COLUMNS:
        assert row[column] == summary_value(doc, column), column
    hard = run_variant(
        variant_runs(
            study.model_copy(update={"base": study.base.model_copy(update={"terrain": None})})
        )[0]
    )
    assert hard["mu.filtered.rms_pct"] != row["mu.filtered.rms_pct"]
