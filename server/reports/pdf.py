"""PDF reports an engineer can file: one per run, one per campaign (reportlab + PNG figures).

The run report: title and verdict (PASS / FAIL / NO CRITERIA, big), run summary, acceptance
criteria, mu raw and filtered, tracking per side, energy, the Fig. 11-13 figures, the Table 3
style window table, the Section 6.2 model validation, the profile with its ERI breakdown,
the bench and its non-idealities, loop statistics and alarms, and the reproduction record
(all of the run's meta, the bench and profile JSON); an open-loop experiment's run, instead
of the load-emulation sections, its schedule and its command against the reported torque.
The campaign report: a cover with the
schedule, the overall verdict and a table of runs, then one page of key figures per run.

The run's samples are read in one streamed pass (:func:`server.reports.series.collect_series`),
so a 1 h run costs the memory of one chunk plus the decimated curves.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from reportlab.platypus import Flowable, PageBreak  # type: ignore[import-untyped]

from controller.sim.validation import ModelValidation
from controller.vocabulary import EndStatus
from server.reports import figures
from server.reports.csv import summary_value
from server.reports.experiment import collect_experiment
from server.reports.pdf_kit import (
    TEXT_WIDTH,
    build,
    figure,
    gap,
    key_values,
    para,
    pass_cell,
    share_pct,
    sig,
    table,
    text_of,
    verdict_box,
)
from server.reports.pdf_run import experiment_story, run_story, run_verdict
from server.reports.record import CampaignRecord, RunRecord
from server.reports.series import RunSeries, collect_series
from server.reports.steering import collect_steering

CAMPAIGN_FIGURE_WIDTH = 0.85  # of the text width: three figures and a header fit one page


def write_run_pdf(record: RunRecord, path: Path, validation: ModelValidation | None = None) -> None:
    """The run's report at ``path``.

    ``validation`` (from :func:`server.reports.validation.validate_run`) adds the Figs. 14-15
    plot to the model-validation section; without it the numbers of ``record.validation``
    are shown, if any. A run that failed before it started (empty summary, no samples) still
    gives a valid report that says so.
    """
    if record.meta.get("open_loop"):  # an experiment's run: no load emulation to report
        story = experiment_story(record, collect_experiment(record))
    else:
        story = run_story(record, validation, collect_series(record), collect_steering(record))
    run_id = text_of(record.meta.get("run_id"))
    build(
        path,
        story,
        title=f"DDTV Bench run {run_id}",
        footer=f"DDTV Bench run report: run {run_id}",
    )


def write_campaign_pdf(campaign: CampaignRecord, path: Path) -> None:
    """The campaign's report at ``path``: the cover, then one page per run."""
    m = campaign.meta
    name = text_of(m.get("schedule_name"))
    story: list[Flowable] = _cover(campaign)
    for run in campaign.runs:
        story += [PageBreak(), *_run_page(run)]
    build(
        path,
        story,
        title=f"DDTV Bench campaign {name}",
        footer=f"DDTV Bench campaign report: {name} (campaign {text_of(m.get('campaign_id'))})",
    )


def _cover(campaign: CampaignRecord) -> list[Flowable]:
    m = campaign.meta
    runs = campaign.runs
    completed = sum(1 for r in runs if r.meta.get("state") == EndStatus.COMPLETED)
    passed = sum(1 for r in runs if run_verdict(r) is True)
    caption = f"{len(runs)} runs: {completed} completed, {passed} passed all criteria"
    facts = [
        ("schedule", m.get("schedule_name")),
        ("campaign", m.get("campaign_id")),
        ("schedule id", m.get("schedule_id")),
        ("bench", m.get("bench_name")),
        ("pace", m.get("pace")),
        ("created", m.get("created_at")),
    ]
    rows: list[list[Any]] = [
        ["group", "rep.", "run", "profile", "cycle", "state", "µ filtered within ±2 %", "pass"]
    ]
    for r in runs:
        rm = r.meta
        rows.append(
            [
                text_of(rm.get("group_name")),
                text_of(rm.get("repetition")),
                text_of(rm.get("run_id")),
                text_of(rm.get("profile_name")),
                text_of(rm.get("cycle_name")),
                text_of(rm.get("state")),
                share_pct(summary_value(r.summary, ("mu", "filtered", "within_2pct"))),
                pass_cell(run_verdict(r)),
            ]
        )
    return [
        para("DDTV Bench: campaign report", "title"),
        para(f"Schedule {text_of(m.get('schedule_name'))}", "h2"),
        verdict_box(campaign.passed, caption),
        gap(),
        key_values(facts),
        para("Runs", "h1"),
        table(rows, [0.12, 0.07, 0.16, 0.1, 0.14, 0.12, 0.17, 0.12]),
    ]


def _run_page(run: RunRecord) -> list[Flowable]:
    m = run.meta
    head = (
        f"Run {text_of(m.get('run_id'))}: group {text_of(m.get('group_name'))},"
        f" repetition {text_of(m.get('repetition'))}"
    )
    verdict = run_verdict(run)
    s = run.summary
    facts = [
        ("profile, cycle", f"{text_of(m.get('profile_name'))}, {text_of(m.get('cycle_name'))}"),
        ("state, reason", f"{text_of(m.get('state'))}, {text_of(m.get('reason'))}"),
        (
            "µ filtered within ±2 % / ±5 %",
            " / ".join(
                share_pct(summary_value(s, ("mu", "filtered", k)))
                for k in ("within_2pct", "within_5pct")
            ),
        ),
        (
            "tracking RMS left / right",
            " / ".join(
                sig(summary_value(s, ("tracking", side, "rms_kmh")), 4, "km/h")
                for side in ("left", "right")
            ),
        ),
    ]
    out: list[Flowable] = [
        para(head, "h1"),
        table([["verdict", pass_cell(verdict)]], [0.3, 0.7], header=False),
        key_values(facts, 0.3),
    ]
    series = collect_series(run)
    if series.samples == 0:
        return [*out, gap(), para("No samples were recorded: nothing to plot.")]
    return [*out, gap(2), *_key_figures(series)]


def _key_figures(series: RunSeries) -> list[Flowable]:
    w = CAMPAIGN_FIGURE_WIDTH * TEXT_WIDTH
    return [
        # the two-panel speed figure is taller: narrower, so three fit one page
        figure(figures.speed_figure(series), w * 0.86),
        figure(figures.torque_figure(series), w),
        figure(figures.mu_figure(series), w),
    ]
