"""The accuracy measure (aerobat.accuracy): a flight's error against its converged reference."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from aerobat import accuracy
from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat.flight import simulate


@pytest.fixture(scope="module")
def short_flight():
    settings = accuracy.seed_flight("mimic", t_end_s=0.05)
    return settings, simulate("mimic", settings)


def _shifted(traj, name, delta):
    data = dict(traj.data)
    data[name] = data[name] + delta
    return dataclasses.replace(traj, data=data)


def test_a_flight_has_no_error_against_itself(short_flight):
    _, traj = short_flight
    err = accuracy.relative_error(traj, traj)
    assert set(err) == {*accuracy.SIGNALS, "max"}
    assert all(v == 0.0 for v in err.values())


def test_the_error_is_the_largest_deviation_over_the_signals_range(short_flight):
    _, traj = short_flight
    span = np.ptp(traj["v_W"][:, 2])
    bumped = _shifted(traj, "v_W", np.array([0.0, 0.0, 1e-3 * span]))
    err = accuracy.relative_error(bumped, traj)
    assert err["v_W"] == pytest.approx(1e-3, rel=1e-9)
    assert err["max"] == err["v_W"] and err["pitch"] == 0.0 and err["x_W"] == 0.0


def test_flights_sampled_at_other_times_are_refused(short_flight):
    settings, traj = short_flight
    coarse = simulate("mimic", settings.with_overrides(sim={"save_every": 20}))
    with pytest.raises(ValueError, match="reference_settings"):
        accuracy.relative_error(coarse, traj)


def test_the_reference_flies_the_same_sample_times_at_its_own_step(short_flight):
    settings, traj = short_flight
    ref_settings = accuracy.reference_settings(settings, dt_s=2.5e-5)
    assert ref_settings.sim.dt_s == 2.5e-5 and ref_settings.sim.save_every == 40
    ref = simulate("mimic", ref_settings)
    np.testing.assert_allclose(ref["t"], traj["t"], atol=1e-12)
    # 50 ms from rest: the default step agrees with a step 4 times smaller to well below 1e-4
    assert accuracy.relative_error(traj, ref)["max"] < 1e-4


def test_a_reference_step_that_does_not_divide_the_sample_spacing_is_refused():
    with pytest.raises(ValueError, match="whole number"):
        accuracy.reference_settings(Settings(), dt_s=3e-5)


def test_the_cases_fly_the_designs_published_gait():
    d = load_design("mimic")
    ref = d.reference
    open_loop = accuracy.seed_flight(d)
    assert open_loop.control.fdc_ref_mm == ref.fdc_ref_mm
    assert open_loop.sim.pitch_deg == ref.pitch_deg
    assert open_loop.sim.t_end_s == accuracy.FLIGHT_T_END_S
    assert open_loop.control.controller == "open"
    closed = accuracy.seed_flight(d, closed_loop=True, side_wind=True)
    assert closed.control.controller == "pitch"
    assert closed.control.pitch_ref_deg == ref.pitch_deg
    assert closed.control.kc_mm_per_deg == tuple(ref.kc_mm_per_deg[n] for n in d.fdcs)
    assert closed.aero.wind_m_s == accuracy.SIDE_WIND_M_S


def test_a_design_without_a_reference_flies_its_nominal_fdcs():
    d = load_design(Path(__file__).parent / "data" / "designs" / "new_user_two_fourbars.toml")
    assert d.reference is None
    s = accuracy.seed_flight(d, closed_loop=True)
    assert s.control.fdc_ref_mm == {n: f.nominal_mm for n, f in d.fdcs.items()}
    assert s.control.kc_mm_per_deg is None  # nothing published: the base's (none)


def test_the_error_falls_with_the_step_and_a_step_above_the_rods_limit_is_refused():
    settings = accuracy.seed_flight("mimic", t_end_s=0.05)
    errors, reference = accuracy.step_study(
        "mimic", settings, [1e-3, 1e-4, 5e-5], reference_dt_s=1.25e-5
    )
    assert reference.ok
    assert isinstance(errors[1e-3], str) and errors[1e-3].startswith("refused")
    assert 0.0 < errors[5e-5]["max"] < errors[1e-4]["max"]
