"""Stabilisation shown as stabilisation: a pitch gain flown from disturbed starts.

The seed's eq. 23 scores a pitch gain on one flight from rest at the reference pitch; a gain
that holds a nearly neutral gait where it starts scores well without bringing a disturbed pitch
back. This module flies a gain from the disturbed starts of :data:`DISTURBANCES` (±10° of pitch,
a pitch-rate kick) and measures the return on the wingbeat-mean pitch (DESIGN.md §1):

    time to within ``within_deg`` (2°)   the first wingbeat after which every wingbeat mean
                                         stays within it (None: never)
    error from ``from_s`` (3 s)          the largest |wingbeat-mean error| from then on
    saturation                           the share of saved samples at which the law's
                                         l_ref,zp + K_c (θ_y,ref − θ_y) lies outside an FDC's
                                         bounds (the kernel clips it there)

The flights are :func:`aerobat.flight.simulate_batch` rollouts of the settings with
``sim.pitch_deg`` and ``sim.pitch_rate_rad_s`` changed (a start is data: a dict of those).
The wingbeat mean is the mean over each whole wingbeat from t = 0
(:func:`aerobat.metrics.whole_wingbeat_means`), the time to within the settling time of those
means (:func:`aerobat.metrics.settling_time`).
"""

from __future__ import annotations

import math

import numpy as np

from aerobat.design import Design, load_design
from aerobat.design.settings import Settings
from aerobat.flight import Trajectory, simulate_batch
from aerobat.metrics import settling_time, whole_wingbeat_means, wingbeat_period_s

#: disturbed starts: name -> (pitch offset from θ_y,ref in deg, initial pitch rate in rad/s),
#: from rest otherwise. A 3 rad/s kick is the pitch rate a 1-N·mm·s impulse gives the body
#: (I_yy 2.5e-5 kg·m²) — about half the wingbeat's own pitch-rate oscillation (~6 rad/s).
DISTURBANCES = {
    "pitch +10°": (10.0, 0.0),
    "pitch −10°": (-10.0, 0.0),
    "pitch-rate kick +3 rad/s": (0.0, 3.0),
}
WITHIN_DEG = 2.0
FROM_S = 3.0
T_END_S = 6.0


def disturbed_settings(
    settings: Settings, disturbances: dict[str, tuple[float, float]] | None = None
) -> dict[str, Settings]:
    """The settings of each disturbed start: the initial pitch θ_y,ref + offset and the initial
    pitch rate; everything else (the gain, the reference, t_end) as given."""
    disturbances = DISTURBANCES if disturbances is None else disturbances
    ref = settings.control.pitch_ref_deg
    return {
        name: settings.with_overrides(
            sim={"pitch_deg": max(-89.0, min(89.0, ref + dp)), "pitch_rate_rad_s": rate}
        )
        for name, (dp, rate) in disturbances.items()
    }


def return_metrics(
    traj: Trajectory, within_deg: float = WITHIN_DEG, from_s: float = FROM_S
) -> dict:
    """How a flight's wingbeat-mean pitch returns to θ_y,ref (module docstring).

    Returns
    -------
    dict
        ``ok``, ``reason``, ``time_to_within_s`` (None: never), ``error_from_s_deg`` (the
        largest |wingbeat-mean error| from ``from_s``; None if the flight ends before),
        ``final_error_deg`` (the last wingbeat's), ``saturation`` (share of samples with
        l_ref outside an FDC's bounds; 0 in open loop) and its ``saturation_by_fdc``.
    """
    s = traj.settings
    period = wingbeat_period_s(s.control.flap_hz)
    ref = s.control.pitch_ref_deg
    t = traj["t"]
    pitch = np.degrees(traj["pitch"])
    starts, means = whole_wingbeat_means(t, pitch, period)
    err = np.abs(means - ref)
    # the start of the first wingbeat after the last one outside the band (None: never back)
    within = settling_time(starts, err, within_deg)
    late = starts >= from_s - 1e-9
    sat, by_fdc = 0.0, {n: 0.0 for n in traj.fdc_names}
    if s.control.controller == "pitch" and s.control.kc_mm_per_deg is not None:
        design = flown_design(traj)
        kc = np.asarray(s.control.kc_mm_per_deg) * 1e-3 * 180.0 / math.pi  # m/rad
        l_zp = np.array(
            [s.control.fdc_ref_mm.get(n, design.fdcs[n].nominal_mm) * 1e-3 for n in traj.fdc_names]
        )
        lo = np.array([design.fdcs[n].min_mm * 1e-3 for n in traj.fdc_names])
        hi = np.array([design.fdcs[n].max_mm * 1e-3 for n in traj.fdc_names])
        free = l_zp[None, :] + np.outer(math.radians(ref) - traj["pitch"], kc)
        out = (free < lo) | (free > hi)
        sat = float(np.mean(np.any(out, axis=1)))
        by_fdc = {n: float(v) for n, v in zip(traj.fdc_names, out.mean(axis=0), strict=True)}
    return {
        "ok": traj.ok,
        "reason": traj.reason,
        "t_end_s": float(t[-1]) if t.size else 0.0,
        "time_to_within_s": within,
        "error_from_s_deg": float(err[late].max()) if late.any() else None,
        "final_error_deg": float(err[-1]) if err.size else None,
        "saturation": sat,
        "saturation_by_fdc": by_fdc,
    }


def flown_design(traj: Trajectory) -> Design:
    """The design a trajectory flew (its recorded JSON, else its name)."""
    if traj.design_json:
        return Design.model_validate_json(traj.design_json)
    return load_design(traj.design)


def disturbance_response(
    design: Design | str,
    settings: Settings,
    *,
    disturbances: dict[str, tuple[float, float]] | None = None,
    t_end_s: float = T_END_S,
    within_deg: float = WITHIN_DEG,
    from_s: float = FROM_S,
    workers: int | None = None,
) -> dict:
    """Fly ``settings`` (a gain and its reference: ``control``) from each disturbed start for
    ``t_end_s`` and measure the return (:func:`return_metrics`), all starts in one batch.

    Returns
    -------
    dict
        By start name, :func:`return_metrics`; and ``"worst"``: the longest time to within
        (None if a start never gets there), the largest error from ``from_s`` and saturation.
    """
    runs = disturbed_settings(settings.with_overrides(sim={"t_end_s": t_end_s}), disturbances)
    trajs = simulate_batch(design, list(runs.values()), workers=workers)
    out = {
        name: return_metrics(traj, within_deg, from_s)
        for name, traj in zip(runs, trajs, strict=True)
    }
    times = [m["time_to_within_s"] for m in out.values()]
    errors = [m["error_from_s_deg"] for m in out.values()]
    out["worst"] = {
        "time_to_within_s": None if any(v is None for v in times) else max(times),
        "error_from_s_deg": None if any(v is None for v in errors) else max(errors),
        "saturation": max(m["saturation"] for m in out.values()),
        "all_ok": all(m["ok"] for m in out.values()),
    }
    return out
