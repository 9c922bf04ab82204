"""aerobat.pitchlaw: K_c synthesised on the robot, its prediction against the kernel's closed
loop, and the closed loop's perturbed flight against its multipliers."""

from __future__ import annotations

import math

import pytest
from tests.gaits import seed_gait_settings

from aerobat.pitchlaw import synthesize_kc
from aerobat.stability import perturbation_check, stability


@pytest.mark.slow
def test_synthesis_predicts_the_kernels_closed_loop_within_0_02():
    settings = seed_gait_settings()
    syn = synthesize_kc("mimic", settings, workers=2)
    chk = syn.closed_loop_check
    assert chk["converged"] and chk["orbit_residual"] <= 1e-8
    assert abs(syn.closed_loop_max_abs - chk["max_abs_longitudinal"]) <= 0.02
    limit = syn.kc_limit_mm_per_deg
    assert all(abs(v) <= limit[n] + 1e-9 for n, v in syn.kc_mm_per_deg.items())
    assert chk["saturation"]["fraction"] == 0.0
    assert syn.model.startswith("smooth") and syn.map == "longitudinal"
    # the closed loop's perturbed flight decays as its dominant multiplier says
    closed = settings.open_loop(syn.fdc_ref_mm).pitch_law(
        tuple(syn.kc_mm_per_deg.values()), syn.pitch_ref_deg
    )
    st = stability("mimic", closed, symmetric=True, workers=2)
    assert st.converged and abs(st.max_abs - chk["max_abs_longitudinal"]) <= 1e-6
    flight = perturbation_check("mimic", closed, st, state="pitch", delta=math.radians(2.0))
    assert flight["abs"] < 1.0 and abs(flight["ratio"] - 1.0) <= 0.1, flight
