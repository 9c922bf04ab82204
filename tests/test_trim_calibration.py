"""The shipped settings are the result of tools/calibrate_trim.py, and that result holds: the
seed's gait flies the seed's open-loop flight and trims near 33° in its own relative wind, and
no neighbour on the calibration grid does better."""

from __future__ import annotations

import json
import math
from concurrent.futures import ThreadPoolExecutor

import pytest
from tools import calibrate_trim as cal

from aerobat.design.settings import Settings


def test_shipped_defaults_are_the_calibrated_values_inside_their_ranges():
    result = json.loads(cal.OUT.read_text())
    calibrated, ranges = result["calibrated"], result["ranges"]
    s = Settings()
    assert s.planform.leading_edge_fraction == calibrated["planform.leading_edge_fraction"]
    assert list(s.physical.body_inertia_kgm2) == calibrated["physical.body_inertia_kgm2"]
    lo, hi = ranges["planform.leading_edge_fraction"]
    assert lo <= s.planform.leading_edge_fraction <= hi
    lo, hi = ranges["physical.body_inertia_kgm2[1]"]
    assert lo <= s.physical.body_inertia_kgm2[1] <= hi
    # the kept values are the documented ones
    assert (s.physical.body_mass_kg, s.physical.humerus_mass_kg, s.physical.radius_mass_kg) == (
        0.016,
        0.002,
        0.004,
    )


@pytest.mark.slow
def test_calibrated_values_meet_both_criteria_and_beat_their_grid_neighbours():
    s = Settings()
    a, i_pitch = s.planform.leading_edge_fraction, s.physical.body_inertia_kgm2[1]
    da, di = 0.01, float(cal.I_GRID[1] - cal.I_GRID[0])
    points = [
        (a, i_pitch),
        (a - da, i_pitch),
        (a + da, i_pitch),
        (a, i_pitch - di),
        (a, i_pitch + di),
    ]
    with ThreadPoolExecutor(2) as pool:
        chosen, *neighbours = pool.map(lambda p: cal.evaluate(cal.DESIGN, *p), points)
    assert all(chosen["verdict"].values()), chosen["verdict"]
    trim = chosen["trim_own_wind"]
    assert abs(trim["trim_pitch_deg"] - cal.SEED_PITCH_DEG) <= cal.TOLERANCE_DEG
    assert trim["dM_dpitch_Nm_per_deg"] < 0.0  # restoring
    best = cal.score(chosen)
    assert math.isfinite(best)
    for n in neighbours:
        assert cal.score(n) >= best, (n["le_fraction"], n["i_pitch_kgm2"])
