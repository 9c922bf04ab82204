"""Speed changes of the kernel do not change the model: two 0.5-s ``mimic`` flights equal the
golden ones recorded with the kernel before them (tools/record_kernel_reference.py), and the
speed tricks' parts equal their plain-numpy counterparts."""

from __future__ import annotations

from pathlib import Path

import numba as nb
import numpy as np
import pytest
from tools.record_kernel_reference import FLIGHTS, fly

from aerobat._borrow import borrowed
from aerobat.aero import strip_force_components
from aerobat.design import load_design
from aerobat.design.settings import Settings
from aerobat.dynamics import STATUS_OK, STATUS_ROD
from aerobat.integrate import cholesky_solve_inplace
from aerobat.sim import pack_model, rollout

REFERENCE = Path(__file__).parent / "data" / "kernel_reference.npz"
TOL = 1e-9  # of each dataset's largest magnitude: rounding and Newton's stopping point only
# the loop gap is Newton's stopping point itself, anywhere below its tolerance
GAP_TOL_M = 1e-12


@pytest.mark.parametrize("flight", sorted(FLIGHTS))
def test_flight_equals_the_recorded_kernel(flight):
    ref = np.load(REFERENCE)
    new = fly(FLIGHTS[flight])
    for name, values in new.items():
        expected = ref[f"{flight}/{name}"]
        assert values.shape == expected.shape, name
        if name == "loop_residual":
            assert np.max(values) <= GAP_TOL_M
            continue
        scale = max(float(np.max(np.abs(expected))), 1e-300)
        err = float(np.max(np.abs(values - expected))) / scale
        assert err <= TOL, f"{flight}: {name} differs by {err:.1e} of its largest magnitude"


def test_cholesky_solve_equals_numpy_on_spd_and_rejects_indefinite():
    rng = np.random.default_rng(0)
    j = rng.normal(size=(14, 10))
    a = j.T @ j + 1e-3 * np.eye(10)  # SPD like M2 = Σ Jᵀ m J
    b = rng.normal(size=10)
    work, x = a.copy(), b.copy()
    det = cholesky_solve_inplace(work, x)
    np.testing.assert_allclose(x, np.linalg.solve(a, b), rtol=1e-12, atol=0.0)
    assert det == pytest.approx(np.linalg.det(a), rel=1e-12)
    indefinite = a - 2.0 * np.max(np.linalg.eigvalsh(a)) * np.eye(10)
    assert cholesky_solve_inplace(indefinite.copy(), b.copy()) == 0.0


def test_a_still_strip_carries_no_force_and_no_nan():
    # the still case is a select, not an early return, so that the strip loop vectorises: the
    # unused quotient 0/0 must not leak into the force
    for vn, vt in ((0.0, 0.0), (1e-12, 0.0), (0.0, -1e-12), (3e-10, -4e-10)):
        a, b = strip_force_components(vn, vt, 0.7)
        assert (a, b) == (0.0, 0.0), (vn, vt, a, b)
    a, b = strip_force_components(1e-9, 0.0, 0.7)  # just above V_EPS: a force, finite
    assert np.isfinite([a, b]).all() and (a, b) != (0.0, 0.0)


@nb.njit
def _borrow_and_write(pair):
    view = borrowed(pair)
    view[0][1] = 5.0
    view[1][0, 2] = -1.0
    return view[0].shape[0], view[1].strides[0], view[0].sum()


def test_a_borrowed_view_is_its_owners_data_with_the_same_type():
    pair = (np.arange(4.0), np.zeros((2, 3)))
    n, stride, total = _borrow_and_write(pair)
    assert (n, stride, total) == (4, 24, 0.0 + 5.0 + 2.0 + 3.0)
    assert pair[0][1] == 5.0 and pair[1][0, 2] == -1.0  # writes land in the owner's arrays


def test_a_rollout_returns_arrays_it_owns_not_borrowed_views():
    # a borrowed array reaching Python would have no owner (base None) and dangle once the
    # rollout's workspace is freed
    p = pack_model(load_design("mimic"), Settings())
    samples, status, _, y, r, q1 = rollout(p.model, p.y0, p.r0, p.q1_0, p.dt, 20, 10, 0.0, True)
    assert status == STATUS_OK
    for arr in (samples, y, r, q1):
        assert arr.base is not None and not isinstance(arr.base, np.ndarray)
    y_then = y.copy()
    rollout(p.model, y, r, q1, p.dt, 20, 10, 0.0, True)  # a second rollout from it
    np.testing.assert_array_equal(y, y_then)  # leaves its inputs alone


def test_a_failed_step_leaves_the_last_good_state_a_clean_rollout_reaches():
    # rk4_step works in place: when a step fails, rollout must still return the state before it
    tight = Settings().with_overrides(springs={"rod_stretch_limit_m": 2e-6})
    p = pack_model(load_design("mimic"), tight)
    _, status, n_done, y, r, q1 = rollout(p.model, p.y0, p.r0, p.q1_0, p.dt, 2000, 10, 0.0, True)
    assert status == STATUS_ROD and 0 < n_done < 2000  # the rod limit stopped it
    _, ok, n_clean, y_c, r_c, q1_c = rollout(
        p.model, p.y0, p.r0, p.q1_0, p.dt, n_done, 10, 0.0, True
    )
    assert ok == STATUS_OK and n_clean == n_done
    np.testing.assert_array_equal(y, y_c)
    np.testing.assert_array_equal(r, r_c)
    np.testing.assert_array_equal(q1, q1_c)


def test_a_rollout_refuses_save_every_zero():
    p = pack_model(load_design("mimic"), Settings())
    with pytest.raises(ValueError, match="save_every"):
        rollout(p.model, p.y0, p.r0, p.q1_0, p.dt, 10, 0, 0.0, True)


def test_borrowed_refuses_a_tuple_holding_a_counted_non_array():
    from numba.core.errors import TypingError

    @nb.njit
    def borrow_list(pair):
        return borrowed(pair)[0].sum()

    with pytest.raises(TypingError):
        borrow_list((np.zeros(2), [1.0, 2.0]))
