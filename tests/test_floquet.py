"""Floquet analysis of return maps (aerobat.floquet) on time-periodic systems with known
answers: the Mathieu equation, and a forced Duffing oscillator's periodic orbit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from aerobat.floquet import FloquetError, jacobian, multipliers, newton_fixed_point


def mathieu(a: float, q: float):
    """x'' + (a − 2 q cos 2t) x = 0, period π."""

    def rhs(t, z):
        return [z[1], -(a - 2 * q * math.cos(2 * t)) * z[0]]

    return rhs


def flow_map(rhs, period, rtol=1e-11):
    """The batch return map of a periodic ODE (one solve_ivp per row)."""

    def P(xs):
        return np.array(
            [
                solve_ivp(rhs, (0, period), x, rtol=rtol, atol=1e-13, method="DOP853").y[:, -1]
                for x in xs
            ]
        )

    return P


def fundamental_monodromy(a, q):
    """The Mathieu monodromy from the fundamental solutions at tight tolerance (the reference)."""
    rhs = mathieu(a, q)
    cols = [
        solve_ivp(rhs, (0, math.pi), e, rtol=1e-13, atol=1e-15, method="DOP853").y[:, -1]
        for e in ([1.0, 0.0], [0.0, 1.0])
    ]
    return np.array(cols).T


@pytest.mark.parametrize(
    ("a", "q", "stable"),
    # inside the first and second instability tongues (near a = 1 and a = 4) and between them
    [(2.0, 0.5, True), (1.0, 0.3, False), (4.5, 1.2, False), (0.25, 0.6, True)],
)
def test_mathieu_multipliers_match_the_fundamental_solutions(a, q, stable):
    P = flow_map(mathieu(a, q), math.pi)
    mono = jacobian(P, np.zeros(2), np.array([1e-3, 1e-3]))  # linear: any step is exact
    ref = fundamental_monodromy(a, q)
    assert (abs(np.trace(ref)) < 2) == stable  # the classical criterion: |tr M| < 2
    assert np.allclose(mono, ref, atol=1e-8)
    values, vectors = multipliers(mono)
    ref_values = np.linalg.eigvals(ref)
    assert np.allclose(sorted(np.abs(values)), sorted(np.abs(ref_values)), atol=1e-8)
    assert abs(values[0] * values[1] - 1.0) < 1e-8  # Liouville: det = 1 (no damping)
    # the Floquet exponents μ = ln λ / T: a pair ±μ (real, unstable) or on the unit circle
    mu = np.log(values.astype(complex)) / math.pi
    assert abs(mu[0].real + mu[1].real) < 1e-8
    assert (np.abs(values).max() <= 1 + 1e-8) == stable
    assert np.allclose(np.linalg.norm(vectors, axis=0), 1.0)


def test_newton_shooting_finds_the_forced_duffing_orbit():
    """x'' + c x' + k x + ε x³ = F cos t: the 2π-periodic orbit, found by Newton shooting from
    rest, equals the settled state of a long run, and its multipliers multiply to e^{−2πc}."""
    c, k, eps, force = 0.3, 1.5, 0.4, 0.8

    def rhs(t, z):
        return [z[1], -c * z[1] - k * z[0] - eps * z[0] ** 3 + force * math.cos(t)]

    P = flow_map(rhs, 2 * math.pi)
    fp = newton_fixed_point(P, np.zeros(2), scale=np.ones(2), step=1e-5, tol=1e-9)
    assert fp.converged and fp.residual < 1e-9
    settled = solve_ivp(rhs, (0, 60 * 2 * math.pi), [0.0, 0.0], rtol=1e-11, atol=1e-13).y[:, -1]
    assert np.allclose(fp.x, settled, atol=1e-7)
    values, _ = multipliers(fp.monodromy)
    assert np.prod(values).real == pytest.approx(math.exp(-2 * math.pi * c), rel=1e-5)
    assert np.abs(values).max() < 1


def _linear_map_failing_beyond(limit):
    """P(x) = 0.5 x + 1 (fixed point x* = 2), NaN where |x| > limit (a rollout that stops)."""

    def P(xs):
        out = 0.5 * xs + 1.0
        out[np.abs(xs).max(axis=1) > limit] = np.nan
        return out

    return P


def test_a_step_out_of_the_maps_domain_is_refused_and_newton_still_converges():
    """F(x) = P(x) − x = −atan(x − 2): from x0 = 0 Newton's full step lands at 7.5, where the
    map fails (beyond 4); the step is refused, shortened, and the orbit x* = 2 found."""

    def P(xs):
        out = xs - np.arctan(xs - 2.0)
        out[np.abs(xs).max(axis=1) > 4.0] = np.nan
        return out

    fp = newton_fixed_point(P, np.array([0.0]), np.array([1.0]), radius=10.0)
    assert fp.converged and fp.status == "converged"
    assert fp.x[0] == pytest.approx(2.0, abs=1e-8)
    assert fp.monodromy[0, 0] == pytest.approx(0.0, abs=1e-8)  # P'(2) = 1 − 1/(1 + 0) = 0


def test_an_orbit_outside_the_maps_domain_has_no_monodromy():
    # x* = 2 but the map fails beyond 1.2: the solve approaches the domain's edge, where a
    # difference step leaves the domain: no monodromy there, and the error says so
    with pytest.raises(FloquetError, match=r"no monodromy") as err:
        newton_fixed_point(
            _linear_map_failing_beyond(1.2), np.array([0.0]), np.array([1.0]), step=1e-6
        )
    assert "residual 0.4" in str(err.value)  # P(1.2) − 1.2 = 0.4


def test_jacobian_divides_each_column_by_its_own_step():
    """Unequal steps (the robot's scales span 1e-3 to 60) on a linear map with a full,
    non-symmetric matrix: every entry exact, not the similar matrix D⁻¹ J D."""
    a = np.array([[0.5, 2.0, -1.0], [0.1, 0.3, 4.0], [-0.2, 0.05, 0.7]])

    def P(xs):
        return xs @ a.T + 1.0

    jac = jacobian(P, np.array([0.3, -0.2, 0.1]), np.array([1e-6, 1e-3, 10.0]))
    assert np.allclose(jac, a, rtol=0, atol=1e-9)


def _neutral_map(xs):
    """A map with a line of fixed points (a neutral direction, multiplier exactly 1):
    P(u, v, w) = (u + 0.1 (v − v*(u)), v*(u) + 0.5 (v − v*(u)), w* + 0.3 (w − w*(v))),
    v*(u) = 2 + 0.2 u + 0.1 sin u, w*(v) = 0.1 v²; every u has the orbit (u, v*(u), w*(v*))."""
    u, v, w = xs[:, 0], xs[:, 1], xs[:, 2]
    v_star = 2.0 + 0.2 * u + 0.1 * np.sin(u)
    w_star = 0.1 * v**2
    return np.stack(
        [u + 0.1 * (v - v_star), v_star + 0.5 * (v - v_star), w_star + 0.3 * (w - w_star)], axis=1
    )


def test_newton_converges_on_a_map_with_a_unit_multiplier():
    """P − I is singular on the line of orbits: plain Newton divides by zero along it; the
    damped SVD step converges onto one of them, and its multipliers are the exact ones."""
    fp = newton_fixed_point(_neutral_map, np.array([0.7, 5.0, -3.0]), np.ones(3), tol=1e-10)
    assert fp.converged and fp.residual < 1e-10
    u, v, w = fp.x
    assert v == pytest.approx(2.0 + 0.2 * u + 0.1 * math.sin(u), abs=1e-9)
    assert w == pytest.approx(0.1 * v**2, abs=1e-9)
    values, _ = multipliers(fp.monodromy)
    # on the line P' has the multiplier 1 and, with s = v*'(u), 0.5 − 0.1 s (its 2 × 2 block's
    # determinant), besides 0.3
    slope = 0.2 + 0.1 * math.cos(u)
    assert np.allclose(np.sort(values.real), sorted([0.3, 0.5 - 0.1 * slope, 1.0]), atol=1e-6)
    assert fp.sigma_min < 1e-6  # P' − I is singular there: the neutral direction


def test_newton_reports_a_fold_ghost_as_stalled_not_converged():
    """P(x) = x + x² + 0.01 has no fixed point (a fold has passed): |P(x) − x| is smallest,
    0.01, at x = 0, where P' = 1. The solve ends there, stalled, with σ_min(P' − I) ≈ 0."""

    def P(xs):
        return xs + xs**2 + 0.01

    fp = newton_fixed_point(P, np.array([0.5]), np.array([1.0]), max_iter=30)
    assert not fp.converged and fp.status in ("stalled", "iterations")
    assert fp.residual == pytest.approx(0.01, abs=1e-4)
    assert abs(fp.x[0]) < 1e-2 and fp.sigma_min < 2e-2


def test_newton_names_a_map_that_fails_at_the_first_guess():
    with pytest.raises(FloquetError, match="first guess"):
        newton_fixed_point(_linear_map_failing_beyond(1.0), np.array([3.0]), np.array([1.0]))


def test_no_monodromy_where_every_difference_rollout_fails():
    # the map is finite only at x = 0 exactly: the differences at the best state are NaN
    def P(xs):
        out = 0.5 * xs + 1.0
        out[np.abs(xs).max(axis=1) > 0.0] = np.nan
        return out

    with pytest.raises(FloquetError, match="no monodromy"):
        newton_fixed_point(P, np.array([0.0]), np.array([1.0]))
