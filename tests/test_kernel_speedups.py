"""Speed changes of the kernel do not change the model: two 0.5-s ``mimic`` flights equal the
golden ones recorded with the kernel before them (tools/record_kernel_reference.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from tools.record_kernel_reference import FLIGHTS, fly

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
