"""``aerobat reproduce --quick`` end to end: the report is written, parsed and checked."""

from __future__ import annotations

import json
import re

import pytest
from typer.testing import CliRunner

from aerobat.cli import app
from aerobat.pipeline import QUICK


@pytest.mark.slow
def test_reproduce_quick_writes_a_complete_report(tmp_path):
    out = tmp_path / "repro"
    result = CliRunner().invoke(app, ["reproduce", "--quick", "--workers", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    report = (out / "report.md").read_text()
    rows = dict(re.findall(r"^\| ([^|]+?) \| [^|]+ \| ([^|]+?) \|$", report, flags=re.M))
    for key in (
        "l_ref (mm; l3b, l3c, l8b, l10b)",
        "initial pitch θ_y (deg, nose-down)",
        "K_c (mm/deg), CMA-ES",
        "K_c (mm/deg), synthesis",
        "open-loop pitch drift over 4 s (deg)",
        "mean velocity, last 10 wingbeats, open loop (m/s)",
    ):
        assert key in rows, key
    l_ref = json.loads(rows["l_ref (mm; l3b, l3c, l8b, l10b)"])
    assert len(l_ref) == 4
    summary = json.loads((out / "summary.json").read_text())
    # --quick flies the seed's published gait (mimic's reference) and searches K_c from the seed's
    assert summary["gait"]["evaluations"] == 0 and summary["pitch"]["evaluations"] >= QUICK.pitch
    assert l_ref == [7.8, 10.5, 6.2, 7.2]
    assert summary["reference"]["fdc_ref_mm"] == {"l3b": 7.8, "l3c": 10.5, "l8b": 6.2, "l10b": 7.2}
    # the header says which design and which reference; the table has the reference column
    assert report.startswith("# MIMIC pipeline: mimic")
    assert "reference: Sihite et al., MIMIC (seed)" in report.splitlines()[2]
    assert "| quantity | reference | ours |" in report
    # the seed's result in kind: the pitch stabiliser (here the synthesised K_c) holds the
    # wingbeat-mean pitch within 5° of θ_y,ref = 33° from 3 s on
    synth = summary["closed_loop"]["synth"]["flight_10s"]
    assert synth["status"] == "ok" and synth["pitch_max_after_3s_deg"] <= 5.0
    for name in (
        "fig2c_wingbeat.png",
        "fig2d_sensitivity.png",
        "fig4_open_loop.png",
        "fig5_closed_loop.png",
        "fig5_closed_loop_synthesis.png",
        "fig_trim.png",
        "fig_multipliers.png",
        "open_loop_4s.h5",
        "closed_loop_cmaes_10s.h5",
        "closed_loop_synth_10s.h5",
    ):
        assert (out / name).stat().st_size > 0
    assert set(summary["wall_time_s"]) >= {"gait optimisation", "pitch-gain optimisation (CMA-ES)"}
    for heading in (
        "## The reference gait on the calibrated robot",
        "## Stability of the wingbeat",
        "## Stages",
    ):
        assert heading in report
    # a second run into the same folder needs --resume (reusing every stage) or --force
    again = CliRunner().invoke(app, ["reproduce", "--quick", "--out", str(out)])
    assert again.exit_code == 2 and "--resume" in again.output
    resumed = CliRunner().invoke(app, ["reproduce", "--quick", "--out", str(out), "--resume"])
    assert resumed.exit_code == 0, resumed.output
    again = json.loads((out / "summary.json").read_text())
    assert again["gait"] == summary["gait"] and again["closed_loop"] == summary["closed_loop"]
    assert {x["status"] for x in again["stages"]} == {"reused"}
