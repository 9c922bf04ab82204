"""aerobat.stability: the periodic orbit and its multipliers on the robot, modes sorted by
symmetry, and a perturbed flight against the multipliers (the map itself: test_wingbeat.py; the
pitch law: test_pitchlaw.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from tests.gaits import seed_gait_settings

from aerobat.stability import perturbation_check, stability


@pytest.fixture(scope="module")
def seed_gait_orbit():
    """The seed's gait, open loop, full map (longitudinal and lateral), smooth model."""
    settings = seed_gait_settings()
    return settings, stability("mimic", settings, workers=2)


@pytest.mark.slow
def test_the_orbit_converges_and_its_modes_are_sorted_by_symmetry(seed_gait_orbit):
    _, res = seed_gait_orbit
    assert res.converged and res.orbit_residual <= 1e-8
    assert res.model.startswith("smooth") and res.map == "full"
    assert len(res.values) == 34
    assert res.kinds.count("longitudinal") == 17 and res.kinds.count("lateral") == 17
    j = res.to_json()
    assert j["max_abs"] == max(j["max_abs_longitudinal"], j["max_abs_lateral"])
    assert j["converged"] and "levenberg-marquardt" in j["method"]
    # the crank speed loop: θ̈ = K_d1 (ω_ref − θ̇) multiplies a crank-rate error by e^{−K_d1 T}
    assert np.min(np.abs(res.values - math.exp(-50.0 * 0.1))) < 1e-6


@pytest.mark.slow
def test_a_perturbed_flight_grows_or_decays_as_the_dominant_multiplier_says(seed_gait_orbit):
    settings, res = seed_gait_orbit
    for state, kind in (("pitch", "longitudinal"), ("roll", "lateral")):
        chk = perturbation_check("mimic", settings, res, state=state, delta=math.radians(2.0))
        assert chk["mode_kind"] == kind
        assert abs(chk["ratio"] - 1.0) <= 0.1, chk
