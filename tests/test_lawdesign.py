"""aerobat.lawdesign: the LQR, the structured projection and the lifted model on linear maps
with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerobat.lawdesign import Lifted, lqr
from aerobat.pitchlaw import project_pitch_gain


def test_lqr_equals_the_closed_form_scalar_riccati_gain():
    """x⁺ = a x + b u, cost q x² + r u²: P solves P = q + a² P − (a b P)² / (r + b² P), a
    quadratic in P, and K = a b P / (r + b² P)."""
    a, b, q, r = 1.2, 0.5, 2.0, 0.3
    # b² P² + (r − a² r − q b²) P − q r = 0
    c1, c0 = r - a * a * r - q * b * b, -q * r
    p = (-c1 + math.sqrt(c1 * c1 - 4 * b * b * c0)) / (2 * b * b)
    k_want = a * b * p / (r + b * b * p)
    k, p_got = lqr(np.array([[a]]), np.array([[b]]), np.array([[q]]), np.array([[r]]))
    assert p_got[0, 0] == pytest.approx(p, rel=1e-12)
    assert k[0, 0] == pytest.approx(k_want, rel=1e-12)
    assert abs(a - b * k[0, 0]) < 1  # it stabilises


def test_pitch_only_projection_recovers_the_lqr_gain_where_that_is_pitch_only():
    """With the other states uncoupled from pitch and the inputs (A block-diagonal, B acting
    on pitch alone) the LQR gain feeds back pitch only, and the pitch-only gain of least
    cost is that gain: the projection finds it, from a poor start."""
    a = np.array([[1.05, 0.0, 0.0], [0.0, 0.6, 0.2], [0.0, -0.1, 0.5]])
    b = np.array([[0.4, -0.2], [0.0, 0.0], [0.0, 0.0]])
    q = np.diag([1.0, 1e-2, 1e-2])
    r_fdc = 0.3
    k_full, _ = lqr(a, b, q, r_fdc * np.eye(2))
    assert np.allclose(k_full[:, 1:], 0.0, atol=1e-12)
    lifted = Lifted(a[None], b[None], np.zeros((1, 3)), ["pitch", "u", "w"], ["1", "2"])
    k, m_cl = project_pitch_gain(lifted, q, r_fdc, 0, np.array([0.5, 0.5]), bound=10.0)
    assert np.allclose(k, k_full[:, 0], atol=1e-5)
    assert np.allclose(m_cl, a - b @ k_full, atol=1e-5)


def test_lifted_closed_loop_of_one_piece_is_the_per_wingbeat_closed_loop():
    rng = np.random.default_rng(4)
    a = rng.normal(size=(3, 4, 4)) * 0.5
    b = rng.normal(size=(3, 4, 2))
    lifted = Lifted(a, b, np.zeros((3, 4)), list("abcd"), ["u", "v"])
    gain = rng.normal(size=(2, 4))
    want = np.eye(4)
    for ai, bi in zip(a, b, strict=True):
        want = (ai - bi @ gain) @ want
    assert np.allclose(lifted.closed_loop(gain), want)
    a_h, b_h = lifted.held()
    assert np.allclose(a_h, a[2] @ a[1] @ a[0])
    assert np.allclose(b_h, a[2] @ a[1] @ b[0] + a[2] @ b[1] + b[2])


# -- the robot --------------------------------------------------------------------------------
