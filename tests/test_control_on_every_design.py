"""Control design on designs other than mimic (issue 27, item 2): `synthesize kc` at its
defaults gives, on a design whose FDCs can hold its pitch, a gain whose kernel closed loop is
stable and agrees with the synthesis's number within 0.02, and whose ±10° starts come back
within 3° from 3 s without an FDC at its bound; on one whose FDCs cannot within their
travel, it answers no with the controllability evidence and no gain (ks7's case:
tests/test_reliability_exit_codes.py; new_user_two_fourbars answers the same, measured in
docs/stability.md, not run here: its orbit search takes a minute).

`oneloop_variant` is a design no default was tuned on (tests/data/designs/oneloop_variant.toml);
mimic's case is tests/test_pitchlaw.py's."""

from __future__ import annotations

import pytest

from aerobat.attitude import (
    CROSSWIND_M_S,
    attitude_metrics,
    fly_with_wind_steps,
    standard_settings,
    synthesize_attitude,
)
from aerobat.design.settings import Settings
from aerobat.disturbance import DISTURBANCES, disturbance_response
from aerobat.pitchlaw import synthesize_kc

BAND_DEG, FROM_S = 3.0, 3.0  # the pitch law's band: ±10° starts back within 3° from 3 s
STARTS = {n: DISTURBANCES[n] for n in ("pitch +10°", "pitch −10°")}


@pytest.mark.slow
@pytest.mark.parametrize(
    "design",
    ["examples/designs/oneloop.toml", "tests/data/designs/oneloop_variant.toml"],
    ids=["oneloop", "oneloop_variant"],
)
def test_the_synthesised_gain_is_stable_agrees_with_its_check_and_holds_the_band(design):
    syn = synthesize_kc(design, Settings(), workers=2)
    chk = syn.closed_loop_check
    assert chk["converged"] and chk["max_abs_longitudinal"] < 1.0
    assert abs(syn.closed_loop_max_abs - chk["max_abs_longitudinal"]) <= 0.02
    assert chk["saturation"]["fraction"] == 0.0
    flown = Settings().open_loop(syn.fdc_ref_mm)
    flown = flown.pitch_law(tuple(syn.kc_mm_per_deg.values()), syn.pitch_ref_deg)
    out = disturbance_response(
        design, flown, disturbances=STARTS, within_deg=BAND_DEG, from_s=FROM_S, workers=2
    )
    for name in STARTS:
        assert out[name]["ok"], (name, out[name]["reason"])
        assert out[name]["error_from_s_deg"] <= BAND_DEG, (name, out[name])
        assert out[name]["saturation"] == 0.0, (name, out[name]["saturation_by_fdc"])


@pytest.mark.slow
def test_the_attitude_law_on_oneloop_holds_every_band_with_the_heading_column():
    """`synthesize attitude --design oneloop --wind-ms -2,0.5,0 --heading`: its prediction and
    the kernel's closed loop within 0.02, stable, and the standard crosswind flight (10° roll,
    1 rad/s yaw rate) within 3° roll and pitch from 2 s, 0.1 rad/s yaw rate and 3° heading
    from 3 s (measured: 0.57°, 2.66°, 0.001 rad/s, 0.01°; its open-loop orbit, nearly neutral,
    stalls at a residual 6.5e-3, and the pitch law's orbit is followed from there)."""
    design = "examples/designs/oneloop.toml"
    settings = Settings().with_overrides(aero={"wind_m_s": CROSSWIND_M_S})
    syn = synthesize_attitude(design, settings, heading=True, workers=2)
    chk = syn.data["closed_loop_check"]
    assert chk["converged"] and chk["max_abs_lateral"] < 1.0 and chk["max_abs_longitudinal"] < 1.0
    assert syn.data["agreement"]["lateral"] <= 0.02
    assert syn.data["agreement"]["longitudinal"] <= 0.02
    metrics = attitude_metrics(fly_with_wind_steps(design, standard_settings(syn.gains)))
    assert metrics["ok"], metrics["reason"]
    for key in ("roll_deg", "pitch_deg", "yaw_rate_rad_s", "heading_deg"):
        assert metrics[key]["within"], (key, metrics[key])
