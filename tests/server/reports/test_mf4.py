"""MDF 4 export: every column a channel that reads back exactly, with its unit and meta."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from asammdf import MDF

from server.reports.columns import unit_of
from server.reports.mf4 import write_run_mf4
from server.reports.record import FloatArray, RunRecord


@pytest.fixture(scope="module")
def mf4_file(
    combined_run: tuple[RunRecord, FloatArray], tmp_path_factory: pytest.TempPathFactory
) -> Path:
    path = tmp_path_factory.mktemp("mf4") / "run.mf4"
    write_run_mf4(combined_run[0], path)
    return path


def test_every_channel_reads_back_exactly(
    mf4_file: Path, combined_run: tuple[RunRecord, FloatArray]
) -> None:
    record, data = combined_run
    with MDF(mf4_file) as mdf:
        assert mdf.version == "4.10"
        names = {name for name in mdf.channels_db if not name.startswith("$")}
        assert names == set(record.columns)
        for i, name in enumerate(record.columns):
            sig = mdf.get(name)
            np.testing.assert_array_equal(sig.samples, data[:, i], err_msg=name)
            np.testing.assert_array_equal(sig.timestamps, data[:, 0], err_msg=name)
            assert sig.unit == unit_of(name), name


def test_time_master_is_t_s(mf4_file: Path) -> None:
    with MDF(mf4_file) as mdf:
        group, index = mdf.channels_db["t_s"][0]
        assert mdf.masters_db[group] == index
        assert mdf.get("t_s").unit == "s"


def test_compressed(mf4_file: Path, combined_run: tuple[RunRecord, FloatArray]) -> None:
    raw_bytes = combined_run[1].nbytes
    assert mf4_file.stat().st_size < 0.8 * raw_bytes


def test_meta_in_the_header_and_json_attachments(
    mf4_file: Path, combined_run: tuple[RunRecord, FloatArray]
) -> None:
    record = combined_run[0]
    with MDF(mf4_file) as mdf:
        comment = mdf.header.comment
        assert f'<e name="run_id">{record.meta["run_id"]}</e>' in comment
        assert f'<e name="cycle_sha256">{"ab" * 32}</e>' in comment
        title, doc = mdf.header.description.split("\n", 1)
        assert title == f"DDTV Bench run {record.meta['run_id']}: completed"
        assert json.loads(doc) == record.meta
        assert mdf.header.start_time.isoformat().startswith("2026-01-02T03:04:06")
        files = {}
        for i in range(len(mdf.attachments)):
            data, name, _md5 = mdf.extract_attachment(i)
            assert not isinstance(data, str)
            files[Path(name).name] = json.loads(bytes(data))
    assert files["bench.json"] == record.bench
    assert files["profile.json"] == record.profile
    assert files["summary.json"]["mu"] == record.summary["mu"]


def test_run_without_samples_is_a_valid_file(failed_run: RunRecord, tmp_path: Path) -> None:
    path = tmp_path / "failed.mf4"
    write_run_mf4(failed_run, path)
    with MDF(path) as mdf:
        assert mdf.get("T_d_meas_l_Nm").samples.size == 0
        assert "worker_lost" in mdf.header.comment


def test_needs_a_time_column(failed_run: RunRecord, tmp_path: Path) -> None:
    no_time = dataclasses.replace(failed_run, columns=("a_Nm",))
    with pytest.raises(ValueError, match="t_s"):
        write_run_mf4(no_time, tmp_path / "x.mf4")
