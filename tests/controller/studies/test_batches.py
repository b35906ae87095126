"""How a study's variants are cut into Dask tasks: every variant once, in order; about
``TASK_S`` of work a task, smaller towards the end so the workers finish together."""

from __future__ import annotations

from controller.studies.model import study_from_document
from controller.studies.resolve import VariantRun, variant_runs
from controller.studies.runner import MIN_TASK_S, TASK_S, TASKS_PER_WORKER, batches
from controller.studies.runner import variant_cost_s as cost


def grid(per_axis: int) -> list[VariantRun]:
    doc = {
        "name": "cut",
        "base": {"profile": "30t", "cycle": "slopes", "bench": "combined"},
        "vary": [
            {"path": "profile.mass_kg", "range": {"from": 25000, "to": 34000, "steps": per_axis}},
            {"path": "bench.delays.command_samples", "values": list(range(per_axis))},
        ],
    }
    return list(variant_runs(study_from_document("cut", doc), "cut"))


def test_every_variant_once_in_order_and_the_tail_shrinks() -> None:
    runs = grid(30)  # 900 variants of the 100 s cycle
    cut = batches(runs, workers=2)
    assert [r.index for b in cut for r in b] == [r.index for r in runs]
    work = [sum(cost(r) for r in b) for b in cut]
    one = cost(runs[0])
    assert all(w < TASK_S + one for w in work)  # a batch closes once it reaches TASK_S
    assert work[0] >= TASK_S and len(cut[0]) > 10  # long tasks while much remains
    assert work[-1] < work[0] / 4 and work[-1] < MIN_TASK_S + one  # short ones at the end
    assert all(a >= b - 1e-12 for a, b in zip(work[-10:], work[-9:], strict=False))


def test_small_studies_still_give_each_worker_several_tasks() -> None:
    runs = grid(4)  # 16 variants: less than one TASK_S a worker
    cut = batches(runs, workers=2)
    assert len(cut) >= TASKS_PER_WORKER * 2
    assert [r.index for b in cut for r in b] == list(range(16))


def test_a_given_batch_size_is_kept() -> None:
    runs = grid(4)
    assert [len(b) for b in batches(runs, workers=2, batch_size=5)] == [5, 5, 5, 1]
