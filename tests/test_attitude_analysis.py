"""aerobat.attitude: the linear tools on known systems, the still-air frame, wind steps, and
the attitude law's flights in a crosswind (a short version of docs/attitude.md's)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerobat import attitude as A
from aerobat import dynamics as dyn
from aerobat import lawdesign, pitchlaw
from aerobat import sim as S
from aerobat import wingbeat as wb
from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat.flight import simulate
from aerobat.gains import AttitudeGains, design_sha256

SEED_GAIT = {"l3b": 7.8, "l3c": 10.5, "l8b": 6.2, "l10b": 7.2}
#: a gain `synthesize_attitude` designed for the seed's gait (docs/attitude.md, first pass):
#: input data of the flights below, not a result they check
GAIN_MM = [
    [0.0567, -0.0407, -0.001, 0.0, -0.0086],
    [0.0991, -0.0408, -0.0027, 0.0, 0.0083],
    [0.0931, 0.0201, 0.0002, 0.0, 0.002],
    [0.1281, -0.0138, -0.001, 0.0, 0.0111],
]
PITCH_REF_DEG = 16.24


def _lifted(rng, pieces=3, n=3, k=2, names=("roll", "roll rate", "yaw rate")):
    return A.LateralLifted(
        a=rng.normal(size=(pieces, n, n)) * 0.5,
        b=rng.normal(size=(pieces, n, k)),
        names=list(names),
        input_names=[f"u{i}" for i in range(k)],
        scale=np.ones(n),
    )


def test_pbh_is_zero_exactly_for_the_mode_no_input_moves():
    a = np.diag([1.2, 0.5])
    b = np.array([[1.0], [0.0]])
    lam, sig = A.pbh(a, b)
    assert lam[0] == pytest.approx(1.2) and sig[0] > 0.1
    assert lam[1] == pytest.approx(0.5) and sig[1] == pytest.approx(0.0, abs=1e-15)


def test_the_lifted_products_are_the_pieces_composed():
    rng = np.random.default_rng(0)
    lf = _lifted(rng)
    a_h, b_h = lf.held()
    a0, a1, a2 = lf.a
    b0, b1, b2 = lf.b
    np.testing.assert_allclose(a_h, a2 @ a1 @ a0, atol=1e-13)
    np.testing.assert_allclose(b_h, a2 @ a1 @ b0 + a2 @ b1 + b2, atol=1e-13)
    g = rng.normal(size=(2, 3))
    np.testing.assert_allclose(
        lf.closed_loop(g), (a2 - b2 @ g) @ (a1 - b1 @ g) @ (a0 - b0 @ g), atol=1e-13
    )
    u = rng.normal(size=(3, 2))  # one input per piece
    z = np.zeros(3)
    for a, b, ui in zip(lf.a, lf.b, u, strict=True):
        z = a @ z + b @ ui
    np.testing.assert_allclose(lf.reachability() @ u.ravel(), z, atol=1e-12)


def test_the_projection_onto_every_state_is_the_lqr_gain():
    """Measuring the whole (3-state) state, one piece: the trace-optimal static gain is the
    discrete LQR gain (it minimises xᵀ P x for every x)."""
    rng = np.random.default_rng(2)
    lf = _lifted(rng, pieces=1)
    q, r = np.eye(3), 0.5
    k_lqr, _ = lawdesign.lqr(lf.a[0], lf.b[0], q, r * np.eye(2))
    g, m_cl = A.project_gain(lf, q, r, k_lqr + 0.05 * rng.normal(size=k_lqr.shape), 100.0)
    np.testing.assert_allclose(g, k_lqr, atol=1e-4)
    np.testing.assert_allclose(m_cl, lf.a[0] - lf.b[0] @ g, atol=1e-12)


def test_a_steady_wind_is_still_air_seen_from_a_moving_frame():
    """At rest over the ground in a wind w is moving at −w through still air: the attitude,
    the rates and the relative velocity are the same (module docstring of aerobat.attitude)."""
    design = load_design("mimic")
    wind = np.array([-2.0, 0.5, 0.0])
    base = Settings().with_overrides(sim={"roll_deg": 5.0, "pitch_deg": 20.0})
    windy = S.pack_model(design, base.with_overrides(aero={"wind_m_s": tuple(wind)}))
    still = S.pack_model(design, base.with_overrides(aero={"wind_m_s": (0.0, 0.0, 0.0)}))
    y0 = still.y0.copy()
    y0[dyn.Y_V + 4 : dyn.Y_V + 7] = -wind
    n = 300
    _, s1, _, y1, r1, _ = S.rollout(
        windy.model, windy.y0, windy.r0, windy.q1_0, 1e-4, n, n, 0.0, False
    )
    _, s2, _, y2, r2, _ = S.rollout(still.model, y0, still.r0, still.q1_0, 1e-4, n, n, 0.0, False)
    assert s1 == s2 == dyn.STATUS_OK
    np.testing.assert_allclose(r1, r2, atol=1e-12)
    np.testing.assert_allclose(y1[dyn.Y_V + 7 : dyn.Y_V + 10], y2[dyn.Y_V + 7 :][:3], atol=1e-9)
    np.testing.assert_allclose(
        y1[dyn.Y_V + 4 : dyn.Y_V + 7] - wind, y2[dyn.Y_V + 4 : dyn.Y_V + 7], atol=1e-11
    )


def test_wind_steps_that_change_nothing_give_the_flight_of_simulate():
    design = load_design("mimic")
    s = Settings().with_overrides(sim={"t_end_s": 0.03, "roll_deg": 3.0})
    a = simulate(design, s)
    b = A.fly_with_wind_steps(design, s, [(0.01, s.aero.wind_m_s), (0.02, s.aero.wind_m_s)])
    for name in ("x_W", "R_WB", "omega_B", "fdc_length"):
        assert np.array_equal(a[name], b[name]), name
    with pytest.raises(ValueError, match="inside the flight"):
        A.fly_with_wind_steps(design, s, [(0.5, (0.0, 0.0, 0.0))])


@pytest.fixture(scope="module")
def short_flights():
    design = load_design("mimic")
    k = A.with_lateral(A.pitch_gain_mm(np.array(GAIN_MM)[:, 1], 4), np.array(GAIN_MM)[:, [0, 2, 4]])
    gains = AttitudeGains(
        design.name, design_sha256(design), tuple(design.fdcs), k,
        pitch_ref_deg=PITCH_REF_DEG, fdc_ref_mm=SEED_GAIT,
    )  # fmt: skip
    return A.attitude_flights(design, gains, t_end_s=2.5, gust=(1.5, 0.3, (0.0, 1.0, 0.0)))


def test_the_attitude_law_brings_roll_back_in_a_crosswind_where_the_open_loop_does_not(
    short_flights,
):
    closed = short_flights["attitude law"]
    opened = short_flights["open loop"]
    assert closed["trajectory"].ok
    roll_c = closed["metrics"]["roll_deg"]
    roll_o = opened["metrics"]["roll_deg"]
    # from 10° of roll and 1 rad/s of yaw rate: within 3° (wingbeat mean) from 2 s
    assert roll_c["within"] and roll_c["max_error_from"] <= A.ANGLE_TOL_DEG
    assert closed["metrics"]["pitch_deg"]["within"]
    assert abs(closed["metrics"]["yaw_rate_rad_s"]["final_mean"]) < 0.1
    assert not opened["metrics"]["held"]
    assert (roll_o["max_error_from"] or math.inf) > 3 * roll_c["max_error_from"]


def test_a_gust_shows_in_the_flight_and_is_reported(short_flights):
    gust = short_flights["attitude law, gust"]
    steps = gust["wind_steps"]
    assert steps[0][0] == 1.5 and steps[1][0] == pytest.approx(1.8)
    m = gust["metrics"]["roll_deg"]
    calm = short_flights["attitude law"]["trajectory"]
    moved = np.abs(gust["trajectory"]["x_W"][-1, 1] - calm["x_W"][-1, 1])
    assert moved > 0.01  # 0.3 s of 1 m/s side wind moves the robot sideways
    assert "recovered_after_s" in m and m["max_error_after_gust"] is not None
    table = A.flights_table(short_flights)
    assert table.count("\n") == 1 + len(short_flights)
    assert "attitude law, gust" in A.gust_table(short_flights)


@pytest.mark.slow
def test_the_lifted_model_with_the_gain_in_the_loop_predicts_the_kernels_lateral_block():
    """The prediction synthesize_attitude reports: the lateral block lifted (10 pieces) with
    the gain in the kernel's loop, composed, against the kernel's one-wingbeat lateral block at
    the same orbit (the seed's gait, still air): within 0.02 in max |λ|, inside the unit circle
    where the open loop's is outside."""
    design = load_design("mimic")
    kc = np.array(GAIN_MM)[:, 1]
    s = Settings().with_overrides(
        control={"fdc_ref_mm": SEED_GAIT}, sim={"pitch_deg": 33.0}, aero={"model": "smooth"}
    )
    opened = wb.solve_orbit(design, s, symmetric=True)
    assert opened.fp.converged
    path = [
        pitchlaw.law(s, f * kc * 180 / math.pi, math.radians(PITCH_REF_DEG)) for f in (0.5, 1.0)
    ]
    solved = wb.continue_orbit(
        design, path, opened.fp.x, opened.wmap, symmetric=True, label="c", before=s
    )
    assert solved is not None and solved.fp.converged
    gain = A.with_lateral(A.pitch_gain_mm(kc, 4), np.array(GAIN_MM)[:, [0, 2, 4]])
    _, full = A.air_maps(design, s.attitude_law(gain, PITCH_REF_DEG), solved.wmap)
    _, full_open = A.air_maps(design, s.with_overrides(control={"controller": "open"}), solved.wmap)
    e, _, _ = full.symmetry_bases()
    x = e @ A.to_air(solved.wmap, solved.fp.x)
    lifted = A.lateral_lifted(full, x, pieces=10)
    predicted = A._rho(lifted.closed_loop(np.zeros((4, len(lifted.names)))))
    lat, _ = wb.lateral_block(full, x, wb.FD_STEP["smooth"])
    lat_open, _ = wb.lateral_block(full_open, x, wb.FD_STEP["smooth"])
    computed = float(np.max(np.abs(np.linalg.eigvals(lat))))
    assert abs(predicted - computed) <= 0.02
    assert computed < 1.0 < float(np.max(np.abs(np.linalg.eigvals(lat_open))))
