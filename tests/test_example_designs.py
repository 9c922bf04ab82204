"""Designs a user brings: the shipped example (examples/designs/oneloop.toml, a single four-bar
driving finite rods) and a new user's file (tests/data/designs/new_user_two_fourbars.toml, two
four-bars in series with zero-length bushings). Each loads, revolves at every FDC corner with
its transmission angles clear of a toggle, swings its wing as docs/designs.md says, and flies."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from aerobat.analysis import compare_wingbeats, sweep_wing, wing_linkages
from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat.flight import simulate
from aerobat.linkage import build
from aerobat.synthesis import corner_settings, failing_corners, transmission_angles

ROOT = Path(__file__).resolve().parents[1]
ONELOOP = ROOT / "examples" / "designs" / "oneloop.toml"
NEW_USER = ROOT / "tests" / "data" / "designs" / "new_user_two_fourbars.toml"
DESIGNS = {"oneloop": ONELOOP, "new_user": NEW_USER}

#: the smallest transmission angle a design may reach at any corner (the fit's criterion)
MIN_TRANSMISSION_DEG = 5.0
#: tolerance of the sweep figures quoted in docs/designs.md (printed to 0.1°)
SWEEP_TOL_DEG = 0.1
#: what the massed wing may lag the rigid linkage's range in a short flight (deg)
FOLLOW_TOL_DEG = 2.0


@pytest.fixture(scope="module", params=list(DESIGNS))
def design(request):
    return load_design(DESIGNS[request.param])


def test_every_number_of_the_example_designs_has_a_source(design):
    assert all(v.source for v in design.lengths.values())
    assert all(f.source and f.bounds_source for f in design.fdcs.values())
    assert all(s.source for s in design.stationary.values())
    assert all(r.source for r in design.rods)


@pytest.mark.parametrize("system", ["ks", "rigid"])
def test_every_fdc_corner_revolves(design, system):
    assert len(corner_settings(design)) == 3 ** len(design.fdcs)
    assert failing_corners(design, system) == []


def test_transmission_angles_stay_clear_of_a_toggle_at_every_corner(design):
    lk = build(design, "rigid")
    worst = min(
        float(np.degrees(transmission_angles(lk, lk.sweep(c, points=180)[1]).min()))
        for c in corner_settings(design)
    )
    assert worst >= MIN_TRANSMISSION_DEG


def _angles_deg(design):
    sw = sweep_wing(wing_linkages(design))
    return sw, np.degrees(sw.shoulder), np.degrees(sw.shoulder + sw.elbow)


def test_the_new_users_wing_flaps_tens_of_degrees():
    sw, shoulder, radius = _angles_deg(load_design(NEW_USER))
    assert (shoulder.min(), shoulder.max()) == pytest.approx((-60.5, 17.5), abs=SWEEP_TOL_DEG)
    assert np.ptp(radius) == pytest.approx(120.0, abs=SWEEP_TOL_DEG)
    assert np.max(sw.residual) < 1e-12


def test_oneloop_flaps_like_the_lab_wing_extended_down_folded_up():
    design = load_design(ONELOOP)
    sw, _, _ = _angles_deg(design)
    assert np.max(sw.residual) < 1e-12
    ks7 = sweep_wing(wing_linkages(load_design("ks7")))
    c = compare_wingbeats(sw, ks7)
    # docs/designs.md: 4.99° and 7.19° RMS against ks7, radius swing 110.1° (ks7 115.2°)
    assert c["shoulder_rms_deg"] < 5.5 and c["radius_rms_deg"] < 7.5
    assert c["radius_swing_deg"] == pytest.approx(110.1, abs=SWEEP_TOL_DEG)
    # span (shoulder to tip) over its full length: stretched in the downstroke, folded in the
    # upstroke (DESIGN.md §2)
    span = np.hypot(*(sw.radius_path - sw.point_path(sw.humerus, sw.shoulder_joint)).T)
    full = 1e-3 * (50.0 + 90.0)
    assert np.median(span[sw.downstroke]) / full > 0.9
    assert span[~sw.downstroke].min() / full < 0.75


def test_each_fdc_of_oneloop_moves_the_wing_by_degrees():
    design = load_design(ONELOOP)
    wl = wing_linkages(design)
    _, shoulder0, radius0 = _angles_deg(design)
    base = np.array([shoulder0.min(), shoulder0.max(), radius0.min(), radius0.max()])
    for name, f in design.fdcs.items():
        moved = 0.0
        for mm in (f.min_mm, f.max_mm):
            sw = sweep_wing(wl, wl.fdc_vector({name: mm}))
            s, r = np.degrees(sw.shoulder), np.degrees(sw.shoulder + sw.elbow)
            moved = max(moved, np.abs(np.array([s.min(), s.max(), r.min(), r.max()]) - base).max())
        assert moved >= 5.0, name


@pytest.mark.parametrize(
    ("name", "dt_s"),
    [
        ("oneloop", 1e-4),  # its rods allow the nominal step
        ("new_user", 1e-4 / 7),  # its bushings fail at 1e-4 s (docs/bring-your-own-robot.md)
    ],
)
def test_a_short_open_loop_flight_of_each_design_follows_its_linkage_at_its_automatic_step(
    name, dt_s
):
    design = load_design(DESIGNS[name])
    settings = Settings().with_overrides(sim={"t_end_s": 0.2, "pitch_deg": 33.0})
    traj = simulate(design, settings)
    assert traj.ok, traj.reason
    assert traj.dt_s == pytest.approx(dt_s, rel=1e-12)
    assert np.max(traj["loop_residual"]) < 1e-9
    _, shoulder, radius = _angles_deg(design)
    late = traj["t"] >= 0.1  # after the crank's spin-up
    flown_s = np.degrees(traj["theta_shoulder"][late, 0])
    flown_r = flown_s + np.degrees(traj["theta_elbow"][late, 0])
    assert np.ptp(flown_s) == pytest.approx(np.ptp(shoulder), abs=FOLLOW_TOL_DEG)
    assert np.ptp(flown_r) == pytest.approx(np.ptp(radius), abs=FOLLOW_TOL_DEG)
