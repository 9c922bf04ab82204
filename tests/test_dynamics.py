"""The flight model's invariants and closed-form references (STYLE.md test list)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerobat import dynamics as dyn
from aerobat import sim
from aerobat.aero import (
    BETA_ROUNDOFF,
    drag_coefficient,
    drag_coefficient_fit,
    lift_coefficient,
    lift_coefficient_fit,
    strip_force_np,
)
from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat.flight import simulate
from aerobat.integrate import (
    RK4_A,
    RK4_B,
    RK4_C,
    RK4_ORDER,
    evaluate_terms,
    mirror_symmetric,
)

G = 9.81


def packed(design="mimic", **sections):
    return sim.pack_model(load_design(design), Settings().with_overrides(**sections))


def run(p, n_steps=None, save_every=1):
    samples, status, _n_done, *_ = sim.rollout(
        p.model, p.y0, p.r0, p.q1_0, p.dt, n_steps or p.n_steps, save_every, 0.0, True
    )
    assert status == dyn.STATUS_OK, sim.STATUS_TEXT[status]
    return samples


def random_state(p, rng):
    y = p.y0.copy()
    y[dyn.Y_TH : dyn.Y_TH + 4] += rng.normal(scale=0.1, size=4)
    y[dyn.Y_V : dyn.Y_V + 10] = rng.normal(scale=[3, 3, 3, 3, 1, 1, 1, 2, 2, 2])
    y[dyn.Y_CRANK_RATE : dyn.Y_CRANK_RATE + 2] = 2 * math.pi * 10
    r = sim.rot_y(0.3) @ sim.rot_y(0.0)
    axis = rng.normal(size=3)
    from aerobat.so3 import expm_so3

    r = expm_so3(axis / np.linalg.norm(axis) * 0.7)
    return y, r


def test_rk4_tableau_is_consistent():
    assert np.allclose(RK4_C, RK4_A.sum(axis=1))
    assert RK4_B.sum() == pytest.approx(1.0)
    assert RK4_B @ RK4_C == pytest.approx(0.5)
    assert RK4_ORDER == 4


@pytest.mark.parametrize("design", ["mimic", "ks7"])
def test_mass_matrix_is_symmetric_positive_definite(design):
    p = packed(design)
    rng = np.random.default_rng(3)
    for _ in range(5):
        y, r = random_state(p, rng)
        mass = evaluate_terms(p.model, y, r, p.q1_0).mass
        assert np.allclose(mass, mass.T, atol=1e-15)
        assert np.linalg.eigvalsh(mass).min() > 0


@pytest.mark.parametrize("design", ["mimic", "ks7"])
def test_free_fall_com_accelerates_at_minus_g(design):
    p = packed(design, aero={"enabled": False}, sim={"t_end_s": 0.05})
    out = run(p, save_every=10)
    t = out[:, sim.C_T]
    com = out[:, sim.C_COM : sim.C_COM + 3]
    expected = com[0] + np.outer(-0.5 * G * t**2, [0, 0, 1])
    assert np.allclose(com, expected, atol=1e-9)
    # momentum is a nonlinear function of the state: RK4 keeps it to its truncation error
    # (2e-8 kg m/s for ks7's stiff bushings at dt 1e-4, 1.4e-9 at dt/2)
    assert np.allclose(out[:, sim.C_P + 2], -G * t * 0.028, rtol=0.0, atol=5e-8)


def _momentum_drift(design, dt):
    p = packed(design, aero={"enabled": False}, sim={"t_end_s": 0.05, "gravity": False, "dt_s": dt})
    # start tumbling and drifting, so the invariants are not trivially zero
    p.y0[dyn.Y_V + 4 : dyn.Y_V + 10] = [0.3, -0.2, 0.1, 2.0, -1.0, 3.0]
    out = run(p, save_every=10)
    momentum = out[:, sim.C_P : sim.C_P + 3]
    ang = out[:, sim.C_PI : sim.C_PI + 3]
    assert np.abs(out[:, sim.C_SHOULDER]).max() > 0.5  # the wings did flap
    return (
        np.abs(momentum - momentum[0]).max() / np.abs(momentum[0]).max(),
        np.abs(ang - ang[0]).max() / np.abs(ang[0]).max(),
    )


@pytest.mark.parametrize("design", ["mimic", "ks7"])
def test_momenta_constant_while_flapping_without_aero_and_gravity(design):
    """P and Π are invariants of the model; RK4 keeps them to its truncation error, which
    falls by about 2⁴ when dt halves (so no force in the model leaks momentum). mimic's stiff
    rods (1e6 N/m) drift 2e-6 at dt 1e-4 and 1.4e-7 at dt/2."""
    coarse = _momentum_drift(design, 1e-4)
    fine = _momentum_drift(design, 5e-5)
    for c, f in zip(coarse, fine, strict=True):
        assert f < 1e-6
        assert c / f > 10.0


def _energy_drift(dt):
    p = packed(
        "mimic",
        aero={"enabled": False},
        # the rods of 3e4 N/m (not the default 3e5) keep the dt of this check affordable
        springs={
            "rod_k_n_m": 3e4,
            "rod_b_ns_m": 0.0,
            "shoulder_b_nms_rad": 0.0,
            "elbow_b_nms_rad": 0.0,
        },
        sim={"t_end_s": 0.02, "dt_s": dt},
    )
    p.model.s[dyn.S_OMEGA_REF] = 0.0  # the crank stays where it is
    p.y0[dyn.Y_TH] += 0.05  # deflect the wing against its rods
    p.y0[dyn.Y_TH + 3] -= 0.03
    out = run(p, save_every=10)
    assert np.ptp(out[:, sim.C_SHOULDER]) > 0.01 and np.ptp(out[:, sim.C_CRANK]) == 0.0
    return np.ptp(out[:, sim.C_E]) / np.abs(out[:, sim.C_E]).max()


def test_energy_constant_with_drive_frozen_and_dampers_off():
    """With gravity on and the crank frozen, no damping: energy is conserved to RK4's
    truncation error, which falls by about 2⁵ when dt halves."""
    coarse, fine = _energy_drift(2e-5), _energy_drift(1e-5)
    assert fine < 1e-6
    assert coarse / fine > 16.0


def test_rotation_stays_on_so3():
    p = packed("mimic", aero={"enabled": True}, sim={"t_end_s": 0.2, "gravity": False})
    p.y0[dyn.Y_V + 7 : dyn.Y_V + 10] = [5.0, -3.0, 7.0]
    out = run(p, save_every=100)
    for row in out:
        r = row[sim.C_R : sim.C_R + 9].reshape(3, 3)
        assert np.abs(r.T @ r - np.eye(3)).max() < 1e-12
        assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-12)


def test_mirror_symmetric_flapping_gives_no_side_force_roll_or_yaw():
    p = packed("mimic", sim={"t_end_s": 0.2, "pitch_deg": 20.0})
    out = run(p, save_every=20)
    assert np.abs(out[:, sim.C_AERO + 1]).max() < 1e-12
    assert np.abs(out[:, sim.C_X + 1]).max() < 1e-12
    assert np.abs(out[:, sim.C_W]).max() < 1e-10  # roll rate
    assert np.abs(out[:, sim.C_W + 2]).max() < 1e-10  # yaw rate
    assert np.abs(out[:, sim.C_AERO + 2]).max() > 1e-3  # and there were aero forces


def _flight(mirror_fast_path, **aero):
    settings = Settings().with_overrides(
        sim={"t_end_s": 0.1, "pitch_deg": 33.0, "mirror_fast_path": mirror_fast_path},
        aero=aero,
    )
    return simulate("mimic", settings)


FLIGHT_ARRAYS = ("x_W", "v_W", "pitch", "theta_shoulder", "theta_elbow", "aero_force_W", "energy")


def test_mirror_fast_path_equals_the_flight_with_both_wings_computed():
    """One wing mirrored, solved in the 5 symmetric unknowns, against both wings in 10."""
    fast, full = _flight(True), _flight(False)
    assert fast.ok and full.ok
    for name in FLIGHT_ARRAYS:
        a, b = getattr(fast, name), getattr(full, name)
        assert np.abs(a - b).max() <= 1e-11 * np.abs(b).max(), name


def test_mirror_fast_path_keeps_a_symmetric_flight_exactly_symmetric():
    fast = _flight(True)
    assert np.array_equal(fast.theta_shoulder[:, 0], fast.theta_shoulder[:, 1])
    assert np.array_equal(fast.theta_elbow[:, 0], fast.theta_elbow[:, 1])
    assert np.all(fast.v_W[:, 1] == 0.0)
    # the saved aero force is observed with both wings: their side forces cancel to rounding
    assert np.abs(fast.aero_force_W[:, 1]).max() < 1e-15
    assert np.all(fast.omega_B[:, 0] == 0.0) and np.all(fast.omega_B[:, 2] == 0.0)
    assert np.ptp(fast.pitch) > 0.1  # it did pitch


def test_mirror_fast_path_is_not_taken_in_an_asymmetric_flight():
    """A side wind breaks the symmetry: the flag then changes nothing, bit for bit."""
    fast, full = _flight(True, wind_m_s=(-2.0, 0.3, 0.0)), _flight(False, wind_m_s=(-2.0, 0.3, 0.0))
    for name in FLIGHT_ARRAYS:
        assert np.array_equal(getattr(fast, name), getattr(full, name)), name
    p = packed("mimic", sim={"pitch_deg": 33.0})
    terms = evaluate_terms(p.model, p.y0, p.r0, p.q1_0)
    q1, qd1 = terms.q1, terms.qd1
    assert mirror_symmetric(p.model, p.y0, p.r0, q1, qd1)
    rolled = p.r0 @ np.array([[1.0, 0.0, 0.0], [0.0, 0.8, -0.6], [0.0, 0.6, 0.8]])
    assert not mirror_symmetric(p.model, p.y0, rolled, q1, qd1)


def test_zero_relative_airspeed_gives_zero_aero_force():
    """The body drifting with the wind, wings still: no strip moves through the air."""
    wind = (-2.0, 0.5, 0.3)
    p = packed("mimic", aero={"wind_m_s": wind})
    y = p.y0.copy()
    y[dyn.Y_V + 4 : dyn.Y_V + 7] = wind
    terms = evaluate_terms(p.model, y, p.r0, p.q1_0)
    assert np.abs(terms.aero_force_W).max() < 1e-15 and np.abs(terms.q_aero).max() < 1e-15


def test_ks7_massed_wing_takes_the_shape_of_its_fdc_references():
    """ks7's FDCs L3b, L3c shape its humerus: the massed copy is built at the references, so a
    run started at rest with L3b away from nominal starts with unstretched rods."""
    p = packed(
        "ks7",
        control={"fdc_ref_mm": {"L3b": 15.0}},
        aero={"enabled": False},
        sim={"gravity": False},
    )
    ydot = evaluate_terms(p.model, p.y0, p.r0, p.q1_0).ydot
    assert np.abs(ydot[dyn.Y_V : dyn.Y_V + 10]).max() < 1e-3


def test_long_runs_keep_closing_the_loops_at_large_crank_angles():
    p = packed("mimic", aero={"enabled": False})
    y = p.y0.copy()
    turns = 2 * math.pi * 2000  # 200 s of flapping at 10 Hz
    y[dyn.Y_CRANK : dyn.Y_CRANK + 2] += turns
    q1 = p.q1_0.copy()
    for k in p.model.ks.crank_link:
        q1[:, k] += turns
    assert evaluate_terms(p.model, y, p.r0, q1).status == dyn.STATUS_OK


def test_aero_force_scales_with_rho_and_speed_squared():
    rng = np.random.default_rng(5)
    p = packed("mimic")
    y, r = random_state(p, rng)
    f1 = evaluate_terms(p.model, y, r, p.q1_0).aero_force_W
    dense = packed("mimic", physical={"rho_kg_m3": 2 * 1.225})
    f2 = evaluate_terms(dense.model, y, r, p.q1_0).aero_force_W
    assert np.allclose(f2, 2 * f1, rtol=1e-12)
    windy = packed("mimic", aero={"wind_m_s": (-6.0, 0.0, 0.0)})
    fast = y.copy()
    fast[dyn.Y_V : dyn.Y_V + 10] *= 3.0  # the KS rates too: every velocity three times
    fast[dyn.Y_CRANK_RATE : dyn.Y_CRANK_RATE + 2] *= 3.0
    f3 = evaluate_terms(windy.model, fast, r, p.q1_0).aero_force_W
    assert np.allclose(f3, 9 * f1, rtol=1e-10)


def test_strip_force_is_lift_and_drag_of_the_fits():
    # plate normal z, chord x; moving forward and down at β = −30°
    v = np.array([math.cos(math.radians(30)), 0.0, -math.sin(math.radians(30))]) * 4.0
    f = strip_force_np(v, [0, 0, 1], [1, 0, 0], rho=1.2, area=0.01)
    q = 0.5 * 1.2 * 16.0 * 0.01
    beta = math.radians(-30.0)  # the flat-plate extension: C_L odd, C_D even
    assert lift_coefficient(beta) == -lift_coefficient(-beta)
    assert drag_coefficient(beta) == drag_coefficient(-beta)
    drag = -q * drag_coefficient(beta) * v / 4.0
    lift_dir = np.array([-math.sin(math.radians(30)), 0.0, -math.cos(math.radians(30))])
    lift = q * lift_coefficient(beta) * lift_dir
    assert np.allclose(f, lift + drag, atol=1e-15)
    assert f[2] > 0  # the downstroke lifts
    assert lift_coefficient(math.radians(45.6)) == pytest.approx(1.805, abs=1e-3)


def test_compiled_coefficients_equal_the_fit_formulas_over_the_measured_range():
    """The kernel's piecewise polynomials in tan(β/2) against seed eq. 17 as printed."""
    for beta in np.linspace(0.0, math.pi / 2, 20001):
        assert abs(lift_coefficient(beta) - lift_coefficient_fit(beta)) < 3e-14
        assert abs(drag_coefficient(beta) - drag_coefficient_fit(beta)) < 3e-14
        assert lift_coefficient(-beta) == (
            -lift_coefficient(beta) if beta > BETA_ROUNDOFF else lift_coefficient(beta)
        )


def test_strip_sum_converges_to_the_analytic_rotating_plate_force():
    """A plate of span s spinning about its root at ω, in still air at β = −90° everywhere:
    exact force ½ ρ C_D(−90°) c ω² s³/3 along −n; the midpoint strip sum errs by O(1/n²)."""
    s, c, rho, w = 0.1, 0.2, 1.2, 30.0
    exact = 0.5 * rho * drag_coefficient(math.radians(-90)) * c * w**2 * s**3 / 3
    errs = []
    for n in (5, 10, 20, 40):
        total = np.zeros(3)
        for k in range(n):
            r = (k + 0.5) / n * s
            total += strip_force_np([0, 0, -w * r], [0, 0, 1], [1, 0, 0], rho, c * s / n)
        # at β = −90° lift is along ∓t (chord): the sum's normal part is the drag
        errs.append(abs(total[2] - exact) / exact)
    slopes = np.diff(np.log(errs)) / np.log(2)
    assert np.all(slopes < -1.9)
    assert errs[-1] < 1e-3


def test_rk4_converges_at_fourth_order():
    """Final-state error against a fine reference over 0.02 s: log–log slope ≈ 4.

    Aerodynamics off: the strip model switches its leading edge and lift direction where a
    strip's in-plane velocity changes sign, and no fixed-step method keeps its order across
    such switches (docs/model.md)."""
    t_end = 0.02
    finals = {}
    for dt in (4e-4, 2e-4, 1e-4, 5e-5, 1.25e-5):
        p = packed(
            "mimic",
            sim={"t_end_s": t_end, "dt_s": dt, "pitch_deg": 10.0},
            # soft, lightly damped rods (ks7's damping): the rods allow RK4 every step here
            springs={"rod_k_n_m": 3e3, "rod_b_ns_m": 5.0},
            aero={"enabled": False},
        )
        p.y0[dyn.Y_CRANK_RATE : dyn.Y_CRANK_RATE + 2] = 2 * math.pi * 10
        p.y0[dyn.Y_V + 4 : dyn.Y_V + 10] = [1.0, 0.0, 0.5, 0.0, 2.0, 0.0]
        n = round(t_end / dt)
        _, status, _, y, r, _ = sim.rollout(p.model, p.y0, p.r0, p.q1_0, dt, n, n, 0.0, False)
        assert status == 0
        finals[dt] = np.concatenate([y[: dyn.Y_CRANK], r.ravel()])
    ref = finals.pop(1.25e-5)
    dts = np.array(sorted(finals))
    errs = np.array([np.abs(finals[d] - ref).max() for d in dts])
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert 3.5 < slope < 4.6, (dts, errs)


def test_state_derivative_at_rest_is_zero_without_gravity():
    p = packed("mimic", sim={"gravity": False}, aero={"enabled": False})
    ydot = evaluate_terms(p.model, p.y0, p.r0, p.q1_0).ydot
    assert np.abs(ydot[dyn.Y_V : dyn.Y_V + 10]).max() < 1e-4  # vs 3e3 rad/s² when flapping


def test_simulate_reports_a_blow_up_with_time_and_reason():
    traj = simulate(
        "mimic",
        Settings().with_overrides(sim={"t_end_s": 0.05}, springs={"rod_stretch_limit_m": 1e-5}),
    )
    assert not traj.ok
    assert "stopped at t =" in traj.reason and "rod" in traj.reason
    assert traj["t"].size >= 1 and np.all(np.isfinite(traj["x_W"]))


def test_batch_equals_single_rollouts():
    from aerobat.flight import simulate_batch

    base = Settings().with_overrides(sim={"t_end_s": 0.03})
    settings = [
        base.with_overrides(sim={"pitch_deg": 0.0}),
        base.with_overrides(sim={"pitch_deg": 20.0}, physical={"radius_mass_kg": 0.006}),
        base.with_overrides(sim={"pitch_deg": 33.0}, physical={"chord_m": 0.15}),
    ]
    batch = simulate_batch("mimic", settings)
    for s, traj in zip(settings, batch, strict=True):
        single = simulate("mimic", s)
        assert np.array_equal(single["x_W"], traj["x_W"])
        assert np.array_equal(single["R_WB"], traj["R_WB"])


def _other_loop1_branch(p) -> np.ndarray:
    """q1 of both sides with loop 1 assembled on its other branch (j3 reflected across the
    line j2–j4): the loops close, but det(J_d) has the other sign."""
    lk = p.ks_linkage
    q = p.q1_0[0].copy()
    pos = lk.joint_positions(q)
    j2, j3, j4 = pos["j2"], pos["j3"], pos["j4"]
    d = (j4 - j2) / np.linalg.norm(j4 - j2)
    foot = j2 + d * ((j3 - j2) @ d)
    j3_other = 2 * foot - j3
    idx = lk.index.angles
    q[idx.index("theta2")] = math.atan2(j3_other[1] - j2[1], j3_other[0] - j2[0])
    # L3's j3 lies at 180° in its link frame (j4 -> j3 is l3a + l3b backwards)
    q[idx.index("theta4")] = math.atan2(j3_other[1] - j4[1], j3_other[0] - j4[0]) + math.pi
    assert lk.residual(q) < 1e-9  # the loops close there too
    return np.array([q, q])


def test_kernel_stops_when_the_ks_assembly_changes_branch():
    """A warm start on loop 1's other branch closes the loops, but past a lock/toggle point:
    the kernel fails the run with STATUS_BRANCH, and the reason names the loop and crank."""
    p = packed("mimic", sim={"t_end_s": 0.01})
    other = _other_loop1_branch(p)
    assert evaluate_terms(p.model, p.y0, p.r0, other).status == dyn.STATUS_BRANCH
    assert evaluate_terms(p.model, p.y0, p.r0, p.q1_0).status == dyn.STATUS_OK
    _, status, n_done, y, _, _ = sim.rollout(p.model, p.y0, p.r0, other, p.dt, 10, 1, 0.0, True)
    assert status == dyn.STATUS_BRANCH and n_done == 0
    reason = sim.failure_reason(p, status, y, other)
    assert "lock/toggle" in reason and "loop1 (closing at j3)" in reason and "crank" in reason


def test_a_nan_fdc_reference_is_reported_as_nan_not_as_a_loop_that_cannot_close():
    p = packed("mimic")
    y = p.y0.copy()
    y[dyn.Y_FDC] = np.nan
    assert evaluate_terms(p.model, y, p.r0, p.q1_0).status == dyn.STATUS_NAN
