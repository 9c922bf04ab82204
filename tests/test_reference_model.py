"""Self-consistency of the plain-numpy reference model (tests/reference_model.py).

These tests need no compiled kernel: they check the reference against closed forms of
docs/model.md, against a second route through the same physics, and against invariants.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from reference_model import (
    aero_strips,
    generalised_inertial_force,
    mass_matrix,
    momentum_rates,
    reference_dynamics,
    strip_force,
)

ROUTE_TOL = 1e-10  # two exact routes (complex-analytic derivatives), relative
FD_TOL = 1e-6  # central differences in time or in the coordinates, relative
SIDES = ((0, +1.0), (1, -1.0))
E_X = np.array([1.0, 0.0, 0.0])


# --- parameters and states -------------------------------------------------------------------


def mimic_like_model() -> dict:
    """Mimic-like: 20 g body, 2 g humerus (50 mm span), 4 g radius (90 mm), 0.2 m chord.

    Thin-plate inertias about each CoM: I_x = m s²/12, I_y = m c²/12, I_z = I_x + I_y.
    """
    return {
        "g": 9.81,
        "rho": 1.225,
        "m_body": 0.020,
        "I_body": np.array([2.0e-6, 3.75e-5, 3.8e-5]),
        "m_humerus": 0.002,
        "m_radius": 0.004,
        "I_humerus": np.array([4.2e-7, 6.7e-6, 7.1e-6]),
        "I_radius": np.array([2.7e-6, 1.33e-5, 1.6e-5]),
        "c_humerus": np.array([-0.06, 0.025, 0.001]),
        "c_radius": np.array([-0.07, 0.04, -0.001]),
        "p_shoulder_B": np.array([-0.1, 0.0207, 0.0075]),
        "l_elbow": np.array([0.0, 0.05, 0.003]),
        "l_tip": np.array([0.0, 0.09, -0.004]),
        "q_humerus_rod": np.array([0.0, 0.012, 0.004]),
        "q_radius_rod": np.array([0.0, 0.010, 0.003]),
        "rod_rest": np.array([0.00913, 0.0772]),
        "rod_k": np.array([4.0e3, 1.5e4]),
        "rod_b": np.array([16.0, 65.0]),
        "k_joint": np.array([2.0e-3, 1.0e-3]),
        "b_joint": np.array([1.0e-5, 5.0e-6]),
        "theta0_joint": np.array([0.1, -0.2]),
        # a tapered, swept membrane straddling the bones (the radius polygon is the lab's shape)
        "planform": {
            "humerus": {"f": [0.0, 1.0], "le": [0.06, 0.08], "te": [-0.10, -0.11]},
            "radius": {
                "f": [0.0, 0.1, 0.6, 1.0],
                "le": [0.08, 0.08, 0.12, 0.10],
                "te": [-0.11, -0.115, 0.02, 0.10],
            },
        },
        "n_span": 5,
        "n_chord": 4,
        "aero": True,
        "chordwise": True,
        "v_inf_W": np.array([-2.0, 0.0, 0.0]),
    }


@pytest.fixture
def model() -> dict:
    return mimic_like_model()


def with_(model: dict, **changes) -> dict:
    """A copy of `model` with some entries replaced."""
    return {**model, **changes}


def no_forces(model: dict) -> dict:
    """Aero off, rods and joint springs with zero stiffness and damping."""
    zero2 = np.zeros(2)
    return with_(model, aero=False, rod_k=zero2, rod_b=zero2, k_joint=zero2, b_joint=zero2)


def rotation(rng: np.random.Generator) -> np.ndarray:
    return scipy.linalg.expm(skew(rng.normal(size=3)))


def skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def rot_x(phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def segment_points_B(model: dict, theta: np.ndarray) -> dict:
    """Closed-form geometry of docs/model.md in B, per side: pivots, axes, CoMs and rod points."""
    out = {}
    for side, sigma in SIDES:
        M = np.diag([1.0, sigma, 1.0])
        theta_s, theta_e = theta[2 * side], theta[2 * side + 1]
        R_BH, R_BR = rot_x(sigma * theta_s), rot_x(sigma * (theta_s + theta_e))
        shoulder = M @ model["p_shoulder_B"]
        elbow = shoulder + R_BH @ M @ model["l_elbow"]
        out[side] = {
            "sigma": sigma,
            "R_BH": R_BH,
            "R_BR": R_BR,
            "shoulder": shoulder,
            "elbow": elbow,
            "com_H": shoulder + R_BH @ M @ model["c_humerus"],
            "com_R": elbow + R_BR @ M @ model["c_radius"],
            "rod_Q": (
                shoulder + R_BH @ M @ model["q_humerus_rod"],
                elbow + R_BR @ M @ model["q_radius_rod"],
            ),
        }
    return out


def random_state(rng: np.random.Generator, model: dict, *, rates: float = 1.0) -> dict:
    """A flapping-like state: θ̇ up to ~60 rad/s, |ẋ_B| ~ 2 m/s, |ω_B| ~ 3 rad/s.

    The KS rod points P sit a rest length (± 20 µm) from Q in the KS plane and move in B with
    Q's velocity in B (± 1 cm/s), as a stiff rod driven by the KS would; zero-length bushings
    get a gap of up to 20 µm.
    """
    theta = np.array([rng.uniform(-0.8, 0.8), rng.uniform(-0.6, 0.2)] * 2) + rng.normal(0, 0.05, 4)
    v = np.concatenate([rng.normal(0, 40.0, 4), rng.normal(0, 2.0, 3), rng.normal(0, 3.0, 3)])
    v = rates * v
    geometry = segment_points_B(model, theta)
    p_ks, v_ks = np.zeros((2, 2, 3)), np.zeros((2, 2, 3))
    for side, geo in geometry.items():
        rate_H = geo["sigma"] * v[2 * side]
        rate_R = geo["sigma"] * (v[2 * side] + v[2 * side + 1])
        q_H, q_R = geo["rod_Q"]
        q_dot = (
            rate_H * np.cross(E_X, q_H - geo["shoulder"]),
            rate_H * np.cross(E_X, geo["elbow"] - geo["shoulder"])
            + rate_R * np.cross(E_X, q_R - geo["elbow"]),
        )
        for rod in range(2):
            gamma = rng.uniform(0.0, 2 * math.pi)
            length = model["rod_rest"][rod] + rng.uniform(-2e-5, 2e-5)
            if model["rod_rest"][rod] == 0.0:
                length = rng.uniform(2e-6, 2e-5)
            offset = length * np.array([0.0, math.cos(gamma), math.sin(gamma)])
            p_ks[side, rod] = geo["rod_Q"][rod] + offset
            v_ks[side, rod] = q_dot[rod] + rates * rng.normal(0, 0.01, 3) * np.array([0, 1, 1])
    return {
        "x_B": rng.normal(0, 1.0, 3),
        "R_WB": rotation(rng),
        "theta": theta,
        "v": v,
        "p_rod_ks_B": p_ks,
        "v_rod_ks_B": v_ks,
    }


def advance(state: dict, vdot: np.ndarray, dt: float) -> dict:
    """The state at t = dt along q(t) = q + v t + ½ v̇ t², v(t) = v + v̇ t, KS points linear."""
    v = state["v"]
    generator = skew(v[7:10] * dt + 0.5 * vdot[7:10] * dt**2)
    return {
        "x_B": state["x_B"] + v[4:7] * dt + 0.5 * vdot[4:7] * dt**2,
        "R_WB": state["R_WB"] @ scipy.linalg.expm(generator),
        "theta": state["theta"] + v[:4] * dt + 0.5 * vdot[:4] * dt**2,
        "v": v + vdot * dt,
        "p_rod_ks_B": state["p_rod_ks_B"] + state["v_rod_ks_B"] * dt,
        "v_rod_ks_B": state["v_rod_ks_B"],
    }


def rate_along(model: dict, state: dict, vdot: np.ndarray, key, dt: float = 1e-6):
    """d/dt of reference_dynamics(...)[key] along `advance`, error O(dt⁴); for a tuple of
    keys, the tuple of their rates from the same four evaluations.

    Richardson-extrapolated central differences: the stiff rods make third derivatives large.
    """
    keys = key if isinstance(key, tuple) else (key,)

    def central(step: float) -> list[np.ndarray]:
        ahead = reference_dynamics(model, advance(state, vdot, step))
        behind = reference_dynamics(model, advance(state, vdot, -step))
        return [(np.asarray(ahead[k]) - np.asarray(behind[k])) / (2 * step) for k in keys]

    rates = [(4 * half - full) / 3 for half, full in zip(central(dt / 2), central(dt), strict=True)]
    return tuple(rates) if isinstance(key, tuple) else rates[0]


def assert_close(actual, expected, tol: float, scale: float | None = None) -> None:
    """|actual − expected| ≤ tol · scale, scale defaulting to max |expected| (or 1e-300)."""
    actual, expected = np.asarray(actual), np.asarray(expected)
    scale = float(np.max(np.abs(expected))) if scale is None else scale
    error = float(np.max(np.abs(actual - expected)))
    assert error <= tol * max(scale, 1e-300), f"error {error:.3e} > {tol:.1e} × {scale:.3e}"


# --- mass matrix and bias --------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(4))
def test_mass_matrix_is_symmetric_positive_definite(model, seed):
    state = random_state(np.random.default_rng(seed), model)
    M = mass_matrix(model, state)
    np.testing.assert_array_equal(M, M.T)
    assert np.linalg.eigvalsh(M).min() > 0.0
    # the x_B block is the total mass: J_v's x_B columns are I_3 for every body
    total = model["m_body"] + 2 * (model["m_humerus"] + model["m_radius"])
    assert_close(M[4:7, 4:7], total * np.eye(3), ROUTE_TOL)


def spec_mass_matrix_and_bias(model: dict, state: dict) -> tuple[np.ndarray, np.ndarray]:
    """M2 and h2 from the Jacobian closed forms of docs/model.md (for comparison only)."""
    R_WB, theta, v = state["R_WB"], state["theta"], state["v"]
    omega_B = v[7:10]
    g_W = np.array([0.0, 0.0, -model["g"]])
    M2, h2 = np.zeros((10, 10)), np.zeros(10)

    def add(m, I_B, r, dr_dtheta, r_dot, r_ddot, domega_dthetadot, Omega):
        J_v = np.hstack([R_WB @ dr_dtheta, np.eye(3), -R_WB @ skew(r)])
        J_w = np.hstack([domega_dthetadot, np.zeros((3, 3)), np.eye(3)])
        omega = omega_B + Omega * E_X
        a0 = R_WB @ (
            np.cross(omega_B, np.cross(omega_B, r)) + 2 * np.cross(omega_B, r_dot) + r_ddot
        )
        alpha0 = np.cross(omega_B, Omega * E_X)
        M2[:] += m * J_v.T @ J_v + J_w.T @ I_B @ J_w
        h2[:] += m * J_v.T @ (a0 - g_W) + J_w.T @ (I_B @ alpha0 + np.cross(omega, I_B @ omega))

    zero = np.zeros(3)
    add(
        model["m_body"],
        np.diag(model["I_body"]),
        zero,
        np.zeros((3, 4)),
        zero,
        zero,
        np.zeros((3, 4)),
        0.0,
    )
    for side, geo in segment_points_B(model, theta).items():
        sigma = geo["sigma"]
        s, e = 2 * side, 2 * side + 1
        Om_H, Om_R = sigma * v[s], sigma * (v[s] + v[e])
        rho_E = geo["elbow"] - geo["shoulder"]
        rho_H = geo["com_H"] - geo["shoulder"]
        rho_R = geo["com_R"] - geo["elbow"]
        # humerus
        dr = np.zeros((3, 4))
        dr[:, s] = sigma * np.cross(E_X, rho_H)
        dw = np.zeros((3, 4))
        dw[0, s] = sigma
        I_B = geo["R_BH"] @ np.diag(model["I_humerus"]) @ geo["R_BH"].T
        r_dot = Om_H * np.cross(E_X, rho_H)
        r_ddot = Om_H**2 * np.cross(E_X, np.cross(E_X, rho_H))
        add(model["m_humerus"], I_B, geo["com_H"], dr, r_dot, r_ddot, dw, Om_H)
        # radius
        dr = np.zeros((3, 4))
        dr[:, s] = sigma * np.cross(E_X, rho_E + rho_R)
        dr[:, e] = sigma * np.cross(E_X, rho_R)
        dw = np.zeros((3, 4))
        dw[0, s] = dw[0, e] = sigma
        I_B = geo["R_BR"] @ np.diag(model["I_radius"]) @ geo["R_BR"].T
        r_dot = Om_H * np.cross(E_X, rho_E) + Om_R * np.cross(E_X, rho_R)
        r_ddot = Om_H**2 * np.cross(E_X, np.cross(E_X, rho_E)) + Om_R**2 * np.cross(
            E_X, np.cross(E_X, rho_R)
        )
        add(model["m_radius"], I_B, geo["com_R"], dr, r_dot, r_ddot, dw, Om_R)
    return M2, h2


@pytest.mark.parametrize("seed", range(4))
def test_mass_matrix_and_bias_match_the_spec_jacobian_forms(model, seed):
    state = random_state(np.random.default_rng(seed), model)
    out = reference_dynamics(no_forces(model), state)
    M2, h2 = spec_mass_matrix_and_bias(model, state)
    assert_close(out["M"], M2, ROUTE_TOL)
    assert_close(out["h"], h2, ROUTE_TOL)


@pytest.mark.parametrize("seed", range(3))
def test_energy_hessian_matches_virtual_power_inertial_force(model, seed):
    """M (from T) times v̇ equals F*(v̇) − F*(0) (from d'Alembert), for a random v̇."""
    rng = np.random.default_rng(seed)
    state = random_state(rng, model)
    out = reference_dynamics(no_forces(model), state)
    vdot = np.concatenate([rng.normal(0, 3e3, 4), rng.normal(0, 10.0, 3), rng.normal(0, 100.0, 3)])
    F_star = generalised_inertial_force(model, state, vdot)
    assert_close(generalised_inertial_force(model, state, np.zeros(10)), out["h"], ROUTE_TOL)
    assert_close(out["M"] @ vdot + out["h"], F_star, ROUTE_TOL)


def test_bias_at_rest_is_the_gravity_gradient(model):
    """At v = 0, h = ∂U_g/∂q, the ω_B rows by body rotations R_WB expm([δ e_k]×)."""
    rng = np.random.default_rng(11)
    state = random_state(rng, model, rates=0.0)
    free = no_forces(model)
    out = reference_dynamics(free, state)
    gradient = np.zeros(10)
    step = 1e-6
    for k in range(10):
        energies = []
        for sign in (+1.0, -1.0):
            moved = {**state, "theta": state["theta"].copy(), "x_B": state["x_B"].copy()}
            if k < 4:
                moved["theta"][k] += sign * step
            elif k < 7:
                moved["x_B"][k - 4] += sign * step
            else:
                moved["R_WB"] = state["R_WB"] @ scipy.linalg.expm(
                    skew(sign * step * np.eye(3)[k - 7])
                )
            energies.append(reference_dynamics(free, moved)["energy"])
        gradient[k] = (energies[0] - energies[1]) / (2 * step)
    assert_close(out["h"], gradient, FD_TOL)


# --- momentum, energy, internal forces -------------------------------------------------------


@pytest.mark.parametrize("seed", range(3))
def test_free_fall_com_accelerates_at_minus_g(model, seed):
    state = random_state(np.random.default_rng(seed), model)
    out = reference_dynamics(no_forces(model), state)
    rates = momentum_rates(model, state, out["vdot"])
    assert_close(rates["com_acceleration_W"], [0.0, 0.0, -model["g"]], ROUTE_TOL)
    # gravity has no moment about the CoM
    scale = np.linalg.norm(np.diag(model["I_body"]) @ out["vdot"][7:10])
    assert_close(rates["angular_momentum_rate_W"], np.zeros(3), ROUTE_TOL, scale)


@pytest.mark.parametrize("rest", ["rods", "bushings"])
@pytest.mark.parametrize("seed", range(3))
def test_rods_and_springs_are_internal(model, seed, rest):
    """g = 0, aero off: rods and joint springs change no total linear or angular momentum."""
    rod_rest = model["rod_rest"] if rest == "rods" else np.zeros(2)
    internal = with_(model, g=0.0, aero=False, rod_rest=rod_rest)
    state = random_state(np.random.default_rng(seed), internal)
    out = reference_dynamics(internal, state)
    for Q in (out["Q_rod"], out["Q_joint"]):
        np.testing.assert_allclose(Q[4:], 0.0, atol=1e-12 * np.abs(Q).max())
    assert np.abs(out["Q_rod"][:4]).max() > 0.0

    # the body's own momentum changes; the total does not
    vdot = out["vdot"]
    scale_P = model["m_body"] * np.linalg.norm(vdot[4:7])
    scale_L = np.linalg.norm(np.diag(model["I_body"]) @ vdot[7:10]) + scale_P * 0.1
    rates = momentum_rates(internal, state, vdot)
    assert_close(rates["momentum_rate_W"], np.zeros(3), ROUTE_TOL, scale_P)
    assert_close(rates["angular_momentum_rate_W"], np.zeros(3), ROUTE_TOL, scale_L)

    # and a tiny explicit step of v (and q) leaves them unchanged to first order
    dP, dL = rate_along(internal, state, vdot, ("momentum_W", "angular_momentum_W"))
    assert_close(dP, np.zeros(3), FD_TOL, scale_P)
    assert_close(dL, np.zeros(3), FD_TOL, scale_L)


@pytest.mark.parametrize("seed", range(3))
def test_energy_is_conserved_without_damping_drive_or_aero(model, seed):
    conservative = with_(model, aero=False, rod_b=np.zeros(2), b_joint=np.zeros(2))
    state = random_state(np.random.default_rng(seed), conservative, rates=0.3)
    state["v_rod_ks_B"] = np.zeros((2, 2, 3))
    out = reference_dynamics(conservative, state)
    v = state["v"]
    scale = abs(v @ out["h"]) + abs(v @ out["Q_rod"]) + abs(v @ out["Q_joint"])
    dE = rate_along(conservative, state, out["vdot"], "energy")
    assert_close(dE, 0.0, FD_TOL, scale)


def test_spring_forces_are_energy_gradients(model):
    """With b = 0, g = 0 and v = 0: Q_joint + Q_rod = −∂E/∂θ (P fixed in B)."""
    springs = with_(model, g=0.0, aero=False, rod_b=np.zeros(2), b_joint=np.zeros(2))
    state = random_state(np.random.default_rng(5), springs, rates=0.0)
    out = reference_dynamics(springs, state)
    step = 1e-7
    for k in range(4):
        energies = []
        for sign in (+1.0, -1.0):
            moved = {**state, "theta": state["theta"] + sign * step * np.eye(4)[k]}
            energies.append(reference_dynamics(springs, moved)["energy"])
        gradient = (energies[0] - energies[1]) / (2 * step)
        Q = out["Q_joint"][k] + out["Q_rod"][k]
        assert_close(Q, -gradient, FD_TOL, abs(out["Q_rod"][k]) + abs(out["Q_joint"][k]))


def test_rod_damping_dissipates(model):
    dampers = with_(model, rod_k=np.zeros(2))
    for seed in range(4):
        state = random_state(np.random.default_rng(seed), dampers)
        state["v_rod_ks_B"] = np.zeros((2, 2, 3))
        assert state["v"] @ reference_dynamics(dampers, state)["Q_rod"] < 0.0


def test_joint_springs_follow_the_closed_form(model):
    state = random_state(np.random.default_rng(2), model)
    out = reference_dynamics(model, state)
    k = np.tile(model["k_joint"], 2)
    b = np.tile(model["b_joint"], 2)
    expected = -(k * (state["theta"] - np.tile(model["theta0_joint"], 2)) + b * state["v"][:4])
    np.testing.assert_allclose(out["Q_joint"][:4], expected, rtol=1e-14)
    np.testing.assert_array_equal(out["Q_joint"][4:], 0.0)


def test_momenta_are_the_generalised_momentum_of_the_energy_hessian(model):
    """P = (M v)[x_B rows]; Π = R_WB (M v)[ω_B rows] − (x_com − x_B) × P."""
    state = random_state(np.random.default_rng(8), model)
    out = reference_dynamics(model, state)
    p = out["M"] @ state["v"]
    assert_close(out["momentum_W"], p[4:7], ROUTE_TOL)
    about_com = state["R_WB"] @ p[7:10] - np.cross(out["com_W"] - state["x_B"], p[4:7])
    assert_close(out["angular_momentum_W"], about_com, ROUTE_TOL)
    # and P is the total mass times the CoM velocity
    total = model["m_body"] + 2 * (model["m_humerus"] + model["m_radius"])
    com_velocity = rate_along(model, state, out["vdot"], "com_W")
    assert_close(total * com_velocity, out["momentum_W"], FD_TOL)


# --- aerodynamics ----------------------------------------------------------------------------


def test_zero_airspeed_gives_zero_aero_force(model):
    still = with_(model, v_inf_W=np.zeros(3))
    state = random_state(np.random.default_rng(3), still, rates=0.0)
    out = reference_dynamics(still, state)
    # differentiated positions of a still state give velocities of ~1e-19 m/s, not exactly 0
    np.testing.assert_allclose(out["Q_aero"], 0.0, atol=1e-30)
    np.testing.assert_allclose(out["aero_force_W"], 0.0, atol=1e-30)
    # Galilean: a rigid translation with the wind is zero airspeed too
    drifting = random_state(np.random.default_rng(3), model, rates=0.0)
    drifting["v"] = np.concatenate([np.zeros(4), model["v_inf_W"], np.zeros(3)])
    out = reference_dynamics(model, drifting)
    np.testing.assert_allclose(out["Q_aero"], 0.0, atol=1e-25)


@pytest.mark.parametrize("seed", range(2))
def test_aero_force_scales_with_rho_and_speed_squared(model, seed):
    state = random_state(np.random.default_rng(seed), model)
    base = reference_dynamics(model, state)
    assert np.linalg.norm(base["aero_force_W"]) > 0.0
    denser = reference_dynamics(with_(model, rho=2 * model["rho"]), state)
    assert_close(denser["Q_aero"], 2 * base["Q_aero"], ROUTE_TOL)
    assert_close(denser["aero_force_W"], 2 * base["aero_force_W"], ROUTE_TOL)
    lam = 2.5
    fast = {**state, "v": lam * state["v"], "v_rod_ks_B": lam * state["v_rod_ks_B"]}
    faster = reference_dynamics(with_(model, v_inf_W=lam * model["v_inf_W"]), fast)
    assert_close(faster["Q_aero"], lam**2 * base["Q_aero"], ROUTE_TOL)
    assert_close(faster["aero_force_W"], lam**2 * base["aero_force_W"], ROUTE_TOL)


@pytest.mark.parametrize("seed", range(3))
def test_mirror_symmetric_state_gives_no_side_force_roll_or_yaw(model, seed):
    rng = np.random.default_rng(seed)
    state = random_state(rng, model)
    theta_L = state["theta"][:2]
    pitch = rng.uniform(-0.6, 0.6)
    c, s = math.cos(pitch), math.sin(pitch)
    p_ks = state["p_rod_ks_B"].copy()
    v_ks = state["v_rod_ks_B"].copy()
    M = np.diag([1.0, -1.0, 1.0])
    p_ks[1], v_ks[1] = p_ks[0] @ M, v_ks[0] @ M
    rates_L = state["v"][:2]
    symmetric = {
        "x_B": state["x_B"],
        "R_WB": np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]),
        "theta": np.concatenate([theta_L, theta_L]),
        "v": np.concatenate([rates_L, rates_L, [1.5, 0.0, -0.7], [0.0, 0.0, 0.0]]),
        "p_rod_ks_B": p_ks,
        "v_rod_ks_B": v_ks,
    }
    wind = with_(model, v_inf_W=np.array([-2.0, 0.0, 0.5]))
    out = reference_dynamics(wind, symmetric)
    Q = out["Q_aero"]
    scale = np.abs(Q).max()
    assert scale > 0.0
    for value in (Q[5], Q[7], Q[9], out["aero_force_W"][1]):
        assert abs(value) <= 1e-12 * scale
    assert_close(Q[2:4], Q[0:2], 1e-12, scale)
    # the whole right-hand side is symmetric too (gravity, rods, springs)
    vdot = out["vdot"]
    assert_close(vdot[2:4], vdot[0:2], 1e-10)
    np.testing.assert_allclose(vdot[[5, 7, 9]], 0.0, atol=1e-10 * np.abs(vdot).max())


def test_uniform_axial_flow_matches_the_flat_plate_closed_form(model):
    """Pure translation along body x: every spanwise strip sees β = 0; chordwise strips nothing.

    Total = ½ ρ V² Σ_segments A (−C_D(0) e_x − C_L(0) n), with n the mirrored plate normals
    and A the spanwise strips' area, s/n Σ c(f_i) (the midpoint rule of the local chords).
    """
    V = 3.0
    rng = np.random.default_rng(4)
    R_WB = rotation(rng)
    state = random_state(rng, model, rates=0.0)
    state["R_WB"] = R_WB
    state["v"] = np.concatenate([np.zeros(4), R_WB @ np.array([V, 0.0, 0.0]), np.zeros(3)])
    still = with_(model, v_inf_W=np.zeros(3))
    out = reference_dynamics(still, state)
    C_L = 0.225 + 1.58 * math.sin(math.radians(-7.2))
    C_D = 1.92 - 1.55 * math.cos(math.radians(-9.82))
    expected_B = np.zeros(3)
    for geo in segment_points_B(model, state["theta"]).values():
        M = np.diag([1.0, geo["sigma"], 1.0])
        for R_Bi, end, name in (
            (geo["R_BH"], model["l_elbow"], "humerus"),
            (geo["R_BR"], model["l_tip"], "radius"),
        ):
            span = float(np.linalg.norm(end))
            n_B = R_Bi @ M @ np.cross(E_X, end / span)
            outline = model["planform"][name]
            f = (np.arange(model["n_span"]) + 0.5) / model["n_span"]
            chords = np.interp(f, outline["f"], outline["le"]) - np.interp(
                f, outline["f"], outline["te"]
            )
            area = span * chords.mean()
            expected_B += 0.5 * model["rho"] * V**2 * area * (-C_D * E_X - C_L * n_B)
    assert_close(out["aero_force_W"], R_WB @ expected_B, ROUTE_TOL)


@pytest.mark.parametrize("seed", range(3))
def test_aero_generalised_force_is_the_virtual_work_of_the_strips(model, seed):
    """Q_aero against the strip loads: force, moment about x_B (B), and the joint-axis moments."""
    state = random_state(np.random.default_rng(seed), model)
    out = reference_dynamics(model, state)
    strips = aero_strips(model, state)
    forces, points = strips["forces_W"], strips["points_W"]
    assert_close(out["Q_aero"][4:7], forces.sum(axis=0), ROUTE_TOL)
    assert_close(out["aero_force_W"], forces.sum(axis=0), ROUTE_TOL)
    R_WB = state["R_WB"]
    moment_B = R_WB.T @ np.cross(points - state["x_B"], forces).sum(axis=0)
    assert_close(out["Q_aero"][7:10], moment_B, ROUTE_TOL)
    geometry = segment_points_B(model, state["theta"])
    expected = np.zeros(4)
    for side, geo in geometry.items():
        axis_W = geo["sigma"] * R_WB @ E_X  # both joints turn about ±x_B
        for body, f, p in zip(strips["body"], forces, points, strict=True):
            if body not in (1 + 2 * side, 2 + 2 * side):
                continue
            shoulder_W = state["x_B"] + R_WB @ geo["shoulder"]
            elbow_W = state["x_B"] + R_WB @ geo["elbow"]
            expected[2 * side] += f @ np.cross(axis_W, p - shoulder_W)
            if body == 2 + 2 * side:
                expected[2 * side + 1] += f @ np.cross(axis_W, p - elbow_W)
    assert_close(out["Q_aero"][:4], expected, ROUTE_TOL)


def test_strip_force_is_smooth_through_zero_airspeed_and_lift_is_normal_to_drag():
    n, t = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])
    np.testing.assert_array_equal(strip_force(np.zeros(3), n, t, 1.2, 0.01), 0.0)
    tiny = strip_force(np.array([1e-8, 0.0, -1e-8]), n, t, 1.2, 0.01)
    assert np.linalg.norm(tiny) < 1e-17
    rng = np.random.default_rng(0)
    for _ in range(20):
        v_w = rng.normal(size=3)
        df = strip_force(v_w, n, t, 1.0, 1.0)
        # no component along the third plate axis n × t
        assert abs(df @ np.cross(n, t)) < 1e-14
        # drag opposes the in-plane-projected motion
        v_proj = (v_w @ n) * n + (v_w @ t) * t
        v_hat = v_proj / np.linalg.norm(v_proj)
        beta = math.degrees(math.atan2(v_w @ n, abs(v_w @ t)))
        C_D = 1.92 - 1.55 * math.cos(math.radians(2.04 * abs(beta) - 9.82))  # even extension
        assert_close(df @ v_hat, -0.5 * np.linalg.norm(v_proj) ** 2 * C_D, 1e-12)
