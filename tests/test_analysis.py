"""Wing kinematics over a revolution: rigid-link invariants, stroke labels, FDC cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerobat import analysis
from aerobat.design import load_design
from aerobat.units import mm_to_m, rad_to_deg

DESIGN = "ks7"
RESIDUAL_TOL_M = 1e-9
RIGID_TOL_M = 1e-9  # a rigid link's point distances hold to the loop-closure tolerance


@pytest.fixture(scope="module")
def wl():
    return analysis.wing_linkages(load_design(DESIGN))


@pytest.fixture(scope="module")
def sweep(wl):
    return analysis.sweep_wing(wl, points=180)


def test_downstroke_is_where_a_cosine_shoulder_falls():
    crank = np.linspace(0.0, 2 * math.pi, 36, endpoint=False)
    mask = analysis.downstroke_mask(np.cos(crank))
    # cos falls on (0, π); the sample at π is the bottom, from which it rises
    np.testing.assert_array_equal(mask, crank < math.pi - 1e-12)


def test_elbow_is_the_joint_shared_by_humerus_and_radius(wl):
    d = wl.design
    assert {d.wing.humerus, d.wing.radius} <= set(d.joints[wl.elbow_joint])
    assert wl.elbow_joint == "j6"
    assert wl.shoulder_joint == "j5"


def test_sweep_samples_one_revolution_from_crank_zero(sweep):
    assert sweep.crank[0] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(np.diff(sweep.crank), 2 * math.pi / sweep.n, rtol=1e-12)


def test_sweep_closes_every_loop(sweep):
    assert np.max(sweep.residual) <= RESIDUAL_TOL_M


def test_wing_links_keep_their_lengths_over_the_sweep(sweep):
    shoulder = sweep.point_path(sweep.humerus, sweep.shoulder_joint)
    humerus = np.linalg.norm(sweep.humerus_path - shoulder, axis=1)
    radius = np.linalg.norm(sweep.radius_path - sweep.humerus_path, axis=1)
    assert np.ptp(humerus) < RIGID_TOL_M
    assert np.ptp(radius) < RIGID_TOL_M
    # ks7: the tip is L7a = 90 mm along the radius from the elbow
    assert radius[0] == pytest.approx(mm_to_m(90.0), abs=RIGID_TOL_M)


def test_shoulder_and_elbow_are_continuous_and_periodic(sweep):
    for angle in (sweep.shoulder, sweep.elbow):
        steps = np.abs(np.diff(np.concatenate([angle, angle[:1]])))
        assert np.max(steps) < math.radians(10.0)  # no 2π jumps, including the wrap-around


def test_sweep_summary_reports_the_unwrapped_ranges(sweep):
    s = analysis.sweep_summary(sweep)
    assert s["shoulder_deg"] == [rad_to_deg(sweep.shoulder.min()), rad_to_deg(sweep.shoulder.max())]
    assert s["elbow_deg"] == [rad_to_deg(sweep.elbow.min()), rad_to_deg(sweep.elbow.max())]
    assert s["points"] == sweep.n
    assert s["max_residual_m"] <= RESIDUAL_TOL_M


def test_downstroke_and_upstroke_each_take_part_of_the_cycle(sweep):
    share = np.mean(sweep.downstroke)
    assert 0.2 < share < 0.8
    # the downstroke begins at the top of the stroke
    assert sweep.downstroke[int(np.argmax(sweep.shoulder))]


def test_sweep_signals_name_every_coordinate_and_joint(sweep):
    signals, attrs = analysis.sweep_signals(sweep)
    names = set(signals)
    assert {f"coordinates/{a}" for a in sweep.index.angles + sweep.index.fdcs} <= names
    assert {f"joints/{j}" for j in sweep.index.joints} <= names
    assert all(sig.units in ("rad", "m") for sig in signals.values())
    assert attrs["design"] == DESIGN
    for name, value in zip(sweep.index.fdcs, sweep.fdc, strict=True):
        assert attrs[f"fdc_{name}_m"] == value


def test_fdc_sensitivity_sweeps_each_fdc_at_its_bounds(wl):
    cases = analysis.fdc_sensitivity(wl, points=36)
    assert list(cases) == list(wl.design.fdcs)
    for name, three in cases.items():
        f = wl.design.fdcs[name]
        assert [c.level for c in three] == list(analysis.FDC_LEVELS)
        assert [c.value for c in three] == [mm_to_m(v) for v in (f.min_mm, f.nominal_mm, f.max_mm)]
        for c in three:
            k = c.sweep.index.fdcs.index(name)
            assert c.sweep.fdc[k] == c.value
            others = np.delete(c.sweep.fdc, k)
            np.testing.assert_array_equal(others, np.delete(wl.rigid.fdc_nominal_m, k))


def test_link_outlines_give_every_link_its_points_in_angular_order(sweep):
    outlines = analysis.link_outlines(sweep.index, sweep.p[0])
    assert list(outlines) == list(sweep.index.links)
    for link, pts in outlines.items():
        n_points = sum(1 for lk, _ in sweep.index.points if lk == link)
        assert pts.shape == (n_points, 2)
        if n_points >= 3:
            d = pts - pts.mean(axis=0)
            assert np.all(np.diff(np.arctan2(d[:, 1], d[:, 0])) >= 0.0)


def test_pose_report_echoes_the_crank_angle_given(wl):
    pose = analysis.solve_pose(wl, math.radians(33.3))
    assert analysis.pose_report(pose, crank_deg=33.3)["crank_deg"] == 33.3
    report = analysis.pose_report(pose)
    assert report["crank_deg"] == pytest.approx(33.3, abs=1e-12)
    assert report["residual_m"] <= RESIDUAL_TOL_M


def test_a_wingbeat_compared_with_itself_shifted_recovers_the_shift_with_no_error():
    wl = analysis.wing_linkages(load_design("ks7"))
    sw = analysis.sweep_wing(wl, points=72)
    shifted = analysis.sweep_wing(wl, points=72, crank0_rad=math.radians(50.0))
    c = analysis.compare_wingbeats(shifted, sw)
    assert c["shift_deg"] == pytest.approx(310.0)  # shifted at c is sw at c + 50°
    assert c["shoulder_rms_deg"] < 1e-9 and c["radius_rms_deg"] < 1e-9
    assert c["radius_swing_deg"] == pytest.approx(c["reference_radius_swing_deg"])


def test_a_refined_shift_recovers_a_shift_between_the_samples():
    wl = analysis.wing_linkages(load_design("ks7"))
    sw = analysis.sweep_wing(wl, points=72)
    shifted = analysis.sweep_wing(wl, points=72, crank0_rad=math.radians(52.3))
    grid = analysis.compare_wingbeats(shifted, sw)
    c = analysis.compare_wingbeats(shifted, sw, refine=True)
    assert grid["shift_deg"] == pytest.approx(310.0)  # the nearest grid shift, 5° steps
    assert grid["radius_rms_deg"] > 1.0
    assert c["shift_deg"] == pytest.approx(360.0 - 52.3, abs=1e-6)
    assert c["shoulder_rms_deg"] < 1e-6 and c["radius_rms_deg"] < 1e-6
    # on the grid the refinement keeps the grid's shift
    on_grid = analysis.sweep_wing(wl, points=72, crank0_rad=math.radians(50.0))
    assert analysis.compare_wingbeats(on_grid, sw, refine=True)["shift_deg"] == pytest.approx(
        310.0, abs=1e-9
    )


def test_wingbeat_errors_are_the_difference_with_the_shifted_reference():
    wl = analysis.wing_linkages(load_design("mimic"))
    sw = analysis.sweep_wing(wl, points=36)
    ref = analysis.sweep_wing(analysis.wing_linkages(load_design("ks7")), points=36)
    shift, errors = analysis.wingbeat_errors(sw, ref)
    k = round(shift / 10.0)
    turns = 360.0 * np.round(
        (np.degrees(ref.shoulder).mean() - np.degrees(sw.shoulder).mean()) / 360.0
    )
    assert np.allclose(
        errors[0], np.degrees(sw.shoulder) + turns - np.roll(np.degrees(ref.shoulder), k)
    )
    c = analysis.compare_wingbeats(sw, ref)
    assert c["shoulder_rms_deg"] == pytest.approx(np.sqrt((errors[0] ** 2).mean()))


def test_mimic_flaps_like_ks7_within_the_fit_bounds():
    """Issue 8's acceptance, as `aerobat linkage sweep --design mimic --compare ks7` shows it."""
    c = analysis.compare_wingbeats(
        analysis.sweep_wing(analysis.wing_linkages(load_design("mimic"))),
        analysis.sweep_wing(analysis.wing_linkages(load_design("ks7"))),
    )
    assert c["shoulder_rms_deg"] <= 6.0 and c["radius_rms_deg"] <= 8.0
    assert c["radius_swing_deg"] >= 100.0


def test_sweeps_of_different_lengths_are_not_compared():
    wl = analysis.wing_linkages(load_design("ks7"))
    with pytest.raises(ValueError, match="same points"):
        analysis.compare_wingbeats(
            analysis.sweep_wing(wl, points=36), analysis.sweep_wing(wl, points=72)
        )
