"""Studies on Dask: the same rows on a local cluster and on scheduler + worker processes,
rows equal to ``ddtv simulate --json``, a worker killed mid-study, and ``--resume``."""

from __future__ import annotations

import contextlib
import io
import json
import os
import random
import shutil
import signal
import time
from pathlib import Path

import pyarrow as pa  # type: ignore[import-untyped]
import pyarrow.parquet as pq  # type: ignore[import-untyped]
import pytest

from controller.cli import main as ddtv
from controller.data.errors import InputError
from controller.studies.cli import load_study
from controller.studies.resolve import variant_runs
from controller.studies.runner import run_study
from controller.studies.store import PARTS, RESULTS, STUDY_JSON
from controller.studies.variant import SUMMARY_COLUMNS, summary_value
from tests.controller.studies.conftest import Cluster

N_VARIANTS = 12


def comparable(table: pa.Table) -> pa.Table:
    """All but the run time, which is the only column that differs run to run."""
    return table.drop_columns(["run_time_s"])


def test_local_cluster_runs_every_variant_once(local_run: Path) -> None:
    table = pq.read_table(local_run / RESULTS)
    assert table.column("variant").to_pylist() == list(range(N_VARIANTS))
    assert set(table.column("status").to_pylist()) == {"completed"}
    assert table.column_names[:4] == [
        "variant",
        "profile.mass_kg",
        "bench.delays.command_samples",
        "bench.nonideal.true_inertia_factor",
    ]
    meta = json.loads((local_run / STUDY_JSON).read_text())
    assert meta["state"] == "finished" and meta["seeds"] == {"study": 3, "bench": [0]}
    assert meta["study"]["name"] == "small" and meta["software_version"]
    assert meta["machine"]["cpu_count"] and not (local_run / PARTS).exists()


def test_three_random_rows_equal_ddtv_simulate_json(
    local_run: Path, study_file: Path, tmp_path: Path
) -> None:
    rows = pq.read_table(local_run / RESULTS).to_pylist()
    runs = variant_runs(load_study(str(study_file)))
    for k in random.Random(21).sample(range(N_VARIANTS), 3):
        run = runs[k]
        (tmp_path / "p.json").write_text(json.dumps(run.profile))
        (tmp_path / "b.json").write_text(json.dumps(run.bench))
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            code = ddtv(
                [
                    "simulate",
                    "--profile",
                    str(tmp_path / "p.json"),
                    "--bench",
                    str(tmp_path / "b.json"),
                    "--cycle",
                    run.cycle,
                    "--json",
                ]
            )
        assert code == 0
        doc = json.loads(out.getvalue())
        for column, _ in SUMMARY_COLUMNS:
            assert rows[k][column] == summary_value(doc, column), (k, column)
        assert rows[k]["bench.delays.command_samples"] == doc_delay(tmp_path / "b.json")


def doc_delay(bench: Path) -> int:
    return int(json.loads(bench.read_text())["delays"]["command_samples"])


def test_scheduler_and_two_workers_give_the_local_rows(
    cluster: Cluster, local_run: Path, study_file: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    outcome = run_study(
        load_study(str(study_file)),
        out,
        scheduler=cluster.address,
        batch_size=3,
        show_progress=False,
    )
    assert outcome.workers >= 2 and outcome.tasks == 4
    assert comparable(pq.read_table(out / RESULTS)).equals(
        comparable(pq.read_table(local_run / RESULTS))
    )


def test_a_worker_killed_mid_study_every_variant_once(
    cluster: Cluster, local_run: Path, study_file: Path, tmp_path: Path
) -> None:
    from distributed import Client

    victim = cluster.add_worker("victim")
    killed_busy: list[int] = []
    with Client(cluster.address, timeout="30s") as watcher:
        watcher.wait_for_workers(3, timeout=60)
        (address,) = (
            a for a, w in watcher.scheduler_info()["workers"].items() if w["name"] == "victim"
        )

        def kill_when_busy(done: int, total: int) -> None:
            """Kill the third worker while it runs a task, once."""
            if killed_busy:
                return
            deadline = time.monotonic() + 20
            while not watcher.processing([address])[address] and time.monotonic() < deadline:
                time.sleep(0.01)
            busy = len(watcher.processing([address])[address])
            os.killpg(victim.pid, signal.SIGKILL)
            killed_busy.append(busy)

        out = tmp_path / "out"
        run_study(
            load_study(str(study_file)),
            out,
            scheduler=cluster.address,
            batch_size=1,
            show_progress=False,
            on_batch=kill_when_busy,
        )
    victim.wait(timeout=10)
    assert killed_busy and killed_busy[0] >= 1
    table = pq.read_table(out / RESULTS)
    assert table.column("variant").to_pylist() == list(range(N_VARIANTS))
    assert comparable(table).equals(comparable(pq.read_table(local_run / RESULTS)))


def test_resume_runs_only_what_is_not_stored(
    cluster: Cluster, local_run: Path, study_file: Path, tmp_path: Path
) -> None:
    study = load_study(str(study_file))
    out = tmp_path / "out"
    (out / PARTS).mkdir(parents=True)
    shutil.copy(local_run / STUDY_JSON, out / STUDY_JSON)
    stored = pq.read_table(local_run / RESULTS)
    pq.write_table(stored.slice(0, 5), out / PARTS / "part-00000000.parquet")
    with pytest.raises(InputError, match="--resume"):
        run_study(study, out, scheduler=cluster.address, show_progress=False)
    outcome = run_study(study, out, scheduler=cluster.address, resume=True, show_progress=False)
    assert (outcome.n_run, outcome.n_skipped) == (N_VARIANTS - 5, 5)
    table = pq.read_table(out / RESULTS)
    assert comparable(table).equals(comparable(stored))
    assert table.column("run_time_s").to_pylist()[:5] == stored.column("run_time_s").to_pylist()[:5]
    again = run_study(study, out, scheduler=cluster.address, resume=True, show_progress=False)
    assert again.n_run == 0 and again.tasks == 0
