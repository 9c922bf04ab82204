"""What a flight shows: wingbeat windows and means, settling, drift per wingbeat, the flight
metrics and their verdicts — one home for each of these numbers (STYLE.md, "One home per
quantity"), called by the pipeline's report, the figures, the load cell and the environment.

Definitions (t the sample times, s; T = 1/f the wingbeat period)::

    wingbeat window     the n wingbeats that end at t_end: the samples with
                        t_end − n T < t ≤ t_end (half open, so n whole wingbeats of evenly
                        spaced samples hold exactly n T / Δt samples)
    wingbeat mean       the plain mean of the samples of a window; as a signal, at each sample
                        the mean over the wingbeat that ends there (trailing: what a sensor
                        could know then) or, for a picture, the wingbeat centred there
    settling time       the time after which an error stays within its band to the end
    drift per wingbeat  the pitch deviation from the orbit at the section (once per wingbeat,
                        at t = k T), fitted by a second-order linear prediction whose dominant
                        root is the flight's own multiplier (what Floquet analysis predicts)

Pitch criteria are read on the wingbeat-mean pitch (DESIGN.md §1): the raw pitch carries the
body's oscillation at the flapping frequency. This module does numpy only: it takes arrays, or
a trajectory (:class:`aerobat.flight.Trajectory` or anything with its ``[name]`` arrays and
``settings``), and never runs a flight.
"""

from __future__ import annotations

import cmath
import math

import numpy as np

#: the averaging "wingbeat" of wings that do not flap (flap_hz = 0), s
STILL_WING_PERIOD_S = 0.1
#: the wingbeats the flight metrics average over: the last ten, and the ten before
METRIC_BEATS = 10
#: a sample time within this of a window's edge counts as on it (s; samples are ≥ 1e-5 s apart)
TIME_TOL_S = 1e-12
#: what the report checks (issue "Trim, and the seed's two results in kind")
CRITERIA = {
    "tumble_deg": 30.0,  # open loop: |θ − θ_y| stays below this all the way
    "descent_m_s": -2.0,  # open loop: mean v_z over the last 10 wingbeats at least this
    "periodic_m_s": 0.2,  # open loop: last 10 wingbeats' mean velocity vs the 10 before
    "rms_after_2s_deg": 3.0,  # closed loop: wingbeat-mean pitch error rms from 2 s on
    "max_after_3s_deg": 5.0,  # closed loop: wingbeat-mean pitch error from 3 s on
}
#: the band of the closed-loop settling time, deg of wingbeat-mean pitch error
SETTLE_BAND_DEG = 5.0
#: wingbeats skipped before the drift fit (the start-up transient)
DRIFT_SKIP_BEATS = 5
#: a drift fit needs this many section samples after the skip
DRIFT_MIN_SAMPLES = 8
#: relative singular value below which the drift fit's two columns count as one (a pure
#: first-order sequence d_k = λᵏ makes them proportional; the fit then keeps λ)
DRIFT_RCOND = 1e-9


# ---------------------------------------------------------------------------------------------
# Wingbeat windows and means


def wingbeat_period_s(flap_hz: float) -> float:
    """The wingbeat period T = 1/f, s; :data:`STILL_WING_PERIOD_S` for wings held still."""
    return 1.0 / flap_hz if flap_hz > 0 else STILL_WING_PERIOD_S


def wingbeat_steps(period_s: float, dt_s: float, beats: float = 1.0) -> int:
    """The number of steps (or evenly spaced samples) of ``beats`` wingbeats."""
    return round(beats * period_s / dt_s)


def beats_window(t: np.ndarray, period_s: float, n: int, skip: int = 0) -> np.ndarray:
    """The wingbeat window of the ``n`` wingbeats that end ``skip`` wingbeats before the end.

    Parameters
    ----------
    t : (N,) array
        Sample times, s, increasing.

    Returns
    -------
    (N,) bool array
        The samples with t_end − (skip + n) T < t ≤ t_end − skip T (all of them when the flight
        is shorter; none when it is shorter than ``skip`` wingbeats).
    """
    end = t[-1] - skip * period_s
    return (t > end - n * period_s + TIME_TOL_S) & (t <= end + TIME_TOL_S)


def window_mean(t: np.ndarray, x: np.ndarray, period_s: float, n: int, skip: int = 0):
    """The wingbeat mean of x (N, ...) over :func:`beats_window`; None for an empty window."""
    mask = beats_window(t, period_s, n, skip)
    return x[mask].mean(axis=0) if mask.any() else None


def wingbeat_mean(t: np.ndarray, x: np.ndarray, period_s: float) -> np.ndarray:
    """The trailing wingbeat mean of a signal: at each sample, the mean over the wingbeat that
    ends there (fewer samples in the first wingbeat).

    Parameters
    ----------
    t : (N,) array
        Evenly spaced sample times, s.
    x : (N,) array
        The signal.

    Returns
    -------
    (N,) array
    """
    dt = float(t[1] - t[0])
    n = max(1, wingbeat_steps(period_s, dt))
    c = np.concatenate([[0.0], np.cumsum(x)])
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(idx - n, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def centred_wingbeat_mean(
    t: np.ndarray, x: np.ndarray, period_s: float, at: np.ndarray
) -> np.ndarray:
    """The wingbeat mean centred on each time of ``at``: over the samples with
    at − T/2 < t ≤ at + T/2 (cut at the ends of the flight; at least one sample).

    Parameters
    ----------
    t : (N,) array
        Sample times, s, increasing.
    x : (N, ...) array
        The signal.
    at : (n,) array
        The centres, s.

    Returns
    -------
    (n, ...) array
    """
    csum = np.concatenate([np.zeros((1, *x.shape[1:])), np.cumsum(x, axis=0)])
    lo = np.searchsorted(t, at - 0.5 * period_s + TIME_TOL_S, side="right")
    hi = np.searchsorted(t, at + 0.5 * period_s + TIME_TOL_S, side="right")
    hi = np.minimum(np.maximum(hi, lo + 1), len(t))
    lo = np.minimum(lo, hi - 1)
    count = (hi - lo).reshape(-1, *([1] * (x.ndim - 1)))
    return (csum[hi] - csum[lo]) / count


def whole_wingbeat_means(t: np.ndarray, x: np.ndarray, period_s: float):
    """The mean of x over each whole wingbeat from the first sample: k T < t − t₀ ≤ (k + 1) T
    (:func:`centred_wingbeat_mean` at the wingbeats' centres), the last wingbeat only if the
    flight covers it.

    Parameters
    ----------
    t : (N,) array
        Sample times, s, increasing.
    x : (N, ...) array
        The signal.

    Returns
    -------
    starts : (K,) array
        Each wingbeat's start t₀ + k T, s.
    means : (K, ...) array
    """
    beats = int((t[-1] - t[0]) / period_s + 1e-9)
    starts = t[0] + np.arange(beats) * period_s
    return starts, centred_wingbeat_mean(t, x, period_s, starts + 0.5 * period_s)


def relative_wind_m_s(wind_m_s, mean_velocity_m_s) -> tuple[float, float, float]:
    """The steady relative wind of a flight: the true wind v_∞ minus its mean velocity (m/s, W;
    DESIGN.md §1, the trim criterion)."""
    return tuple(float(w) for w in np.asarray(wind_m_s, float) - np.asarray(mean_velocity_m_s))


# ---------------------------------------------------------------------------------------------
# Settling and drift


def settling_time(t: np.ndarray, err: np.ndarray, band: float) -> float | None:
    """The time after which ``err`` (N,) stays within ``band`` to the end: the first sample
    after its last one outside; 0 if it never leaves, None if it is outside at the end."""
    outside = np.nonzero(err > band)[0]
    if outside.size == 0:
        return 0.0
    if outside[-1] == len(t) - 1:
        return None
    return float(t[outside[-1] + 1])


def section_indices(t: np.ndarray, period_s: float) -> np.ndarray:
    """The samples at the section of each wingbeat, t = k T (k = 1, 2, …), within the flight."""
    k = np.arange(1, int(t[-1] / period_s + 1e-9) + 1)
    idx = np.searchsorted(t, k * period_s - 1e-9)
    return idx[idx < len(t)]


def fit_multiplier(d: np.ndarray) -> complex | None:
    """The dominant multiplier of a sequence of deviations d_k (K,), one per wingbeat.

    The second-order linear prediction d[k+2] = a d[k+1] + b d[k] (least squares) has the roots
    z² − a z − b = 0: the multiplier pair of the mode that dominates the sequence (a slow
    oscillatory mode gives a complex pair, a real one λ and a smaller root). Returns the root of
    largest modulus, or None for fewer than :data:`DRIFT_MIN_SAMPLES` values or a constant one.
    """
    d = np.asarray(d, float)
    if len(d) < DRIFT_MIN_SAMPLES or not np.ptp(d) > 0.0:
        return None
    a_mat = np.c_[d[1:-1], d[:-2]]
    (a, b), *_ = np.linalg.lstsq(a_mat, d[2:], rcond=DRIFT_RCOND)
    z = np.roots([1.0, -a, -b])
    return complex(z[np.argmax(np.abs(z))])


def drift_per_wingbeat(traj, pitch_orbit_deg: float, skip: int = DRIFT_SKIP_BEATS) -> dict:
    """The flight's own multiplier (:func:`fit_multiplier`) from its pitch deviations from the
    orbit at the section (:func:`section_indices`), after ``skip`` wingbeats: what the Floquet
    analysis predicts as its dominant λ.

    Returns
    -------
    dict
        ``deviation_deg`` (every wingbeat's), and where a fit exists ``fitted_multiplier``
        [Re λ, |Im λ|], ``fitted_abs`` |λ| and ``fitted_period_beats`` (None for a real λ).
    """
    t = traj["t"]
    period = wingbeat_period_s(traj.settings.control.flap_hz)
    idx = section_indices(t, period)
    dev = np.degrees(traj["pitch"][idx]) - pitch_orbit_deg
    out: dict = {"deviation_deg": dev.tolist()}
    lam = fit_multiplier(dev[skip:])
    if lam is not None:
        out["fitted_multiplier"] = [lam.real, abs(lam.imag)]
        out["fitted_abs"] = abs(lam)
        out["fitted_period_beats"] = (
            2 * math.pi / abs(cmath.phase(lam)) if abs(lam.imag) > 1e-12 else None
        )
    return out


# ---------------------------------------------------------------------------------------------
# Flight metrics and verdicts


def flight_metrics(traj, pitch_ref_deg: float | None = None) -> dict:
    """What the report compares: the mean velocity over the last ten wingbeats and the ten
    before, lift and thrust, pitch excursion and drift (of the wingbeat-mean pitch), and (with
    ``pitch_ref_deg``, closed loop) the settling time and the pitch error.

    Returns
    -------
    dict
        JSON-ready; velocities in m/s (W), forces in N, angles in deg, times in s.
    """
    t = traj["t"]
    period = wingbeat_period_s(traj.settings.control.flap_hz)
    last = beats_window(t, period, METRIC_BEATS)
    before = beats_window(t, period, METRIC_BEATS, skip=METRIC_BEATS)
    pitch = np.degrees(traj["pitch"])
    smooth = wingbeat_mean(t, pitch, period)
    aero = traj["aero_force_W"]
    v = traj["v_W"]
    out = {
        "t_end_s": float(t[-1]),
        "status": traj.status,
        "reason": traj.reason,
        "mean_velocity_last_10_beats_m_s": v[last].mean(axis=0).tolist(),
        "mean_velocity_10_beats_before_m_s": v[before].mean(axis=0).tolist()
        if before.any()
        else None,
        "mean_lift_N": float(aero[last, 2].mean()),
        "mean_thrust_N": float(aero[last, 0].mean()),
        "pitch_start_deg": float(pitch[0]),
        "pitch_end_deg": float(smooth[last].mean()),
        "pitch_drift_deg": float(smooth[last].mean() - pitch[0]),
        "max_pitch_excursion_deg": float(np.max(np.abs(pitch - pitch[0]))),
    }
    if before.any():
        out["periodicity_m_s"] = float(
            np.linalg.norm(v[last].mean(axis=0) - v[before].mean(axis=0))
        )
    if pitch_ref_deg is not None:
        err = np.abs(smooth - pitch_ref_deg)
        out["settling_s"] = settling_time(t, err, SETTLE_BAND_DEG)
        after2, after3 = t >= 2.0, t >= 3.0

        def rms(x):
            return (
                float(np.sqrt(np.mean((x[after2] - pitch_ref_deg) ** 2))) if after2.any() else None
            )

        # the criterion's: the wingbeat-mean pitch, what the stabiliser regulates; the raw pitch
        # adds the body's oscillation at the flapping frequency (± 8° at 10 Hz, open loop too)
        out["pitch_rms_after_2s_deg"] = rms(smooth)
        out["pitch_rms_after_2s_raw_deg"] = rms(pitch)
        out["pitch_max_after_3s_deg"] = float(err[after3].max()) if after3.any() else None
    return out


def open_loop_verdict(m: dict) -> dict[str, bool]:
    """The open-loop criteria (:data:`CRITERIA`, limits included) of a flight's metrics."""
    return {
        "no tumble": m["status"] == "ok" and m["max_pitch_excursion_deg"] <= CRITERIA["tumble_deg"],
        "bounded descent": m["mean_velocity_last_10_beats_m_s"][2] >= CRITERIA["descent_m_s"],
        "periodic": m.get("periodicity_m_s") is not None
        and m["periodicity_m_s"] <= CRITERIA["periodic_m_s"],
    }


def closed_loop_verdict(m: dict) -> dict[str, bool]:
    """The closed-loop criteria (:data:`CRITERIA`, limits included) of a flight's metrics."""
    rms, worst = m.get("pitch_rms_after_2s_deg"), m.get("pitch_max_after_3s_deg")
    return {
        "within 3° rms from 2 s": m["status"] == "ok"
        and rms is not None
        and rms <= CRITERIA["rms_after_2s_deg"],
        "within 5° from 3 s": m["status"] == "ok"
        and worst is not None
        and worst <= CRITERIA["max_after_3s_deg"],
    }
