"""The pipeline's attitude stage (issue 21 item 3) and its report section: left out of the quick
run and skipped for a design with no free FDC, each with its reason in the report; its key
follows its budgets; the section rendered from a summary alone. None of these runs the
synthesis (minutes): the full stage is exercised by ``aerobat reproduce``."""

from __future__ import annotations

from dataclasses import replace

from tests.test_held_fdcs import all_held_design

from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat.outcome import Status
from aerobat.pipeline import QUICK, Budgets, _Run, pipeline_stages
from aerobat.report import ATTITUDE_TITLE, _attitude
from aerobat.stages import run_stages, stage_keys
from aerobat.summary import outcome_of


def stages_of(design: str, budgets: Budgets):
    run = _Run(design, load_design(design), Settings(), budgets, 1, 1, None)
    return pipeline_stages(run)


def run_only(stages, names, out):
    chosen = [s for s in stages if s.name in names]
    return run_stages(chosen, out, "d" * 64, log=lambda msg: None)


def test_the_quick_run_leaves_the_attitude_stage_out_and_the_report_says_why(tmp_path):
    stages = stages_of("mimic", QUICK)
    (stage,) = [s for s in stages if s.name == "attitude"]
    # mimic has a reference: the stage flies the reference gait and reads no other stage
    assert stage.reads == ()
    done = run_only(stages, {"attitude"}, tmp_path)
    result = done["attitude"].result
    outcome = outcome_of(result)
    assert outcome.status is Status.SKIPPED and "quick" in outcome.reason
    assert not (tmp_path / "attitude_gain.json").exists()
    lines = _attitude({"attitude": result})
    assert lines[0] == ATTITUDE_TITLE
    assert f"Not computed: {outcome.reason}." in lines
    assert any("docs/attitude.md" in line for line in lines)


def test_a_design_without_a_free_fdc_skips_the_attitude_stage_with_the_reason(tmp_path):
    path = str(all_held_design(tmp_path))
    budgets = replace(QUICK, gait=0, attitude=True)  # no gait search: the nominal FDCs
    stages = stages_of(path, budgets)
    (stage,) = [s for s in stages if s.name == "attitude"]
    assert stage.reads == ("gait",)  # no reference: it flies the pipeline's gait
    done = run_only(stages, {"gait", "attitude"}, tmp_path / "run")
    result = done["attitude"].result
    outcome = outcome_of(result)
    assert outcome.status is Status.SKIPPED and "no free FDC" in outcome.reason
    assert f"Not computed: {outcome.reason}." in _attitude({"attitude": result})


def test_the_attitude_key_follows_its_budgets_and_not_the_pitch_search():
    keys = {}
    for label, b in (
        ("full", Budgets()),
        ("shorter", replace(Budgets(), attitude_t_end_s=5.0)),
        ("more pitch", replace(Budgets(), pitch=300)),
        ("quick", QUICK),
    ):
        keys[label] = stage_keys(stages_of("mimic", b), "d" * 64)["attitude"]
    assert keys["full"] != keys["shorter"] and keys["full"] != keys["quick"]
    assert keys["full"] == keys["more pitch"]


def metrics(roll, pitch, yaw, held, gust=False):
    def one(err, tol, back):
        out = {"max_error_from": err, "from_s": 2.0, "tolerance": tol, "within": err <= tol}
        if gust:
            out |= {"max_error_after_gust": 2 * err, "recovered_after_s": back}
        return out

    return {
        "ok": True,
        "reason": "",
        "t_end_s": 10.0,
        "roll_deg": one(roll, 3.0, 1.1),
        "pitch_deg": one(pitch, 3.0, None),
        "yaw_rate_rad_s": one(yaw, 0.1, 0.5),
        "heading_change_deg": -26.4,
        "lateral_drift_m": 0.3,
        "held": held,
    }


def fabricated_attitude() -> dict:
    """An attitude stage's result as the pipeline stores it (numbers made up)."""
    states = ["roll", "pitch", "roll rate", "pitch rate", "yaw rate"]
    inputs = [f"{n} {w}" for w in ("left", "right") for n in ("a", "b")]
    names = ("open loop", "attitude law", "open loop, gust", "attitude law, gust")
    return {
        "outcome": {"status": "ok", "reason": ""},
        "gait": "the design's reference gait (a paper), as docs/attitude.md validated it",
        "fdc_ref_mm": {"a": 7.8, "b": 10.5},
        "synthesis": {
            "model": "smooth (w = 0.01 m/s)",
            "pitch_ref_deg": 16.2437,
            "states": states,
            "inputs": inputs,
            "gain_mm": [[0.1 * (i + 1), -0.04, 0.001, 0.0, 0.012] for i in range(4)],
            "open_loop_lateral": [{"multiplier": [1.42, 0.0], "abs": 1.42, "mode": "roll"}],
            "open_loop_longitudinal": [{"multiplier": [1.033, 0.0], "abs": 1.033, "mode": "u"}],
            "pitch_law_lateral_max_abs": 1.438,
            "predicted_lateral": [[0.5, 0.3], [0.413, 0.0]],
            "predicted_longitudinal": [[0.925, 0.0]],
            "closed_loop_check": {"max_abs_lateral": 0.5861, "max_abs_longitudinal": 0.9251},
            "agreement": {"lateral": 3.2e-6, "longitudinal": 3.8e-6},
            "controllability": {"lateral_min_pbh_sigma_unstable": 0.0495},
            "uncontrollable": [],
        },
        "gain_file": "attitude_gain.json",
        "figure": "fig_attitude.png",
        "wind_m_s": [-2.0, 0.5, 0.0],
        "start": {"roll_deg": 10.0, "yaw_rate_rad_s": 1.0, "pitch_deg": 16.2437},
        "gust": {"t_s": 4.0, "duration_s": 0.3, "added_wind_m_s": [0.0, 1.0, 0.0]},
        "t_end_s": 10.0,
        "criteria": {
            "angle_tol_deg": 3.0,
            "hold_from_s": 2.0,
            "yaw_rate_tol_rad_s": 0.1,
            "yaw_from_s": 3.0,
        },
        "flights": {
            name: {
                "metrics": metrics(
                    65.3 if "open" in name else 0.02,
                    68.2 if "open" in name else 0.58,
                    0.062 if "open" in name else 0.0,
                    held=name == "attitude law",
                    gust="gust" in name,
                ),
                "file": f"attitude_{i}.h5",
            }
            for i, name in enumerate(names)
        },
    }


def test_the_attitude_section_renders_from_the_summary_alone():
    text = "\n".join(_attitude({"attitude": fabricated_attitude()}))
    assert text.startswith(ATTITUDE_TITLE)
    # predicted against the kernel's computed multipliers, and their difference
    assert "| predicted with the gain (linearised map) | 0.5831 | 0.9250 |" in text
    assert "| computed: the kernel's closed loop | 0.5861 | 0.9251 |" in text
    assert "| abs(predicted − computed) | 3.2e-06 | 3.8e-06 |" in text
    assert "**0.0495**" in text and "abs(λ) ≥ 1: none" in text
    assert "the design's reference gait (a paper)" in text  # which gait
    assert "| a left | +0.1000 | -0.0400 | +0.0010 | +0.0000 | +0.0120 |" in text
    # the flights table (every flight) and the gust table (the gust flights only)
    assert "| attitude law | ok | 0.02 | 0.58 | 0.000 | yes | -26 |" in text
    assert "| open loop | ok | 65.30 | 68.20 | 0.062 | no | -26 |" in text
    assert "| attitude law, gust | 0.0, 1.1 | 1.2, never | 0.00, 0.5 |" in text
    assert text.count("| open loop, gust |") == 2
    assert "![attitude flights](fig_attitude.png)" in text
    assert "docs/attitude.md" in text


def test_every_key_of_the_attitude_stage_is_in_the_summary_table():
    from aerobat.summary import unlisted_keys

    assert unlisted_keys({"attitude": fabricated_attitude()}) == []


def test_a_summary_from_before_the_attitude_stage_renders_no_section():
    assert _attitude({}) == [] and _attitude({"attitude": None}) == []
