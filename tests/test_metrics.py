"""aerobat.metrics: wingbeat windows and means, settling, drift per wingbeat, flight verdicts —
on synthetic signals whose answers are known in closed form."""

from __future__ import annotations

import cmath
import math
from types import SimpleNamespace

import numpy as np
import pytest

from aerobat import metrics as M
from aerobat.design.settings import Settings

F_HZ = 10.0
T_S = 1.0 / F_HZ
DT_S = 1e-3  # a trajectory's sample spacing (dt 1e-4 s, every 10th step)


def times(t_end_s: float, dt_s: float = DT_S) -> np.ndarray:
    return np.arange(round(t_end_s / dt_s) + 1) * dt_s


class Flight(SimpleNamespace):
    """A stand-in trajectory: what the metrics read of :class:`aerobat.flight.Trajectory`."""

    def __getitem__(self, name):
        return self.data[name]


def traj(t, pitch_deg, v_w=None, status="ok", flap_hz=F_HZ) -> Flight:
    n = len(t)
    data = {
        "t": t,
        "pitch": np.radians(pitch_deg),
        "v_W": np.zeros((n, 3)) if v_w is None else v_w,
        "aero_force_W": np.zeros((n, 3)),
    }
    settings = Settings().with_overrides(control={"flap_hz": flap_hz})
    return Flight(data=data, settings=settings, status=status, reason="")


# -- wingbeat windows and means ---------------------------------------------------------------


def test_the_wingbeat_period_is_one_over_f_and_still_wings_get_the_still_period():
    assert M.wingbeat_period_s(10.0) == pytest.approx(0.1, rel=1e-15)
    assert M.wingbeat_period_s(0.0) == M.STILL_WING_PERIOD_S
    assert M.wingbeat_steps(0.1, 1e-4, 5) == 5000


def test_a_window_at_the_end_of_a_flight_holds_exactly_its_wingbeats():
    t = times(4.0)
    last = M.beats_window(t, T_S, 10)
    before = M.beats_window(t, T_S, 10, skip=10)
    assert last.sum() == before.sum() == 10 * round(T_S / DT_S)
    assert t[last][0] == pytest.approx(3.001) and t[last][-1] == pytest.approx(4.0)
    assert t[before][0] == pytest.approx(2.001) and t[before][-1] == pytest.approx(3.0)
    assert not (last & before).any()


def test_a_window_longer_than_the_flight_takes_all_of_it_and_a_skip_past_the_start_none():
    t = times(0.5)
    assert M.beats_window(t, T_S, 10).all()
    assert not M.beats_window(t, T_S, 10, skip=10).any()
    assert M.window_mean(t, np.ones(len(t)), T_S, 10, skip=10) is None


def test_the_wingbeat_mean_of_a_sinusoid_at_the_flapping_frequency_is_its_offset():
    t = times(2.0)
    x = 3.0 + 8.0 * np.sin(2 * math.pi * F_HZ * t + 0.4)
    after_first = t >= T_S
    assert np.allclose(M.wingbeat_mean(t, x, T_S)[after_first], 3.0, atol=1e-9)
    assert M.window_mean(t, x, T_S, 10) == pytest.approx(3.0, abs=1e-9)
    centred = M.centred_wingbeat_mean(t, np.c_[x, 2 * x], T_S, np.array([0.5, 1.2345]))
    assert np.allclose(centred, [[3.0, 6.0], [3.0, 6.0]], atol=1e-9)


def test_the_centred_mean_of_a_ramp_is_its_value_at_the_centre_and_is_cut_at_the_ends():
    t = times(1.0)
    mean = M.centred_wingbeat_mean(t, t.copy(), T_S, np.array([0.5, 0.0, 1.0]))
    # a half-open window (c − T/2, c + T/2] of 100 samples: centred on c + Δt/2
    assert mean[0] == pytest.approx(0.5 + DT_S / 2, abs=1e-12)
    assert mean[1] == pytest.approx(np.mean(t[t <= 0.05 + 1e-12]))
    assert mean[2] == pytest.approx(np.mean(t[t > 0.95 + 1e-12]))


# -- settling and drift -----------------------------------------------------------------------


def test_settling_time_of_an_exponential_is_tau_log_of_start_over_band():
    t = times(10.0)
    tau, e0, band = 0.8, 20.0, 5.0
    err = e0 * np.exp(-t / tau)
    assert M.settling_time(t, err, band) == pytest.approx(tau * math.log(e0 / band), abs=DT_S)


def test_settling_is_zero_inside_the_band_and_none_when_outside_at_the_end():
    t = times(1.0)
    assert M.settling_time(t, np.full(len(t), 1.0), 5.0) == 0.0
    assert M.settling_time(t, np.linspace(0.0, 10.0, len(t)), 5.0) is None


@pytest.mark.parametrize("lam", [0.95, 1.03, -0.6, 0.3])
def test_the_drift_estimator_recovers_a_real_multiplier(lam):
    d = 2.0 * lam ** np.arange(30)
    assert M.fit_multiplier(d) == pytest.approx(lam, abs=1e-9)


@pytest.mark.parametrize(("r", "beats"), [(0.98, 28.0), (1.02, 9.0), (0.8, 4.0)])
def test_the_drift_estimator_recovers_a_complex_pair(r, beats):
    lam = r * cmath.exp(2j * math.pi / beats)
    k = np.arange(40)
    d = 1.5 * (lam**k).real + 0.7 * (lam**k).imag
    fitted = M.fit_multiplier(d)
    assert abs(fitted - lam) < 1e-9 or abs(fitted - lam.conjugate()) < 1e-9


def test_the_drift_estimator_needs_enough_varying_samples():
    assert M.fit_multiplier(np.ones(20)) is None
    assert M.fit_multiplier(0.9 ** np.arange(M.DRIFT_MIN_SAMPLES - 1)) is None


def test_drift_per_wingbeat_reads_the_pitch_at_each_section_of_a_flight():
    lam = 0.9 * cmath.exp(2j * math.pi / 12.0)
    t = times(4.0)
    beat = t / T_S
    # a deviation that is λᵏ at the section t = k T, plus the flapping oscillation (zero there)
    envelope = (lam**beat).real
    pitch = 10.0 + 3.0 * envelope + 2.0 * np.sin(2 * math.pi * F_HZ * t)
    out = M.drift_per_wingbeat(traj(t, pitch), pitch_orbit_deg=10.0)
    assert len(out["deviation_deg"]) == 40
    assert out["deviation_deg"][9] == pytest.approx(3.0 * (lam**10).real, abs=1e-9)
    assert out["fitted_abs"] == pytest.approx(abs(lam), abs=1e-6)
    assert out["fitted_multiplier"] == pytest.approx([lam.real, lam.imag], abs=1e-6)
    assert out["fitted_period_beats"] == pytest.approx(12.0, rel=1e-5)


# -- flight metrics and verdicts --------------------------------------------------------------


def test_flight_metrics_read_the_last_ten_wingbeats_and_the_ten_before():
    t = times(4.0)
    v = np.zeros((len(t), 3))
    v[:, 0] = np.where(t > 3.0 + 1e-12, -1.0, -1.5)  # a step at 3 s: the last 10 wingbeats
    v[:, 2] = -0.5 + 0.3 * np.sin(2 * math.pi * F_HZ * t)
    pitch = 5.0 + 8.0 * np.sin(2 * math.pi * F_HZ * t)
    m = M.flight_metrics(traj(t, pitch, v))
    assert m["mean_velocity_last_10_beats_m_s"] == pytest.approx([-1.0, 0.0, -0.5], abs=1e-9)
    assert m["mean_velocity_10_beats_before_m_s"] == pytest.approx([-1.5, 0.0, -0.5], abs=1e-9)
    assert m["periodicity_m_s"] == pytest.approx(0.5, abs=1e-9)
    assert m["pitch_end_deg"] == pytest.approx(5.0, abs=1e-9)  # the wingbeat mean
    assert m["pitch_drift_deg"] == pytest.approx(0.0, abs=1e-9)
    assert m["max_pitch_excursion_deg"] == pytest.approx(8.0, abs=1e-3)
    assert "settling_s" not in m


def test_closed_loop_metrics_score_the_wingbeat_mean_pitch_not_the_raw_one():
    t = times(10.0)
    ref = 30.0
    pitch = ref + 20.0 * np.exp(-t / 0.3) + 8.0 * np.sin(2 * math.pi * F_HZ * t)
    m = M.flight_metrics(traj(t, pitch), pitch_ref_deg=ref)
    assert m["pitch_rms_after_2s_deg"] < 0.05
    assert m["pitch_rms_after_2s_raw_deg"] == pytest.approx(8.0 / math.sqrt(2), rel=1e-2)
    assert m["pitch_max_after_3s_deg"] < 0.01
    assert 0.3 * math.log(4.0) <= m["settling_s"] <= 0.3 * math.log(4.0) + T_S


def open_metrics(**change):
    m = {
        "status": "ok",
        "max_pitch_excursion_deg": 10.0,
        "mean_velocity_last_10_beats_m_s": [-1.0, 0.0, -0.5],
        "periodicity_m_s": 0.05,
    }
    return {**m, **change}


def test_open_loop_verdicts_hold_at_their_thresholds_and_fail_past_them():
    c = M.CRITERIA
    at = M.open_loop_verdict(
        open_metrics(
            max_pitch_excursion_deg=c["tumble_deg"],
            mean_velocity_last_10_beats_m_s=[0.0, 0.0, c["descent_m_s"]],
            periodicity_m_s=c["periodic_m_s"],
        )
    )
    assert at == {"no tumble": True, "bounded descent": True, "periodic": True}
    past = M.open_loop_verdict(
        open_metrics(
            max_pitch_excursion_deg=c["tumble_deg"] + 1e-9,
            mean_velocity_last_10_beats_m_s=[0.0, 0.0, c["descent_m_s"] - 1e-9],
            periodicity_m_s=c["periodic_m_s"] + 1e-9,
        )
    )
    assert past == {"no tumble": False, "bounded descent": False, "periodic": False}
    assert not M.open_loop_verdict(open_metrics(status="failed"))["no tumble"]
    assert not M.open_loop_verdict(open_metrics(periodicity_m_s=None))["periodic"]


def test_closed_loop_verdicts_hold_at_their_thresholds_and_fail_past_them():
    c = M.CRITERIA
    keys = ("pitch_rms_after_2s_deg", "pitch_max_after_3s_deg")
    at = dict(zip(keys, (c["rms_after_2s_deg"], c["max_after_3s_deg"]), strict=True))
    assert all(M.closed_loop_verdict({"status": "ok", **at}).values())
    past = {k: v + 1e-9 for k, v in at.items()}
    assert not any(M.closed_loop_verdict({"status": "ok", **past}).values())
    assert not any(M.closed_loop_verdict({"status": "failed", **at}).values())
    assert not any(M.closed_loop_verdict({"status": "ok"}).values())  # too short to score
