"""Issue 27 (the attitude half): the attitude law that ``aerobat synthesize attitude`` designs
at its defaults on ``mimic`` — stable on the kernel's closed loop as predicted, flown in the
standard crosswind from the rolled, yawing start (docs/attitude.md) — and its refusal, with
the controllability evidence and no gain file, where the FDCs lack the authority.

The target the synthesis does not meet (no FDC at its bound during the start) is a test marked
``xfail(strict=True)`` with the measured numbers: it fails today and will say so when it
passes.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from aerobat.attitude import (
    CROSSWIND_M_S,
    attitude_metrics,
    fly_with_wind_steps,
    standard_settings,
    synthesize_attitude,
)
from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat.sim import ATTITUDE_STATES

#: |predicted − kernel's| max |λ| that the synthesis's prediction must meet (issue 27)
AGREEMENT = 0.02
HEADING = ATTITUDE_STATES.index("heading")


@pytest.fixture(scope="module")
def synthesis():
    """``aerobat synthesize attitude --design mimic --wind-ms -2,0.5,0 --heading``: its
    defaults but the heading column (whose roll and yaw-rate columns are the default law's:
    the heading column is designed after them, about their loop)."""
    settings = Settings().with_overrides(aero={"wind_m_s": CROSSWIND_M_S})
    return synthesize_attitude("mimic", settings, heading=True)


def _fly(gains):
    design = load_design("mimic")
    return attitude_metrics(fly_with_wind_steps(design, standard_settings(gains)))


@pytest.fixture(scope="module")
def default_flight(synthesis):
    """The standard flight of the default law: the synthesised gain without its heading
    column."""
    k = np.array(synthesis.gains.gain_mm)
    k[:, HEADING] = 0.0
    return _fly(dataclasses.replace(synthesis.gains, gain_mm=k))


@pytest.fixture(scope="module")
def heading_flight(synthesis):
    return _fly(synthesis.gains)


@pytest.mark.slow
def test_the_synthesised_law_is_stable_on_the_kernels_closed_loop_as_predicted(synthesis):
    d = synthesis.data
    chk = d["closed_loop_check"]
    assert chk["converged"], chk["orbit_residual"]
    assert chk["max_abs_lateral"] < 1.0 and chk["max_abs_longitudinal"] < 1.0, chk
    assert d["agreement"]["lateral"] < AGREEMENT, d["agreement"]
    assert d["agreement"]["longitudinal"] < AGREEMENT, d["agreement"]
    assert d["predicted_max_abs"] < 1.0
    # the heading is a state of the loop checked: the law measures it
    assert any(row[HEADING] != 0.0 for row in synthesis.gains.gain_mm)
    assert d["heading_column"]["history"], d["heading_column"]


@pytest.mark.slow
def test_the_default_law_holds_roll_pitch_and_yaw_rate_in_the_crosswind(default_flight):
    mt = default_flight
    assert mt["ok"], mt["reason"]
    for key in ("roll_deg", "pitch_deg", "yaw_rate_rad_s"):
        assert mt[key]["within"], (key, mt[key])
    assert mt["held"]


@pytest.mark.slow
def test_the_default_law_lets_the_heading_drift(default_flight):
    """It does not measure the heading: the crosswind start turns it ~20° for good."""
    assert not default_flight["heading_deg"]["within"]
    assert abs(default_flight["heading_deg"]["final_mean"]) > 10.0


@pytest.mark.slow
def test_with_the_heading_column_every_band_is_met_from_its_time(heading_flight):
    """Roll and pitch within 3° from 2 s, the yaw rate within 0.1 rad/s and the heading within
    3° of the start's from 3 s (measured: 0.82°, 1.50°, 0.021 rad/s, 0.71°,
    docs/attitude.md)."""
    mt = heading_flight
    assert mt["ok"], mt["reason"]
    for key in ("roll_deg", "pitch_deg", "yaw_rate_rad_s", "heading_deg"):
        assert mt[key]["within"], (key, mt[key])
    assert mt["held"]


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="issue 27 open: the crosswind start saturates the law (5.2 % of the samples, to "
    "0.70 s; with the heading column 6.7 %, to 1.60 s); laws of smaller gain that would not "
    "saturate are unstable or roll over (docs/attitude.md)",
)
@pytest.mark.parametrize("flight", ["default_flight", "heading_flight"])
def test_no_fdc_reaches_its_bound_in_the_crosswind_flight(flight, request):
    sat = request.getfixturevalue(flight)["saturation"]
    assert sat["fraction"] == 0.0, sat


@pytest.mark.slow
def test_synthesize_attitude_answers_no_with_the_evidence_and_writes_no_gain(tmp_path):
    """A roll and yaw-rate bound far below what stabilises the roll mode (|λ| 1.9 with the
    pitch law): exit 3, one line with the PBH σ, the best |λ| and the bound; no gain file.
    (The pitch column given, so that only the lateral design runs.)"""
    from typer.testing import CliRunner

    from aerobat.cli import app

    out = tmp_path / "g.json"
    args = ["synthesize", "attitude", "--design", "mimic", "--wind-ms", "-2,0.5,0"]
    args += ["--kc-mm-per-deg", "-0.0768,0.0680,0.0782,-0.0933", "--pitch-ref-deg", "-5.83"]
    args += ["--bound-mm-per-deg", "1e-4", "--out", str(out)]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 3, res.output
    text = res.output.strip()
    assert len(text.splitlines()) == 1, text
    for words in ("no lateral gain stabilises", "PBH σ", "best gain reached", "≤ 0.0001"):
        assert words in text, (words, text)
    assert "No gain written" in text
    assert not out.exists()
