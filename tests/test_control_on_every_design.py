"""Control design on designs other than mimic (issue 27, item 2): `synthesize kc` at its
defaults gives, on a design whose FDCs can hold its pitch, a gain whose kernel closed loop is
stable and agrees with the synthesis's number within 0.02, and whose ±10° starts come back
within 3° from 3 s without an FDC at its bound; on one whose FDCs cannot within their
travel, it answers no with the controllability evidence and no gain.

`oneloop_variant` is a design no default was tuned on (tests/data/designs/oneloop_variant.toml);
mimic's case is tests/test_pitchlaw.py's, ks7's tests/test_reliability_exit_codes.py's."""

from __future__ import annotations

import pytest

from aerobat.design.settings import Settings
from aerobat.disturbance import DISTURBANCES, disturbance_response
from aerobat.outcome import NotStabilisable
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
def test_a_design_whose_fdcs_lack_the_travel_is_answered_no_with_the_evidence():
    """new_user_two_fourbars: the pitch swings ±15° within each wingbeat, and the FDCs' travel
    bounds |K_c| to about 0.1 mm/deg, where no pitch-only gain reaches |λ| < 1."""
    with pytest.raises(NotStabilisable) as err:
        synthesize_kc("tests/data/designs/new_user_two_fourbars.toml", Settings(), workers=2)
    line = str(err.value)
    assert "\n" not in line
    assert "no pitch-only K_c stabilises" in line and "PBH σ" in line
    assert "full-state LQR reaches" in line and "No gain written" in line
