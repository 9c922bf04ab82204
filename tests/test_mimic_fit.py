"""The shipped mimic design meets the criteria of its fit (docs/designs.md), measured directly.

Each property is measured with the library's own independent paths, not with the fit's
verdicts: the solver's continuation sweeps (Linkage.sweep) at nominal and at the 81
low/nominal/high FDC corners, analysis.compare_wingbeats against ks7's wingbeat, and the margin
definitions of aerobat.synthesis (checked against closed forms below). The fit itself
(aerobat.synthesis.fit_design, which tools/fit_mimic.py calls) is tested in
tests/test_synthesis_fit.py; here: the shipped numbers need no refit.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from tests.test_linkage import four_bar

from aerobat import analysis, synthesis
from aerobat.design import design_from_dict, load_design
from aerobat.linkage import build

MIMIC_TARGET = Path(__file__).resolve().parent.parent / "tools" / "mimic_target.json"
SEED_L_REF_MM = {"l3b": 7.8, "l3c": 10.5, "l8b": 6.2, "l10b": 7.2}  # seed §IV-A optimum
#: docs/designs.md: the reconstruction's result, measured at 360 crank samples
SHIPPED = {"shoulder_rms_deg": 4.09, "radius_rms_deg": 6.01, "transmission_deg": 5.78}


@pytest.fixture(scope="module")
def design():
    return load_design("mimic")


@pytest.fixture(scope="module")
def wingbeats(design):
    mimic = analysis.sweep_wing(analysis.wing_linkages(design), points=360)
    ks7 = analysis.sweep_wing(analysis.wing_linkages(load_design("ks7")), points=360)
    return mimic, ks7


@pytest.fixture(scope="module")
def corners(design):
    """Each corner's rigid sweep (360 samples) and whether the massless KS revolves."""
    ks, rigid = build(design, "ks"), build(design, "rigid")
    out = []
    for fdc in synthesis.corner_settings(design):
        _, qs = rigid.sweep(fdc, points=360, crank0_rad=0.0)  # raises if it cannot revolve
        out.append((fdc, qs, synthesis.revolves(ks, fdc, 180)))
    return rigid, out


def test_shoulder_and_radius_follow_ks7_as_documented(wingbeats):
    c = analysis.compare_wingbeats(*wingbeats, refine=True)
    assert c["shoulder_rms_deg"] == pytest.approx(SHIPPED["shoulder_rms_deg"], abs=0.005)
    assert c["radius_rms_deg"] == pytest.approx(SHIPPED["radius_rms_deg"], abs=0.005)
    grid = analysis.compare_wingbeats(*wingbeats)  # the shift on the 1° grid: a little worse
    assert c["shoulder_rms_deg"] ** 2 + c["radius_rms_deg"] ** 2 <= (
        grid["shoulder_rms_deg"] ** 2 + grid["radius_rms_deg"] ** 2
    )


def test_radius_swings_at_least_100_deg(wingbeats):
    mimic, _ = wingbeats
    assert math.degrees(np.ptp(mimic.shoulder + mimic.elbow)) >= 100.0


def test_seed_optimum_inside_bounds_that_are_0p8_to_1p2_nominal(design):
    for name, l_ref in SEED_L_REF_MM.items():
        f = design.fdcs[name]
        assert f.min_mm == pytest.approx(0.8 * f.nominal_mm, rel=1e-12)
        assert f.max_mm == pytest.approx(1.2 * f.nominal_mm, rel=1e-12)
        assert f.min_mm < l_ref < f.max_mm


@pytest.mark.slow
def test_all_81_corners_revolve_in_both_systems(corners):
    _, out = corners
    assert len(out) == 81
    assert all(ks_ok for _, _, ks_ok in out)


@pytest.mark.slow
def test_transmission_angles_at_least_5_deg_at_all_81_corners(corners):
    rigid, out = corners
    worst = min(np.degrees(synthesis.transmission_angles(rigid, qs)).min() for _, qs, _ in out)
    assert worst >= 5.0
    assert worst == pytest.approx(SHIPPED["transmission_deg"], abs=0.01)


@pytest.mark.slow
def test_rod_levers_at_least_3p16_mm_at_all_81_corners(corners):
    rigid, out = corners
    assert synthesis.LEVER_MIN_MM == pytest.approx(1000 * math.sqrt(3.0 / 3e5))  # 3 N·m/rad
    for _, qs, _ in out:
        for rod, lever in synthesis.rod_lever_arms(rigid, qs).items():
            assert 1000 * lever.min() >= 3.16, rod


def test_stationary_joints_in_the_capsule_and_ks7_values_kept(design):
    ks7 = load_design("ks7")
    for st in design.stationary.values():
        assert math.hypot(st.y_mm, st.z_mm) <= 25.0  # research §1.6: 50 mm drive capsule
    for mine, theirs in {"j1": "j1", "j7": "j5"}.items():
        a, b = design.stationary[mine], ks7.stationary[theirs]
        assert (a.y_mm, a.z_mm) == (b.y_mm, b.z_mm)
    for mine, theirs in {"l1": "L1", "l6": "L1", "l5a": "L3a", "l12a": "L7a"}.items():
        assert design.lengths[mine].value_mm == ks7.lengths[theirs].value_mm


@pytest.mark.slow
def test_the_shipped_mimic_needs_no_refit(design):
    """The library's fit, started from the shipped values, keeps every criterion and does not
    find a combined RMS more than 0.1° better in a short run: the shipped design is at the
    fit's optimum, so the trim calibration's design need not change."""
    target = synthesis.load_target(MIMIC_TARGET)
    result = synthesis.fit_design(
        design, target, budget=12, starts=1, criteria=synthesis.Criteria(radius_swing_min_deg=100)
    )
    assert result.template_check.passes
    assert result.ok
    assert result.check.rms_deg > result.template_check.rms_deg - 0.1


def test_transmission_angle_is_the_four_bar_coupler_rocker_angle():
    g, a, b, c = 40.0, 10.0, 35.0, 30.0
    lk = build(design_from_dict(four_bar(g, a, b, c)), "ks")
    crank, qs = lk.sweep(points=36)
    mu = synthesis.transmission_angles(lk, qs)[0]
    for t1, m in zip(crank, mu, strict=True):
        # law of cosines in the triangle crank pin B, rocker pin C, rocker pivot D
        bd = math.hypot(g - a * math.cos(t1), a * math.sin(t1))
        angle = math.acos((b * b + c * c - bd * bd) / (2 * b * c))
        assert m == pytest.approx(min(angle, math.pi - angle), abs=1e-9)


def test_rod_lever_is_the_distance_of_the_pivot_from_the_rod_line(design):
    lk = build(design, "rigid")
    _, qs = lk.sweep(points=12)
    levers = synthesis.rod_lever_arms(lk, qs)
    stiffness = synthesis.rod_stiffness(lk, qs, 3e5)
    for rod in design.rods:
        pivot = "j7" if rod.massed_link == "L5" else "j8"  # the humerus and radius pivots
        for q, lever, k in zip(qs, levers[rod.name], stiffness[rod.name], strict=True):
            p = lk.joint_positions(q)
            pp, qq, oo = p[rod.ks_point], p[rod.massed_point], p[pivot]
            d = qq - pp
            # the pivot's distance from the line through P and Q
            distance = abs(d[0] * (oo - pp)[1] - d[1] * (oo - pp)[0]) / math.hypot(*d)
            assert lever == pytest.approx(distance, abs=1e-12)
            assert k == pytest.approx(3e5 * lever**2)
    ks7 = build(load_design("ks7"), "rigid")
    with pytest.raises(ValueError, match="no rod link"):
        synthesis.rod_lever_arms(ks7, ks7.q_ref[None, :])
