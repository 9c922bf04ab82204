"""Speed changes of the kernel do not change the model: two 0.5-s ``mimic`` flights equal the
golden ones recorded with the kernel before them (tools/record_kernel_reference.py), and the
speed tricks' parts equal their plain-numpy counterparts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from tools.record_kernel_reference import FLIGHTS, fly

from aerobat.integrate import cholesky_solve_inplace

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
