"""summary.json's table of keys (:mod:`aerobat.summary`) and every stage's outcome: an outcome
round trip, a result of the shapes before outcomes never read as ok (and an old record
recomputed on resume), a skipped stage reported with its reason, a failed stage with its
message, every key the pipeline writes in the table, the report reading only listed keys."""

from __future__ import annotations

import json
from dataclasses import asdict, replace
from pathlib import Path

import pytest

from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat.outcome import Outcome, Status
from aerobat.pipeline import QUICK, RESULTS_FORMAT, Budgets, _Run, pipeline_stages
from aerobat.report import _disturbance, _stages, render_report
from aerobat.stages import FORMAT_VERSION, run_stages, stage_keys
from aerobat.summary import (
    SUMMARY,
    SummaryKeyError,
    failed,
    ok,
    outcome_of,
    skipped,
    summary_reference,
    summary_view,
    unlisted_keys,
)

ROOT = Path(__file__).resolve().parents[1]
DESIGN = "d" * 64


def stages_of(design: str, budgets: Budgets):
    run = _Run(design, load_design(design), Settings(), budgets, 1, 1, None)
    return {s.name: s for s in pipeline_stages(run)}


# -- outcomes ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "outcome",
    [Outcome.ok(), Outcome.skipped("left out of the quick run"), Outcome.failed("no orbit")],
)
def test_an_outcome_round_trips_through_a_stage_result_and_json(outcome):
    make = {
        Status.OK: lambda: ok({"x_m": 1.0}),
        Status.SKIPPED: lambda: skipped(outcome.reason),
        Status.FAILED: lambda: failed(outcome.reason, {"x_m": 1.0}),
    }[outcome.status]
    result = json.loads(json.dumps(make()))
    assert outcome_of(result) == outcome == Outcome.from_json(outcome.to_json())
    assert set(result["outcome"]) == {"status", "reason"}


@pytest.mark.parametrize(
    "old",
    [
        {"error": "no periodic orbit"},
        {"status": "not run", "error": "left out of the quick run"},
        {"label": "open loop", "error": "no K_c"},
        {"status": "ok", "parameters": {"a": 1.0}},
    ],
)
def test_a_result_of_the_shapes_before_outcomes_is_never_read_as_ok(old):
    with pytest.raises(ValueError, match="written before stage outcomes"):
        outcome_of(old)


def test_an_old_shape_stage_record_is_recomputed_on_resume_not_misread(tmp_path):
    """A folder written before outcomes: the attitude stage's record, its key as it was then
    (without ``results_format``) and its result ``{"status": "not run", "error": …}``."""
    stage = stages_of("mimic", QUICK)["attitude"]
    assert stage.reads == () and stage.depends["results_format"] == RESULTS_FORMAT
    before = {k: v for k, v in stage.depends.items() if k != "results_format"}
    old_key = stage_keys([replace(stage, depends=before)], DESIGN)["attitude"]
    assert old_key != stage_keys([stage], DESIGN)["attitude"]
    record = {
        "format_version": FORMAT_VERSION,
        "stage": "attitude",
        "key": old_key,
        "reads": {},
        "depends": before,
        "files": [],
        "wall_s": 0.0,
        "result": {"status": "not run", "error": "an old reason"},
    }
    (tmp_path / "attitude.json").write_text(json.dumps(record))
    done = run_stages([stage], tmp_path, DESIGN, resume=True, log=lambda m: None)
    assert done["attitude"].status == "computed"
    outcome = outcome_of(done["attitude"].result)
    assert outcome.status is Status.SKIPPED and "quick run" in outcome.reason
    stored = json.loads((tmp_path / "attitude.json").read_text())["result"]
    assert stored["outcome"] == outcome.to_json() and "error" not in stored


def _synthesis_that_raises(monkeypatch):
    from aerobat import pitchlaw
    from aerobat.floquet import FloquetError

    def raises(*args, **kwargs):
        raise FloquetError("no periodic orbit near the flight (a test's)")

    monkeypatch.setattr(pitchlaw, "synthesize_kc", raises)


def test_a_failed_stage_is_reported_with_its_message_and_what_reads_it_is_skipped(
    monkeypatch, tmp_path
):
    _synthesis_that_raises(monkeypatch)
    stages = stages_of("mimic", QUICK)  # the reference gait: no search, no flight below
    names = ("gait", "synthesis", "closed_loop_synth_4s", "stability_closed_synth")
    chosen = [stages[n] for n in (*names, "disturbance_synth")]
    done = run_stages(chosen, tmp_path, DESIGN, log=lambda m: None)
    message = "FloquetError: no periodic orbit near the flight (a test's)"
    assert outcome_of(done["synthesis"].result) == Outcome.failed(message)
    for name in (*names[2:], "disturbance_synth"):
        o = outcome_of(done[name].result)
        assert o.status is Status.SKIPPED and o.reason.endswith(message), name
    # the report prints the failure's message and each skipped stage's reason
    summary = {"stages": [{**o.summary(), "outcome": o.result["outcome"]} for o in done.values()]}
    text = "\n".join(_stages(summary))
    assert f"Failed (K_c synthesis (LQR)): {message}." in text
    assert "| failed |" in text and "| skipped |" in text
    assert "Not computed (closed-loop flight (4 s, synthesis), " in text
    row = _disturbance({"disturbance": {"synth": done["disturbance_synth"].result}})
    assert any(f"| K_c by synthesis | not flown: no K_c: {message} |" in r for r in row)


# -- the table --------------------------------------------------------------------------------

#: the unit a key's name ends with (STYLE.md: the unit in the key)
SUFFIX = {
    "s": "_s",
    "deg": "_deg",
    "m/s": "_m_s",
    "N": "_N",
    "kg": "_kg",
    "kg m²": "_kgm2",
    "mm": "_mm",
    "mm/deg": "_mm_per_deg",
    "rad/s": "_rad_s",
    "N m/deg": "_Nm_per_deg",
    "N m/mm": "_Nm_per_mm",
}


def test_every_key_with_a_unit_carries_it_in_its_name():
    named = {p: u for p, (u, _) in SUMMARY.items() if u not in ("", "1")}
    for pattern, unit in named.items():
        last = pattern.rsplit(".", 1)[-1]
        if last == "*":  # a name: an FDC, a disturbed start, a stage's label
            continue
        assert last.endswith(SUFFIX[unit]), (pattern, unit)


def test_every_section_of_the_table_has_its_own_entry():
    for pattern in SUMMARY:
        parts = pattern.split(".")
        for i in range(1, len(parts)):
            assert ".".join(parts[:i]) in SUMMARY, pattern


def test_an_unlisted_key_is_found_by_the_writers_check_and_refused_by_the_reader():
    assert unlisted_keys({"design": "x", "budgets": asdict(Budgets())}) == []
    written = {"design": "x", "new_thing_m": 1.0, "open_loop_4s": {"pitch_end_deg": 1.0}}
    written["open_loop_4s"]["pitch_last_deg"] = 2.0  # a renamed key
    assert unlisted_keys(written) == ["new_thing_m", "open_loop_4s.pitch_last_deg"]
    view = summary_view(written)
    assert view["open_loop_4s"]["pitch_end_deg"] == 1.0
    with pytest.raises(SummaryKeyError, match=r"open_loop_4s\.pitch_last_deg"):
        view["open_loop_4s"]["pitch_last_deg"]
    with pytest.raises(SummaryKeyError, match="new_thing_m"):
        view.get("new_thing_m")  # not a silent None


def test_the_report_reads_only_keys_the_table_lists(monkeypatch):
    """A summary whose every key is listed renders; drop one key from the table and the
    report refuses it by name (a renamed key fails here, not in a user's report)."""
    from aerobat import summary

    path = ROOT / "tests" / "data" / "pipeline_summary_quick_oneloop.json"
    written = json.loads(path.read_text())
    assert unlisted_keys(written) == []
    assert render_report(written).startswith("# MIMIC pipeline: oneloop")
    table = {k: v for k, v in SUMMARY.items() if k != "open_loop_4s.mean_lift_N"}
    monkeypatch.setattr(summary, "_TREE", summary._trie(table))
    with pytest.raises(SummaryKeyError, match=r"open_loop_4s\.mean_lift_N"):
        render_report(written)


def test_the_docs_table_is_the_summary_table():
    committed = (ROOT / "docs" / "pipeline-summary.md").read_text(encoding="utf-8")
    assert committed == summary_reference(), "regenerate: make summary-doc"
