"""aerobat.disturbance and the robust pitch cost: the return metrics on flights with known
answers, the disturbed starts, and ``optimize pitch --robust``'s cost as the mean over them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerobat.design.settings import Settings
from aerobat.disturbance import (
    DISTURBANCES,
    disturbance_response,
    disturbed_settings,
    return_metrics,
)
from aerobat.flight import Trajectory
from aerobat.metrics import whole_wingbeat_means
from aerobat.optimize import ROBUST_COST, SEED_COST, pitch_problem, seed_cost

PERIOD = 0.1


def synthetic_flight(pitch_deg: np.ndarray, t: np.ndarray, settings: Settings) -> Trajectory:
    """A trajectory whose only meaningful dataset is the pitch (the metrics read nothing else)."""
    n = len(t)
    data = {
        "t": t,
        "pitch": np.radians(pitch_deg),
        "v_W": np.zeros((n, 3)),
        "angular_momentum_W": np.zeros((n, 3)),
    }
    return Trajectory(
        data=data,
        design="mimic",
        settings=settings,
        fdc_names=("l3b", "l3c", "l8b", "l10b"),
        status="ok",
        reason="",
    )


def test_wingbeat_means_of_a_flapping_signal_are_its_offset():
    t = np.arange(0, 1.0, 1e-3)
    x = 3.0 + 5.0 * np.sin(2 * math.pi * t / PERIOD)
    starts, means = whole_wingbeat_means(t, x, PERIOD)
    assert np.allclose(starts, np.arange(len(starts)) * PERIOD)
    assert np.allclose(means, 3.0, atol=1e-9)
    assert len(means) == 9  # the tenth wingbeat is not whole (t ends at 0.999)


def test_return_time_of_an_exponential_decay():
    """A wingbeat-mean error 10° e^{−t/τ} (plus the wingbeat's oscillation) is within 2° from
    t = τ ln 5 on: the first whole wingbeat after that, within one wingbeat."""
    tau = 0.8
    settings = Settings().with_overrides(control={"pitch_ref_deg": 5.0})
    t = np.arange(0, 6.0, 1e-3)
    pitch = 5.0 + 10.0 * np.exp(-t / tau) + 4.0 * np.sin(2 * math.pi * t / PERIOD)
    m = return_metrics(synthetic_flight(pitch, t, settings))
    want = tau * math.log(5.0)
    assert want - PERIOD <= m["time_to_within_s"] <= want + PERIOD
    assert m["error_from_s_deg"] == pytest.approx(10.0 * math.exp(-3.0 / tau), rel=0.1)
    assert m["saturation"] == 0.0  # open loop


def test_a_flight_that_never_returns_has_no_return_time():
    settings = Settings().with_overrides(control={"pitch_ref_deg": 0.0})
    t = np.arange(0, 6.0, 1e-3)
    m = return_metrics(synthetic_flight(8.5 + 0 * t, t, settings))
    assert m["time_to_within_s"] is None and m["error_from_s_deg"] == pytest.approx(8.5)


def test_saturation_counts_the_samples_where_the_law_passes_a_bound():
    """K_c = 1 mm/deg on l3b only, the pitch 2° beyond the reference half the time: l_ref,zp
    = nominal + 1.5 mm then passes the bound (nominal × 1.2) when the error is 2° one way."""
    from aerobat.design import load_design

    d = load_design("mimic")
    f = d.fdcs["l3b"]
    l_zp = f.max_mm - 0.5  # 0.5 mm of room upwards
    settings = Settings().with_overrides(
        control={
            "controller": "pitch",
            "kc_mm_per_deg": (1.0, 0.0, 0.0, 0.0),
            "pitch_ref_deg": 0.0,
            "fdc_ref_mm": {"l3b": l_zp},
        }
    )
    t = np.arange(0, 1.0, 1e-3)
    pitch = np.where((t // 0.05) % 2 == 0, -2.0, 0.1)  # error +2° (l_ref up 2 mm), or −0.1°
    m = return_metrics(synthetic_flight(pitch, t, settings))
    assert m["saturation"] == pytest.approx(0.5, abs=0.01)
    assert m["saturation_by_fdc"]["l3b"] == pytest.approx(0.5, abs=0.01)
    assert m["saturation_by_fdc"]["l8b"] == 0.0


def test_disturbed_starts_move_only_the_initial_pitch_and_rate():
    base = Settings().with_overrides(control={"pitch_ref_deg": 12.0, "controller": "pitch"})
    runs = disturbed_settings(base)
    assert list(runs) == list(DISTURBANCES)
    for name, s in runs.items():
        dp, rate = DISTURBANCES[name]
        assert s.sim.pitch_deg == pytest.approx(12.0 + dp)
        assert s.sim.pitch_rate_rad_s == rate
        assert s.control == base.control


def test_disturbance_response_flies_every_start():
    settings = Settings().with_overrides(
        control={"controller": "pitch", "kc_mm_per_deg": (0.1, 0.0, 0.0, 0.0), "pitch_ref_deg": 0},
        aero={"n_span": 3, "n_chord": 2},
    )
    out = disturbance_response("mimic", settings, t_end_s=0.3, from_s=0.2, workers=2)
    assert set(out) == {*DISTURBANCES, "worst"}
    for name in DISTURBANCES:
        assert out[name]["ok"] and out[name]["t_end_s"] == pytest.approx(0.3)
    # ±10° cannot return within 2° in 0.3 s
    assert out["pitch +10°"]["time_to_within_s"] is None
    assert out["worst"]["time_to_within_s"] is None


def test_the_robust_cost_is_the_seed_cost_averaged_over_the_disturbed_starts():
    from aerobat.flight import simulate

    base = Settings().with_overrides(
        sim={"t_end_s": 0.03, "pitch_deg": 5.0},
        control={"pitch_ref_deg": 5.0},
        aero={"n_span": 3, "n_chord": 2},
    )
    seed = pitch_problem("mimic", base)
    robust = pitch_problem("mimic", base, robust=True)
    assert seed.cost_name == SEED_COST and robust.cost_name == ROBUST_COST
    assert "cost" not in seed.definition() and robust.definition()["cost"] == ROBUST_COST
    x = (0.1, -0.1, 0.0, 0.05)
    e_seed, e_robust = seed.evaluate(x), robust.evaluate(x)
    settings = robust.settings(x)
    runs = [settings, *disturbed_settings(settings).values()]
    want = np.mean(
        [seed_cost(simulate("mimic", s).data, robust.weights, math.radians(5.0)) for s in runs]
    )
    assert e_robust.cost == pytest.approx(want, rel=1e-12)
    assert e_seed.cost == pytest.approx(
        seed_cost(simulate("mimic", settings).data, seed.weights, math.radians(5.0)), rel=1e-12
    )
