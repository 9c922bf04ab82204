"""The shipped mimic design meets the acceptance criteria of its fit (tools/fit_mimic.py).

The measurements are the ones ``tools/fit_mimic.py --check`` prints: the solver (rods rigid)
over a crank revolution at nominal FDCs and at the 81 low/nominal/high FDC corners.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from tests.test_linkage import four_bar
from tools import fit_mimic as fit

from aerobat.design import design_from_dict, load_design
from aerobat.linkage import build
from aerobat.synthesis import rod_lever_arms, rod_stiffness, transmission_angles


@pytest.fixture(scope="module")
def design():
    return load_design("mimic")


@pytest.fixture(scope="module")
def target():
    return fit.Target.load()


@pytest.fixture(scope="module")
def wingbeat(design, target):
    return fit.check_wingbeat(design, target)


@pytest.fixture(scope="module")
def corners(design):
    return fit.check_corners(design)


def test_shoulder_and_radius_follow_ks7_within_the_rms_bounds(wingbeat):
    assert wingbeat.numbers["shoulder_rms_deg"] <= fit.SHOULDER_RMS_MAX_DEG == 6.0
    assert wingbeat.numbers["radius_rms_deg"] <= fit.RADIUS_RMS_MAX_DEG == 8.0


def test_radius_swings_at_least_100_deg(wingbeat):
    assert wingbeat.numbers["radius_swing_deg"] >= fit.RADIUS_SWING_MIN_DEG == 100.0


def test_wing_is_spread_at_mid_downstroke_and_folded_in_the_upstroke(wingbeat):
    assert wingbeat.ok["1 full span at mid-downstroke"]
    assert wingbeat.ok["1 folded in the upstroke"]
    assert wingbeat.ok["1 elbow opens no further than ks7"]


def test_seed_optimum_inside_bounds_that_are_0p8_to_1p2_nominal(design):
    for name, l_ref in {"l3b": 7.8, "l3c": 10.5, "l8b": 6.2, "l10b": 7.2}.items():
        f = design.fdcs[name]
        assert f.min_mm == pytest.approx(0.8 * f.nominal_mm, rel=1e-12)
        assert f.max_mm == pytest.approx(1.2 * f.nominal_mm, rel=1e-12)
        assert f.min_mm < l_ref < f.max_mm
    assert fit.check_fdc_bounds(design).passes


@pytest.mark.slow
def test_all_81_corners_revolve_in_both_systems(corners):
    assert corners.numbers["failing_corners"] == []
    assert corners.ok["3 all 81 corners revolve (ks, rigid)"]


@pytest.mark.slow
def test_transmission_angles_at_least_5_deg_at_all_81_corners(corners):
    assert corners.numbers["transmission_min"]["deg"] >= fit.TRANSMISSION_MIN_DEG == 5.0


@pytest.mark.slow
def test_rod_stiffness_at_least_3_nm_per_rad_at_all_81_corners(corners):
    assert fit.K_ROD_N_PER_M == 3e5 and fit.ROD_STIFFNESS_MIN_NM_PER_RAD == 3.0
    for rod in ("L4", "L11"):
        assert corners.numbers["rod_stiffness_min"][rod]["N_m_per_rad"] >= 3.0


@pytest.mark.slow
def test_each_fdc_changes_amplitude_or_phase_by_at_least_5_deg(corners):
    for name, change in corners.numbers["fdc_sensitivity_low_to_high"].items():
        assert max(abs(v) for v in change.values()) >= fit.FDC_SENSITIVITY_MIN_DEG == 5.0, name


def test_stationary_joints_in_the_capsule_and_ks7_values_kept(design):
    layout = fit.check_layout(design)
    assert max(layout.numbers["stationary_radius_mm"].values()) <= 25.0
    assert all(layout.numbers["ks7_values_kept"].values())


def test_fit_kinematics_match_the_solver_at_every_corner(design, target):
    # the fit's closed-form dyads are the solver's linkage on the design's branch
    x, sides = fit.parameters_of(design)
    rigid = build(design, "rigid")
    wing = fit.wing_chain(x, target.crank_deg, sides)
    for index, fdc in [((1, 1, 1, 1), None), ((0, 2, 0, 2), [0.8, 1.2, 0.8, 1.2])]:
        fdc_m = None if fdc is None else rigid.fdc_nominal_m * np.array(fdc)
        crank, qs = rigid.sweep(fdc_m, points=target.crank_deg.shape[0], crank0_rad=0.0)
        assert np.allclose(np.degrees(crank), target.crank_deg)
        shoulder, radius = fit._wing_angles_deg(rigid, qs)
        assert np.allclose(fit.wrap_deg(wing.shoulder_deg[index] - shoulder), 0.0, atol=1e-7)
        assert np.allclose(fit.wrap_deg(wing.radius_deg[index] - radius), 0.0, atol=1e-7)
        mu = np.degrees(transmission_angles(rigid, qs))
        assert np.allclose(fit.folded_deg(np.stack([w[index] for w in _full(wing.sin_mu)])), mu)
        levers = rod_lever_arms(rigid, qs)
        for k, rod in enumerate(fit.RODS):
            assert np.allclose(_full(wing.lever_mm)[k][index], 1000 * levers[rod])


def _full(arrays):
    shape = np.broadcast_shapes(*(a.shape for a in arrays))
    return [np.broadcast_to(a, shape) for a in arrays]


def test_transmission_angle_is_the_four_bar_coupler_rocker_angle():
    g, a, b, c = 40.0, 10.0, 35.0, 30.0
    lk = build(design_from_dict(four_bar(g, a, b, c)), "ks")
    crank, qs = lk.sweep(points=36)
    mu = transmission_angles(lk, qs)[0]
    for t1, m in zip(crank, mu, strict=True):
        # law of cosines in the triangle crank pin B, rocker pin C, rocker pivot D
        bd = math.hypot(g - a * math.cos(t1), a * math.sin(t1))
        angle = math.acos((b * b + c * c - bd * bd) / (2 * b * c))
        assert m == pytest.approx(min(angle, math.pi - angle), abs=1e-9)


def test_rod_stiffness_is_k_times_lever_arm_squared(design):
    lk = build(design, "rigid")
    _, qs = lk.sweep(points=12)
    levers = rod_lever_arms(lk, qs)
    stiffness = rod_stiffness(lk, qs, 3e5)
    for rod in ("L4", "L11"):
        assert np.allclose(stiffness[rod], 3e5 * levers[rod] ** 2)
    ks7 = build(load_design("ks7"), "rigid")
    with pytest.raises(ValueError, match="no rod link"):
        rod_lever_arms(ks7, ks7.q_ref[None, :])


def test_best_phase_shift_recovers_a_shifted_target(target):
    crank = np.arange(0.0, 360.0, 1.0)
    shoulder, radius = target.at(crank - 123.4)
    shift, errors = target.errors(crank, shoulder + 360.0, radius - 720.0)
    assert shift == pytest.approx(123.4, abs=1e-4)
    assert np.abs(errors).max() < 1e-4
